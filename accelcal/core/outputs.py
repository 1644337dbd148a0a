"""Where a command may write: checked once, before any work, so that nothing existing is replaced
by accident and an unwritable target is found before minutes of simulation rather than after.

One rule for every output of every command (README, "A tour of the CLI"):

* an existing file is never replaced without ``--force`` (every subcommand has the flag, cli.py),
  whether the user named it (``--out``, ``--save``) or the command chose it (``view DRIVE`` ->
  ``DRIVE.rrd``);
* a missing parent folder is an error, not created: a mistyped folder is a typo to report, not a
  tree to make;
* a folder output (``stress --out``, ``ladder --out``) may itself be new and is then created, inside
  a folder that exists; an existing one keeps its command's contract (a sweep resumes with
  ``--resume``, a ladder's files are replaced with ``--force``); the demo's own folder
  (``demo --out``, default ``out/demo``) is the one exception: the demo makes it, folders above
  included, and writes its files there run after run, as documented;
* a target that is one of the inputs (the same resolved path, or the same file through a link) is
  refused even with ``--force``, naming both; so is a target whose extension the command cannot
  write, a folder in place of a file, two outputs on one file, and a folder nothing can be written
  in (tried, not read off the mode bits: root may write a mode-0555 folder but never ``/proc``).

Every command that writes files calls :func:`check_outputs` with its output flags and its input
files, passing ``force=args.force``.

All or nothing: while the CLI runs a command it holds an :func:`all_or_nothing` scope. Every file
output :func:`check_outputs` approved in it is undone when the command does not finish (Ctrl-C,
exit 130, or any error): a file it created is removed and a file ``--force`` replaced gets its old
bytes back. Each write is atomic on its own (:mod:`accelcal.core.atomic`); the scope makes a
command's outputs atomic together, so an interrupted ``calibrate --save m.npz --plot p.png`` leaves
neither a model nor a plot behind.
"""
from __future__ import annotations

import contextlib
import contextvars
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator, Sequence

from accelcal.core.errors import BadInput


@dataclass(frozen=True)
class Output:
    flag: str                           # the flag that names it, e.g. "--out"
    path: str | os.PathLike | None      # None: not asked for
    suffixes: tuple[str, ...] = ()      # allowed extensions (lower case, with the dot); () any
    default: bool = False               # a name the command chose, not the user (said in the message)
    folder: bool = False                # a folder (stress --out, ladder --out), not a file
    parents: bool = False               # the command makes missing folders above it (the demo's out/demo)


@dataclass
class _Undo:
    """The file outputs approved in one command run: what to restore if it does not finish."""
    pid: int = field(default_factory=os.getpid)
    created: list[Path] = field(default_factory=list)               # did not exist: remove
    replaced: list[tuple[Path, Path]] = field(default_factory=list)  # (target, backup): put back

    def note(self, path: Path) -> None:
        if path in self.created or any(t == path for t, _ in self.replaced):
            return
        if not path.exists():
            self.created.append(path)
            return
        # a hard link keeps the old bytes: every writer renames a new file onto the name (atomic.py),
        # so the old inode is never written in place
        backup = path.with_name(f".{path.name}.accelcal-old")
        with contextlib.suppress(FileNotFoundError):
            backup.unlink()
        try:
            os.link(path, backup)
        except OSError:            # no hard links here: nothing to restore from, but nothing lost yet
            return
        self.replaced.append((path, backup))

    def commit(self) -> None:
        for _, backup in self.replaced:
            with contextlib.suppress(FileNotFoundError):
                backup.unlink()
        self.created.clear()
        self.replaced.clear()

    def rollback(self) -> None:
        for path in self.created:
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
        for path, backup in self.replaced:
            with contextlib.suppress(FileNotFoundError):
                if path.exists() and os.path.samefile(path, backup):
                    backup.unlink()        # never replaced (rename onto its own link would keep both)
                else:
                    os.replace(backup, path)
        self.created.clear()
        self.replaced.clear()


#: the scope of the command running in this process (cli.main): a context variable, not a module
#: global, so a library caller outside the CLI is never affected, and a forked worker (which
#: inherits it) is told apart by its pid and ignores it
_SCOPE: contextvars.ContextVar[_Undo | None] = contextvars.ContextVar("accelcal_outputs_scope", default=None)


