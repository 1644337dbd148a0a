"""What every fault case asserts (tests/test_faults*.py): the exit code, exactly one line on stderr naming
the file, flag or value, no traceback, and every file that was in the folder before byte-identical."""
from __future__ import annotations

import hashlib
from pathlib import Path


def md5s(folder: Path, *, skip_cache: bool = False) -> dict[str, str]:
    """md5 of every file below ``folder`` (a ``cache`` folder left out when asked: the cache may grow)."""
    return {str(p.relative_to(folder)): hashlib.md5(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file() and not (skip_cache and "cache" in p.parts)}


def run_case(main, ws: Path, capsys, case) -> None:
    """``case`` = (name, argv with ``{ws}`` for the folder, exit code, text the one line must hold)."""
    _, argv, code, names = case
    argv = [a.replace("{ws}", str(ws)) for a in argv]
    before = md5s(ws, skip_cache=True)
    try:
        rc = main([*argv, "--quiet"])
    except SystemExit as exc:      # argparse's own usage errors
        rc = exc.code
    out, err = capsys.readouterr()
    lines = [x for x in err.strip().splitlines() if x.strip()]
    assert rc == code, err
    assert len(lines) == 1 and "Traceback" not in err, err
    assert names in lines[0], lines[0]
    assert md5s(ws, skip_cache=True) == before        # every input and pre-existing output as it was; nothing new
