"""Where a command may write: checked once, before any work, so that no input is ever replaced and
an unwritable target is found before minutes of simulation rather than after.

Every command that writes files calls :func:`check_outputs` with its output flags and its input
files. A target that is one of the inputs (the same resolved path, or the same file through a link)
is refused, naming both; so is a target whose extension the command cannot write, a folder in
place of a file, two outputs on one file, and a target whose nearest existing folder cannot be
written. An output the user named (``--out``, ``--save``) replaces an existing file: that is the
flag's contract. A default name the command chose itself (``view DRIVE`` -> ``DRIVE.rrd``) never
replaces an existing file unless ``--force``.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from accelcal.core.errors import BadInput


@dataclass(frozen=True)
class Output:
    flag: str                           # the flag that names it, e.g. "--out"
    path: str | os.PathLike | None      # None: not asked for
    suffixes: tuple[str, ...] = ()      # allowed extensions (lower case, with the dot); () any
    default: bool = False               # a name the command chose, not the user
    folder: bool = False                # a folder (stress --out, demo --out), not a file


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
        if path.exists():
            if path.is_dir() and not o.folder:
                raise BadInput(f"output {str(path)!r} is a folder, not a file", field=o.flag, source=str(path))
            if o.folder and not path.is_dir():
                raise BadInput(f"output {str(path)!r} exists and is not a folder", field=o.flag, source=str(path))
            if o.default and not force and not o.folder:
                raise BadInput(f"{str(path)!r} exists; pass --force to replace it or {o.flag} to name another file",
                               field=o.flag, source=str(path))
        _writable(path, o.flag)


def _inside(src: Path, folder: Path) -> bool:
    try:
        return folder.resolve() in src.resolve().parents
    except OSError:
        return False


def _writable(path: Path, flag: str) -> None:
    """The nearest existing folder of ``path`` (or the file itself) can be written."""
    if path.exists() and not path.is_dir() and not os.access(path, os.W_OK):
        raise BadInput(f"cannot write {str(path)!r}: the file is read-only", field=flag, source=str(path))
    folder = path if path.is_dir() else path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise BadInput(f"cannot write {str(path)!r}: {str(folder)!r} is not a folder", field=flag, source=str(path))
    if not os.access(folder, os.W_OK | os.X_OK):
        raise BadInput(f"cannot write {str(path)!r}: folder {str(folder)!r} is not writable", field=flag,
                       source=str(path))