@contextlib.contextmanager
def all_or_nothing() -> Iterator[None]:
    """Undo every file output approved inside unless the block finishes (any exception, Ctrl-C too)."""
    undo = _Undo()
    token = _SCOPE.set(undo)
    try:
        yield
    except BaseException:
        undo.rollback()
        raise
    else:
        undo.commit()
    finally:
        _SCOPE.reset(token)


def commit() -> None:
    """Keep what was written so far whatever happens next: for a command that goes on after its
    outputs are complete (``view --serve`` serves its recording until Ctrl-C)."""
    undo = _SCOPE.get()
    if undo is not None and undo.pid == os.getpid():
        undo.commit()


def same_file(a: Path, b: Path) -> bool:
    """The same file: equal resolved paths, or one file under two names (a hard or soft link)."""
    try:
        if a.resolve() == b.resolve():
            return True
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def check_outputs(outputs: Sequence[Output], inputs: Sequence[str | os.PathLike | None] = (),
                  force: bool = False) -> None:
    """BadInput (exit 2) naming the flag, the file and what is wrong, before anything is written."""
    ins = [Path(p) for p in inputs if p is not None]
    seen: list[tuple[str, Path]] = []
    approved: list[Path] = []
    for o in outputs:
        if o.path is None or str(o.path) == "":
            continue
        path = Path(o.path)
        if o.suffixes and path.suffix.lower() not in o.suffixes:
            raise BadInput(f"output {str(path)!r} must end in {' or '.join(o.suffixes)}", field=o.flag,
                           source=str(path))
        for src in ins:
            inside = o.folder and _inside(src, path)
            if same_file(path, src) or inside:
                what = "holds the input" if inside else "is the input"
                raise BadInput(f"output {str(path)!r} {what} {str(src)!r}: writing it would replace that input; "
                               "name another output", field=o.flag, source=str(path))
        for flag, other in seen:
            if same_file(path, other):
                raise BadInput(f"output {str(path)!r} is also the output of {flag}; name two files", field=o.flag,
                               source=str(path))
        seen.append((o.flag, path))
        if path.exists() or path.is_symlink():
            if path.is_dir() and not o.folder:
                raise BadInput(f"output {str(path)!r} is a folder, not a file", field=o.flag, source=str(path))
            if o.folder and not path.is_dir():
                raise BadInput(f"output {str(path)!r} exists and is not a folder", field=o.flag, source=str(path))
            if not o.folder and not force:
                chosen = f" (the name the command chose; {o.flag} names another)" if o.default else ""
                raise BadInput(f"the file exists{chosen}; pass --force to replace it", field=o.flag,
                               source=str(path))
        _writable(path, o.flag, o.folder, o.parents)
        if not o.folder:
            approved.append(path)
    undo = _SCOPE.get()
    if undo is not None and undo.pid == os.getpid():
        for path in approved:      # only once every output passed: a refusal leaves nothing to undo
            undo.note(path)


def _inside(src: Path, folder: Path) -> bool:
    try:
        return folder.resolve() in src.resolve().parents
    except OSError:
        return False


def _writable(path: Path, flag: str, folder_output: bool, parents: bool = False) -> None:
    """The folder ``path`` goes in exists (with ``parents``: the nearest existing one above it) and a
    file can be created there (tried: a probe file)."""
    if path.exists() and not path.is_dir() and not os.access(path, os.W_OK):
        raise BadInput("cannot write: the file is read-only", field=flag, source=str(path))
    where = path if (folder_output and path.is_dir()) else path.parent
    while parents and not where.exists() and where != where.parent:
        where = where.parent
    if not where.exists():
        raise BadInput(f"cannot write: folder {str(where)!r} does not exist (create it first; no folder is made "
                       "for you)", field=flag, source=str(path))
    if not where.is_dir():
        raise BadInput(f"cannot write: {str(where)!r} is not a folder", field=flag, source=str(path))
    try:
        fd, probe = tempfile.mkstemp(prefix=".accelcal-probe-", dir=where)
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        raise BadInput(f"cannot write: folder {str(where)!r} is not writable ({why})", field=flag,
                       source=str(path)) from None
    os.close(fd)
    os.unlink(probe)
