"""The README's "A tour of the CLI" (issue 25): every line works as written, in order, in an empty
folder, from a checkout or a wheel.

Fast (``make test``): every ``accelcal ...`` line parses with the CLI's own parser (a renamed flag
or subcommand fails here), every ``python -c`` line compiles, every file a line reads was written
by an earlier line (or ships under tests/data), everything goes under ``out/``, a ``--test`` drive is of the training drives'
unit, and the sweeps are named by their shipped names (which a wheel has too).

Slow (``make test-slow``): every line runs, in order, in a temporary folder, with the installed
``accelcal`` and ``python`` beside the test's interpreter (or those in ``$ACCELCAL_TOUR_BIN``, e.g. a
venv holding the built wheel) and a fresh drive cache; each exits 0, the first calibration's rows
are all excited, ``accelcal drives out/`` reports every drive the tour made and ``stress example``
finished every cell of the shipped example sweep.
"""
from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
README = REPO / "README.md"
HEADING = "## A tour of the CLI"
#: flags whose value is a file or folder a command writes (every other path-like token is read)
OUT_FLAGS = {"--out", "--save", "--plot", "--rerun", "--plot-regression", "--png"}
#: suffixes of the files a tour line names
FILE_SUFFIXES = {".parquet", ".csv", ".npz", ".png", ".rrd", ".toml", ".json", ".xml"}
#: seconds one tour command may take in the slow test
COMMAND_TIMEOUT_S = 900


# -- reading the tour ---------------------------------------------------------------------------
def tour_block(text: str, heading: str = HEADING) -> list[str]:
    """The lines of the fenced code block under ``heading`` (``## A tour of the CLI``)."""
    lines = text.splitlines()
    starts = [i for i, line in enumerate(lines) if line.strip() == heading]
    assert len(starts) == 1, f"README.md has {len(starts)} '{heading}' headings"
    i = starts[0] + 1
    while i < len(lines) and not lines[i].startswith("```"):
        assert not lines[i].startswith("## "), f"no code block under '{heading}' before {lines[i]!r}"
        i += 1
    assert i < len(lines), f"no code block under '{heading}'"
    block = []
    for line in lines[i + 1:]:
        if line.startswith("```"):
            return block
        block.append(line)
    raise AssertionError(f"the code block under '{heading}' is not closed")


def tour_commands(text: str, heading: str = HEADING) -> list[tuple[str, list[str]]]:
    """``(line, argv)`` per command of the tour: shell words, the ``# ...`` comment left out."""
    out = []
    for line in tour_block(text, heading):
        argv = shlex.split(line, comments=True)
        if argv:
            out.append((line.split(" #")[0].strip() if "#" in line else line.strip(), argv))
    return out


#: the one shell line a tour may hold besides accelcal and python: the folder its outputs go in
#: (no command makes a missing folder, accelcal/core/outputs.py)
MKDIR = ["mkdir", "-p", "out"]


def _looks_like_path(token: str) -> bool:
    return not token.startswith("-") and "=" not in token and (
        "/" in token or Path(token).suffix.lower() in FILE_SUFFIXES)


def _python_paths(code: str) -> tuple[list[str], list[str]]:
    """(read, written) files of a ``python -c`` line: ``read_table('...')`` reads, any other
    path literal is written."""
    literals = [s for s in re.findall(r"'([^']*)'", code) if _looks_like_path(s)]
    read = re.findall(r"read_table\(\s*'([^']+)'", code)
    return read, [s for s in literals if s not in read]


def _accelcal_paths(argv: list[str]) -> tuple[list[str], list[str]]:
    """(read, written) paths of an ``accelcal`` line: a path after an output flag is written,
    any other path-like token is read."""
    read, written = [], []
    args = argv[1:]
    for k, tok in enumerate(args):
        if not _looks_like_path(tok):
            continue
        (written if k > 0 and args[k - 1] in OUT_FLAGS else read).append(tok)
    return read, written


