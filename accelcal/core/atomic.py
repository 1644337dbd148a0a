"""Atomic file writes: write to a temp file in the target folder, fsync, then rename.

A crash or an exception mid-write leaves the old file (or no file) at the target
path, never a half-written one that a later run would trust (README: writes are atomic).

:func:`atomic_path` makes no folder: every file a user names goes through it, and a missing folder
there is a typo that :func:`accelcal.core.outputs.check_outputs` reports before any work (an
unchecked caller gets FileNotFoundError, not a new tree). The ``write_*`` helpers below serve the
program's own trees (the drive cache's shards ``ROOT/KIND/ab/``), which they create
(``parents=True``). That a command's outputs appear together or not at all is
:func:`accelcal.core.outputs.all_or_nothing`'s.
"""
from __future__ import annotations

import contextlib
import json
import os
import tempfile
from pathlib import Path
from typing import Iterator


def _umask() -> int:
    """The process umask (reading it means setting it: set it straight back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(target: str | os.PathLike, *, parents: bool = False) -> Iterator[Path]:
    """Yield a temporary path next to ``target``; rename it onto ``target`` on success. The folder
    must exist unless ``parents`` (then it is created)."""
    target = Path(target)
    if parents:
        target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    # mkstemp creates the file 0600 whatever the umask; a result should be readable the way any
    # other file of this user is (0644 under umask 022), by a colleague or a CI artifact step.
    os.fchmod(fd, 0o666 & ~_umask())
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        with open(tmp_path, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp_path, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


def write_bytes(target: str | os.PathLike, data: bytes, *, parents: bool = True) -> None:
    with atomic_path(target, parents=parents) as tmp:
        tmp.write_bytes(data)


def write_text(target: str | os.PathLike, text: str, *, parents: bool = True) -> None:
    write_bytes(target, text.encode("utf-8"), parents=parents)


def write_json(target: str | os.PathLike, obj, *, parents: bool = True) -> None:
    write_text(target, json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n", parents=parents)
