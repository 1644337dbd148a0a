"""Issue 40, outputs: one rule for every output of every command (accelcal/core/outputs.py). An
existing file is never replaced without --force; a missing parent folder is an error, not created;
every output is checked before any work; a command that does not finish (Ctrl-C) leaves none of its
outputs. Plus the banners (after the flags are checked, never with --json) and the messages that
named the wrong thing. Each case: the exit code, one line on stderr naming the flag, file or value,
and the md5 of every pre-existing file in the workspace unchanged."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pcsv
import pytest

from accelcal.cli import main
from faultcase import md5s


def _md5s(folder: Path) -> dict[str, str]:
    return md5s(folder)


@pytest.fixture(scope="module")
def ws(tmp_path_factory):
    """A drive, a model of it, a CSV of it, and one existing file per output kind."""
    from accelcal.sim.pipeline import generate_drive

    root = tmp_path_factory.mktemp("outputs")
    d = generate_drive("slalom", sensor="consumer", truth="kinematic", duration=10.0, seed=1, unit_seed=1)
    d.save(root / "a.parquet")
    assert main(["calibrate", str(root / "a.parquet"), "--trainer", "linear", "--save", str(root / "m.npz"),
                 "--quiet"]) == 0
    cols = {c: np.asarray(d[c], dtype=np.float64) for c in ("t", "a_raw_x", "a_raw_y", "a_raw_z")}
    pcsv.write_csv(pa.table(cols), root / "rec.csv")
    for name in ("old.parquet", "old.csv", "old.png", "old.npz", "old.rrd"):
        (root / name).write_bytes(f"an earlier result, {name}: keep it\n".encode())
    return root


def _run(argv, capsys):
    try:
        rc = main(argv)
    except SystemExit as exc:      # argparse's own usage errors and --help
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, [x for x in err.strip().splitlines() if x.strip()]


def P(name):
    return "{ws}/" + name


#: every output flag of every command that writes a file, on an existing file, without --force
EXISTING = [
    ("drive-out", ["drive", "--scenario", "static", "--duration", "2", "--out", P("old.parquet")], "--out"),
    ("allan-save", ["allan", "--sensor", "consumer", "--hours", "0.01", "--save", P("old.parquet")], "--save"),
    ("allan-plot", ["allan", "--sensor", "consumer", "--hours", "0.01", "--plot", P("old.png")], "--plot"),
    ("import-out", ["import", P("rec.csv"), "--out", P("old.parquet")], "--out"),
    ("calibrate-save", ["calibrate", P("a.parquet"), "--trainer", "linear", "--save", P("old.npz")], "--save"),
    ("calibrate-plot", ["calibrate", P("a.parquet"), "--trainer", "linear", "--plot", P("old.png")], "--plot"),
    ("calibrate-rerun", ["calibrate", P("a.parquet"), "--trainer", "linear", "--rerun", P("old.rrd")], "--rerun"),
    ("calibrate-plot-regression", ["calibrate", P("a.parquet"), "--trainer", "linear", "--plot-regression",
                                   P("old.png")], "--plot-regression"),
    ("apply-out-parquet", ["apply", P("m.npz"), P("a.parquet"), "--out", P("old.parquet")], "--out"),
    ("apply-out-csv", ["apply", P("m.npz"), P("a.parquet"), "--out", P("old.csv")], "--out"),
    ("drives-plot", ["drives", P("a.parquet"), "--plot", P("old.png")], "--plot"),
    ("view-save", ["view", P("a.parquet"), "--save", P("old.rrd")], "--save"),
    ("view-png", ["view", P("a.parquet"), "--png", P("old.png"), "--save", P("new.rrd")], "--png"),
    ("paper-plot", ["paper", "--plot", P("old.png"), "--repeat", "1", "--duration", "20", "--workers", "1"], "--plot"),
]


@pytest.mark.parametrize("case", EXISTING, ids=[c[0] for c in EXISTING])
def test_an_existing_file_is_never_replaced_without_force(ws, capsys, case):
    _, argv, flag = case
    argv = [a.replace("{ws}", str(ws)) for a in argv]
    target = next(a for a in argv if "/old." in a)
    before = _md5s(ws)
    rc, _, lines = _run([*argv, "--quiet"], capsys)
    assert rc == 2, lines
    assert len(lines) == 1 and flag in lines[0] and Path(target).name in lines[0] and "--force" in lines[0], lines
    assert _md5s(ws) == before


def test_force_replaces_and_only_force(tmp_path, capsys):
    (tmp_path / "s.parquet").write_bytes(b"old")
    rc, _, lines = _run(["allan", "--sensor", "consumer", "--hours", "0.01", "--save", str(tmp_path / "s.parquet"),
                         "--quiet"], capsys)
    assert rc == 2 and (tmp_path / "s.parquet").read_bytes() == b"old", lines
    rc, _, lines = _run(["allan", "--sensor", "consumer", "--hours", "0.01", "--save", str(tmp_path / "s.parquet"),
                         "--force", "--quiet"], capsys)
    assert rc == 0 and (tmp_path / "s.parquet").read_bytes() != b"old", lines
    from accelcal.core.drive import Drive

    assert Drive.load(tmp_path / "s.parquet").n > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.parquet"]   # no backup or probe left


def test_a_forced_output_refused_later_is_left_as_it_was(tmp_path, capsys):
    """--force approves replacing s.parquet; a flag refused after that leaves the file and nothing beside it."""
    (tmp_path / "s.parquet").write_bytes(b"old")
    rc, _, lines = _run(["allan", "--sensor", "consumer", "--hours", "-1", "--save", str(tmp_path / "s.parquet"),
                         "--force"], capsys)
    assert rc == 2 and len(lines) == 1 and "--hours" in lines[0], lines
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.parquet"]
    assert (tmp_path / "s.parquet").read_bytes() == b"old"


def test_every_subcommand_has_force():
    from accelcal.cli import COMMANDS, build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    for name in COMMANDS:
        assert "--force" in {o for a in sub.choices[name]._actions for o in a.option_strings}, name


@pytest.mark.parametrize("argv, flag", [
    (["drive", "--scenario", "static", "--duration", "2", "--out", "{tmp}/nonexistent/dir/x.parquet"], "--out"),
    (["allan", "--sensor", "consumer", "--hours", "0.01", "--save", "{tmp}/missing/s.parquet"], "--save"),
    (["stress", "--scenarios", "brake", "--sensors", "consumer", "--trainers", "linear", "--seeds", "1", "--evaluator",
      "synthetic", "--out", "{tmp}/missing/sweep"], "--out"),
], ids=["drive-out", "allan-save", "stress-out"])
def test_a_missing_parent_folder_is_an_error_not_created(tmp_path, capsys, argv, flag):
    (tmp_path / "keep.txt").write_text("x")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    rc, _, lines = _run([*argv, "--quiet"], capsys)
    assert rc == 2 and len(lines) == 1 and flag in lines[0] and "does not exist" in lines[0], lines
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.txt"]


def test_drive_out_in_proc_is_refused_before_the_drive(capsys):
    """`drive --out /proc/x.parquet` exited 1 (FileNotFoundError) after simulating the whole drive."""
    t0 = time.perf_counter()
    rc, _, lines = _run(["drive", "--scenario", "brake", "--truth", "dynamic", "--out", "/proc/x.parquet"], capsys)
    assert rc == 2 and len(lines) == 1 and "--out" in lines[0] and "/proc" in lines[0], lines
    assert time.perf_counter() - t0 < 5.0          # no simulation (a dynamic brake drive takes longer)


def test_stress_out_in_proc_is_exit_2(capsys):
    rc, _, lines = _run(["stress", "--scenarios", "brake", "--sensors", "consumer", "--trainers", "linear", "--seeds",
                         "1", "--evaluator", "synthetic", "--out", "/proc/accelcal-sweep"], capsys)
    assert rc == 2 and len(lines) == 1 and "--out" in lines[0] and "/proc" in lines[0], lines


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root writes a read-only folder")
def test_stress_out_under_a_read_only_parent_is_exit_2(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        rc, _, lines = _run(["stress", "--scenarios", "brake", "--sensors", "consumer", "--trainers", "linear",
                             "--seeds", "1", "--evaluator", "synthetic", "--out", str(ro / "s")], capsys)
    finally:
        ro.chmod(0o755)
    assert rc == 2 and len(lines) == 1 and "not writable" in lines[0], lines
    assert list(ro.iterdir()) == []


# -- banners: after the flags are checked, never with --json ----------------------------------------
@pytest.mark.parametrize("argv, field", [
    (["allan", "--hours", "-1"], "--hours"),
    (["allan", "--hours", "-1", "--json"], "--hours"),
    (["allan", "--sensor", "consumer", "--hours", "0.01", "--gyro-hours", "-1"], "--gyro-hours"),
    (["drive", "--scenario", "brake", "--duration", "-1", "--out", "{tmp}/d.parquet"], "--duration"),
    (["drive", "--scenario", "brake", "--ppr", "0", "--out", "{tmp}/d.parquet"], "--ppr"),
    (["drive", "--scenario", "brake", "--physics-hz", "0", "--out", "{tmp}/d.parquet"], "--physics-hz"),
], ids=["allan-hours", "allan-hours-json", "allan-gyro-hours", "drive-duration", "drive-ppr", "drive-physics-hz"])
def test_a_refused_flag_is_one_line_without_a_banner(tmp_path, capsys, argv, field):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    rc, _, lines = _run(argv, capsys)
    assert rc == 2 and len(lines) == 1 and field in lines[0], lines
    assert "simulating" not in lines[0] and not lines[0].startswith("drive:")
    assert list(tmp_path.iterdir()) == []


def test_json_prints_no_banner(tmp_path, capsys):
    rc, out, lines = _run(["allan", "--sensor", "consumer", "--hours", "0.01", "--json"], capsys)
    assert rc == 0 and out.startswith("{") and not any("simulating" in x for x in lines), lines
    rc, out, lines = _run(["drive", "--scenario", "static", "--duration", "2", "--out", str(tmp_path / "d.parquet"),
                           "--json"], capsys)
    assert rc == 0 and out.startswith("{") and not any(x.startswith("drive:") for x in lines), lines


# -- messages that name what is wrong -------------------------------------------------------------
def test_demo_train_typo_names_train(tmp_path, capsys):
    rc, _, lines = _run(["demo", "--train", "hihgway", "--out", str(tmp_path / "demo")], capsys)
    assert rc == 2 and len(lines) == 1 and "--train" in lines[0] and "--scenario" not in lines[0], lines
    assert "hihgway" in lines[0] and "did you mean 'highway'" in lines[0]
    assert not (tmp_path / "demo").exists()


def test_stress_flags_name_what_is_required(tmp_path, capsys):
    rc, _, lines = _run(["stress", "--scenarios", "brake", "--sensors", "consumer", "--out", str(tmp_path / "s")],
                        capsys)
    assert rc == 2 and len(lines) == 1 and "--trainers" in lines[0] and "--seeds" in lines[0], lines
    assert not (tmp_path / "s").exists()
    rc, out, _ = _run(["stress", "--help"], capsys)
    text = " ".join(out.split())
    assert "--trainers and --seeds (or --repeat)" in text


def test_drive_help_lists_every_manoeuvre(capsys):
    from accelcal.sim.path import manoeuvres

    rc, out, _ = _run(["drive", "--help"], capsys)
    text = "".join(out.split())            # argparse wraps lines, at hyphens too
    assert rc == 0 and "stop-and-go" in text
    assert "canonicalmanoeuvre:" + ",".join(manoeuvres.KINDS) + "." in text


def test_repeated_seed_says_so(ws, capsys):
    rc, _, lines = _run(["calibrate", str(ws / "a.parquet"), "--trainer", "linear", "--seeds", "1,1"], capsys)
    assert rc == 2 and len(lines) == 1 and "--seeds" in lines[0] and "twice" in lines[0], lines
    assert "not a comma list" not in lines[0]


# -- an interrupted command leaves none of its outputs ----------------------------------------------
def _interrupt_plot(monkeypatch):
    from accelcal.calib.report import CalibrationReport

    def interrupted(self, path, *a, **k):   # Ctrl-C while the plot is drawn, after --save wrote the model
        raise KeyboardInterrupt

    monkeypatch.setattr(CalibrationReport, "plot", interrupted)


def test_interrupted_calibrate_save_leaves_no_model(ws, tmp_path, capsys, monkeypatch):
    """`calibrate --save m.npz --plot p.png`, Ctrl-C while plotting (after the model was written): exit 130
    and no m.npz (it used to stay)."""
    _interrupt_plot(monkeypatch)
    rc, _, lines = _run(["calibrate", str(ws / "a.parquet"), "--trainer", "linear", "--save", str(tmp_path / "m.npz"),
                         "--plot", str(tmp_path / "p.png"), "--quiet"], capsys)
    assert rc == 130 and lines == ["accelcal calibrate: interrupted"], lines
    assert list(tmp_path.iterdir()) == []


def test_interrupted_forced_replace_restores_the_old_file(ws, tmp_path, capsys, monkeypatch):
    (tmp_path / "m.npz").write_bytes(b"the earlier model")
    _interrupt_plot(monkeypatch)
    rc, _, _ = _run(["calibrate", str(ws / "a.parquet"), "--trainer", "linear", "--save", str(tmp_path / "m.npz"),
                     "--plot", str(tmp_path / "p.png"), "--force", "--quiet"], capsys)
    assert rc == 130
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.npz"]
    assert (tmp_path / "m.npz").read_bytes() == b"the earlier model"


def test_sigint_mid_save_leaves_no_file(ws, tmp_path):
    """A real SIGINT to `accelcal calibrate --save ... --rerun ...` once the model file appears (the
    recording is written after it): exit 130, neither file left."""
    model, rrd = tmp_path / "m.npz", tmp_path / "r.rrd"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "accelcal.cli", "calibrate", str(ws / "a.parquet"), "--trainer",
                             "linear", "--save", str(model), "--rerun", str(rrd), "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    deadline = time.time() + 120
    while not model.exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.005)
    if proc.poll() is not None:
        pytest.skip("the command finished before the model file could be seen")
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    if proc.returncode == 0:
        pytest.skip("the command finished before the signal arrived")
    assert proc.returncode == 130, err.decode()[-2000:]
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_an_exception_inside_the_atomic_writer_leaves_no_file(tmp_path):
    from accelcal.core import atomic

    with pytest.raises(RuntimeError):
        with atomic.atomic_path(tmp_path / "x.bin") as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("mid-write")
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(FileNotFoundError):          # no folder is made for a target
        with atomic.atomic_path(tmp_path / "no" / "x.bin") as tmp:
            tmp.write_bytes(b"x")
    assert list(tmp_path.iterdir()) == []


def test_the_cli_rule_is_written_in_the_outputs_module():
    from accelcal.core import outputs

    doc = " ".join((outputs.__doc__ or "").split())
    assert "an existing file is never replaced without ``--force``" in doc
    assert "a missing parent folder is an error, not created" in doc