#: what the repository ships for the tour to read: the real example segment (a checkout has it; the slow
#: run copies it beside the tour, as a user who cloned the repository has it)
SHIPPED = "tests/data/"


def _is_written(path: str, written: list[str]) -> bool:
    """``path`` was written, or is a folder that holds something written, or is shipped (:data:`SHIPPED`)."""
    p = path.rstrip("/")
    if p.startswith(SHIPPED) and (REPO / p).exists():
        return True
    return any(w.rstrip("/") == p or w.startswith(p + "/") for w in written)


@pytest.fixture(scope="module")
def commands():
    return tour_commands(README.read_text(encoding="utf-8"))


# -- fast ---------------------------------------------------------------------------------------
def test_tour_lines_parse_with_the_cli_parser(commands, capsys):
    """Every ``accelcal`` line parses with ``accelcal.cli.build_parser()`` (nothing runs); every
    ``python -c`` line compiles."""
    from accelcal.cli import COMMANDS, build_parser

    parser = build_parser()
    assert commands, f"no commands in the code block under '{HEADING}'"
    seen = set()
    for line, argv in commands:
        if argv == MKDIR:
            continue
        assert argv[0] in ("accelcal", "python"), f"tour line runs {argv[0]!r}, not accelcal or python: {line}"
        if argv[0] == "python":
            assert argv[1] == "-c" and len(argv) == 3, f"a python line is `python -c CODE`: {line}"
            compile(argv[2], "<tour>", "exec")
            continue
        try:
            ns = parser.parse_args(argv[1:])
        except SystemExit as exc:
            pytest.fail(f"`{line}` does not parse (exit {exc.code}): {capsys.readouterr().err.strip()}")
        assert ns.command in COMMANDS, line
        seen.add(ns.command)
    # what the tour covers (README): every subcommand but demo, which has its own `make demo`
    assert seen >= set(COMMANDS) - {"demo"}, set(COMMANDS) - {"demo"} - seen


def test_the_quickstart_is_three_commands_that_parse_and_test_on_the_same_unit(capsys):
    """The README's quickstart: three ``accelcal`` lines, each parses, the calibration reads the two
    drives the first two write, which are of one unit (``--unit-seed`` left at its default)."""
    from accelcal.cli import build_parser

    quick = tour_commands(README.read_text(encoding="utf-8"), "## Quickstart")
    assert quick and quick[0][1] == MKDIR, "the quickstart makes out/ first: no command makes a missing folder"
    quick = quick[1:]
    assert [argv[1] for _, argv in quick] == ["drive", "drive", "calibrate"]
    parser = build_parser()
    ns = [parser.parse_args(argv[1:]) for _, argv in quick]
    assert ns[0].unit_seed == ns[1].unit_seed and ns[0].seed != ns[1].seed and ns[0].sensor == ns[1].sensor
    assert ns[2].drives == [ns[0].out] and ns[2].test == [ns[1].out]


def test_tour_reads_only_what_it_wrote_before_and_writes_under_out(commands):
    written: list[str] = []
    made_out = False
    for line, argv in commands:
        if argv == MKDIR:
            made_out = True
            continue
        read, wrote = _python_paths(argv[2]) if argv[0] == "python" else _accelcal_paths(argv)
        if argv[0] == "python":
            assert wrote, f"a python line that writes nothing: {line}"
        for path in read:
            assert _is_written(path, written), f"`{line}` reads {path}, which no earlier tour line writes"
        for path in wrote:
            assert path.startswith("out/"), f"`{line}` writes {path} outside out/"
            assert made_out, f"`{line}` writes {path} before a `mkdir -p out` line (no command makes a folder)"
            # an existing file is never replaced without --force: a tour that runs in order writes each once
            assert path not in written or "--force" in argv, f"`{line}` writes {path} again without --force"
        written += wrote
    assert any(argv[1:3] == ["drives", "out/"] for _, argv in commands), "no `accelcal drives out/` line"


def test_tour_tests_a_calibration_on_a_drive_of_the_same_unit(commands):
    """``calibrate A --test B``: B comes from a `drive` line of A's sensor and unit (--unit-seed,
    0 by default: a new --seed is a new drive of the same unit), not from another unit."""
    from accelcal.cli import build_parser

    parser = build_parser()
    unit_of = {}
    tested = 0
    for _, argv in commands:
        if argv[0] != "accelcal":
            continue
        ns = parser.parse_args(argv[1:])
        if ns.command == "drive":
            unit_of[ns.out] = (ns.sensor, ns.unit_seed)
        elif ns.command == "calibrate" and ns.test:
            made = [p for p in [*ns.drives, *ns.test] if p in unit_of]
            assert made == [*ns.drives, *ns.test], f"calibrate {ns.drives} --test {ns.test}: not all made by `drive`"
            units = {unit_of[p] for p in made}
            assert len(units) == 1, f"calibrate {ns.drives} --test {ns.test}: units {units}"
            tested += 1
    assert tested, "the tour has no `calibrate ... --test` line"


def test_tour_names_shipped_sweeps(commands):
    """``accelcal stress NAME``: a shipped sweep (a wheel has it as package data), not a checkout path."""
    from accelcal.cli import build_parser
    from accelcal.evaluate.stress.spec import resolve_spec, shipped_specs

    parser = build_parser()
    names = [parser.parse_args(argv[1:]).spec for _, argv in commands if argv[:2] == ["accelcal", "stress"]]
    assert "example" in names and len(names) >= 2, names
    for name in names:
        assert name in shipped_specs(), name
        assert resolve_spec(name) == shipped_specs()[name]


def test_drive_and_allan_cli_unit_is_0_whatever_the_seed(capsys):
    """The CLI's unit is unit 0 unless --unit-seed says otherwise (the API defaults it to seed)."""
    from accelcal.cli import build_parser, main

    ns = build_parser().parse_args(["drive", "--scenario", "slalom", "--seed", "7", "--out", "x.parquet"])
    assert ns.unit_seed == 0 and ns.seed == 7
    assert main(["allan", "--sensor", "automotive", "--hours", "0.01", "--seed", "7", "--json", "--quiet"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["unit_seed"] == 0 and res["seed"] == 7 and res["seeds"]["unit_seed"] == 0


def test_stress_resolves_shipped_names_and_a_path_wins(tmp_path, monkeypatch, capsys):
    from accelcal.cli import main
    from accelcal.evaluate.stress.spec import load_spec_file

    monkeypatch.chdir(tmp_path)   # no sweeps/ folder here: as from a wheel
    for name in ("example", "sweeps/example.toml", "example.toml"):
        spec = load_spec_file(name)
        assert spec.name == "noise-density sweep (example)" and spec.source == "sweeps/example.toml", name
    (tmp_path / "example").write_text('name = "mine"\nscenarios = ["brake"]\nsensors = ["ideal"]\n'
                                      'trainers = ["linear"]\nseeds = 1\n', encoding="utf-8")
    assert load_spec_file("example").name == "mine"           # an existing path wins
    for bad, hint in (("exampel", "did you mean 'example'?"), ("sweeps/road-drivers.toml",
                                                               "did you mean 'roads-drivers'?")):
        assert main(["stress", bad, "--out", "out/x", "--json"]) == 2
        cap = capsys.readouterr()
        err = json.loads(cap.out)["error"]
        assert hint in err["message"] and "example, roads-drivers" in err["message"], err
    assert not (tmp_path / "out").exists()                   # refused before anything is written


def test_stress_help_lists_the_shipped_sweeps(capsys):
    from accelcal.cli import main
    from accelcal.evaluate.stress.spec import shipped_specs

    with pytest.raises(SystemExit):
        main(["stress", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert set(shipped_specs()) >= {"example", "roads-drivers"}
    assert ", ".join(shipped_specs()) in text


# -- slow ---------------------------------------------------------------------------------------
def _strip_outputs(argv: list[str]) -> list[str]:
    """``argv`` without its output flags and their values: the same computation, nothing written."""
    out, skip = [], False
    for tok in argv:
        if skip:
            skip = False
        elif tok in OUT_FLAGS:
            skip = True
        else:
            out.append(tok)
    return out


@pytest.mark.slow
def test_tour_runs_in_order_in_an_empty_folder(commands, tmp_path):
    bin_dir = Path(os.environ.get("ACCELCAL_TOUR_BIN") or Path(sys.executable).parent)
    exe = {"accelcal": bin_dir / "accelcal", "python": bin_dir / "python", "mkdir": Path(shutil.which("mkdir"))}
    for name, path in exe.items():
        assert path.exists(), f"no {name} in {bin_dir} (set ACCELCAL_TOUR_BIN to a venv's bin)"
    run_dir = tmp_path / "tour"
    run_dir.mkdir()
    shutil.copytree(REPO / SHIPPED, run_dir / SHIPPED)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["ACCELCAL_CACHE"] = str(tmp_path / "cache")

    def run(argv):
        t0 = time.perf_counter()
        r = subprocess.run([str(exe[argv[0]]), *argv[1:]], cwd=run_dir, env=env, capture_output=True, text=True,
                           timeout=COMMAND_TIMEOUT_S)
        return r, time.perf_counter() - t0

    timings, first_calibrate = [], None
    for line, argv in commands:
        r, dt = run(argv)
        timings.append((dt, line))
        assert r.returncode == 0, f"`{line}` exited {r.returncode}:\n{r.stderr[-3000:]}\n{r.stdout[-2000:]}"
        if first_calibrate is None and argv[:2] == ["accelcal", "calibrate"]:
            first_calibrate = argv
    total = sum(dt for dt, _ in timings)
    print(f"\ntour: {len(timings)} commands, {total:.1f} s")
    for dt, line in timings:
        print(f"  {dt:7.1f} s  {line[:110]}")

    # the first calibration: every trainer's rows on every axis it calibrates are excited
    r, _ = run([*_strip_outputs(first_calibrate), "--json", "--quiet"])
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout)["results"]
    axes = set(first_calibrate[first_calibrate.index("--axes") + 1]) if "--axes" in first_calibrate else {"x"}
    assert {row["axis"] for row in rows} == axes
    assert [(row["trainer"], row["axis"]) for row in rows if row["unexcited"] or row["train_unexcited"]] == []

    # `drives out/` reports every drive the tour made
    drive_argv = next(argv for _, argv in commands if argv[:2] == ["accelcal", "drives"])
    r, _ = run([*_strip_outputs(drive_argv), "--json", "--quiet"])
    assert r.returncode == 0, r.stderr
    reported = {(run_dir / d["path"]).resolve() for d in json.loads(r.stdout)["drives"]}
    made = {(run_dir / w).resolve() for _, argv in commands if argv[0] == "accelcal"
            and argv[1] in ("drive", "import", "allan") for w in _accelcal_paths(argv)[1] if w.endswith(".parquet")}
    assert made and made <= reported, sorted(map(str, made - reported))

    # `stress example` ran the shipped example sweep to the last cell
    from accelcal.evaluate.stress import summary

    stress_argv = next(argv for _, argv in commands if argv[:3] == ["accelcal", "stress", "example"])
    out = run_dir / stress_argv[stress_argv.index("--out") + 1]
    s = summary(out)
    assert s["cells"] == s["finished"] > 0 and s["failed"] == 0, s["failures"]
    meta = json.loads((out / "sweep.json").read_text(encoding="utf-8"))
    assert meta["spec"]["name"] == "noise-density sweep (example)"
    assert (out / "summary.md").is_file()
