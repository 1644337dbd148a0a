"""Faults and bad input, table-driven (issue 23): every case runs the CLI in-process and asserts its exit
code, a one-line message on stderr naming the file or the field, and the md5 of every input and every
pre-existing output unchanged, with nothing new left in the workspace. Then the defects of issue 23
one by one: data loss, optimistic scores, recordings, `apply --json`, beats_floor."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet  # noqa: F401  (pa.parquet)
import pyarrow.csv as pcsv
import pytest

from accelcal.cli import main
from accelcal.core.drive import Drive
from accelcal.sim.pipeline import generate_drive
from faultcase import md5s, run_case


def _md5s(folder: Path) -> dict[str, str]:
    return md5s(folder, skip_cache=True)


def _to_csv(drive: Drive, path: Path, columns=("t", "a_raw_x", "a_raw_y", "a_raw_z", "f_band_x", "f_band_y",
                                                "f_band_z"), rows=None) -> Path:
    cols = {c: np.asarray(drive[c], dtype=np.float64) for c in columns}
    if rows is not None:
        cols = {c: v[rows] for c, v in cols.items()}
    pcsv.write_csv(pa.table(cols), path)
    return path


@pytest.fixture(scope="module")
def ws(tmp_path_factory):
    """A workspace: two drives of one unit, a model, a recording, a sweep spec, a saved recording."""
    root = tmp_path_factory.mktemp("faults")
    kw = dict(sensor="consumer", truth="kinematic", duration=20.0, unit_seed=1)
    a, b = generate_drive("slalom", seed=1, **kw), generate_drive("slalom", seed=2, **kw)
    a.save(root / "a.parquet")
    b.save(root / "b.parquet")
    assert main(["calibrate", str(root / "a.parquet"), "--trainer", "linear", "--axes", "xyz",
                 "--save", str(root / "m.npz"), "--quiet"]) == 0
    _to_csv(a, root / "rec.csv")
    t = np.asarray(a["t"])
    _to_csv(a, root / "gap.csv", rows=~((t > 5.0) & (t <= 8.0)))     # a recording with a finding to report
    (root / "sweep.toml").write_text('scenarios = ["brake"]\nsensors = ["consumer"]\nseeds = 1\ntrainers = ["linear"]\n'
                                     'duration = 10.0\n')
    (root / "a.rrd").write_bytes(b"not really a recording, but a file view must not replace")
    (root / "notes.txt").write_text("a file that is no drive\n")
    highway = (Path(__file__).resolve().parents[1] / "scenarios" / "highway.toml").read_text()
    (root / "zero.toml").write_text(highway.replace("lanes_count = 4", "lanes_count = 0"))
    (root / "link.parquet").symlink_to(root / "a.parquet")
    return root


def P(name):   # a path in the workspace, filled in per case
    return "{ws}/" + name


#: (id, argv, exit code, what the one-line message must name)
CASES = [
    # data loss: no command writes over one of its inputs
    ("calibrate-save-over-drive", ["calibrate", P("a.parquet"), "--trainer", "linear", "--save", P("a.parquet")], 2,
     "--save"),
    ("calibrate-save-over-drive-npz", ["calibrate", P("a.parquet"), "--trainer", "linear", "--save", P("m.npz"),
                                       "--test", P("m.npz")], 2, "m.npz"),
    ("calibrate-plot-over-test", ["calibrate", P("a.parquet"), "--test", P("b.parquet"), "--trainer", "linear",
                                  "--plot", P("b.parquet")], 2, "--plot"),
    ("calibrate-rerun-ext", ["calibrate", P("a.parquet"), "--trainer", "linear", "--rerun", P("x.png")], 2, "--rerun"),
    ("calibrate-two-outputs-one-file", ["calibrate", P("a.parquet"), "--trainer", "linear", "--plot", P("p.png"),
                                        "--plot-regression", P("p.png")], 2, "--plot-regression"),
    ("calibrate-plot-parquet", ["calibrate", P("a.parquet"), "--trainer", "linear", "--plot", P("x.parquet")], 2,
     "--plot"),
    ("apply-out-over-drive", ["apply", P("m.npz"), P("a.parquet"), "--out", P("a.parquet")], 2, "a.parquet"),
    ("apply-out-over-drive-dotted", ["apply", P("m.npz"), P("a.parquet"), "--out", P("./a.parquet")], 2, "--out"),
    ("apply-out-over-link", ["apply", P("m.npz"), P("a.parquet"), "--out", P("link.parquet")], 2, "link.parquet"),
    ("apply-out-over-model", ["apply", P("m.npz"), P("a.parquet"), "--out", P("m.npz")], 2, "--out"),
    ("apply-out-ext", ["apply", P("m.npz"), P("a.parquet"), "--out", P("c.txt")], 2, "--out"),
    ("import-out-over-input", ["import", P("rec.csv"), "--out", P("rec.csv")], 2, "--out"),
    ("drive-out-under-a-file", ["drive", "--scenario", "brake", "--duration", "5", "--out", P("notes.txt/x.parquet")],
     2, "notes.txt"),
    ("drive-out-ext", ["drive", "--scenario", "brake", "--out", P("x.csv")], 2, "--out"),
    ("view-default-exists", ["view", P("a.parquet")], 2, "--save"),
    ("view-save-over-drive", ["view", P("a.parquet"), "--save", P("a.parquet")], 2, "--save"),
    ("view-png-ext", ["view", P("a.parquet"), "--png", P("x.jpg"), "--save", P("v.rrd")], 2, "--png"),
    ("allan-save-ext", ["allan", "--sensor", "consumer", "--hours", "0.01", "--save", P("x.csv")], 2, "--save"),
    ("drives-plot-ext", ["drives", P("a.parquet"), "--plot", P("x.parquet")], 2, "--plot"),
    ("paper-plot-ext", ["paper", "--plot", P("x.svg")], 2, "--plot"),
    # optimistic scores
    ("test-is-train", ["calibrate", P("a.parquet"), "--test", P("a.parquet"), "--trainer", "linear"], 2, "--test"),
    ("test-is-train-by-link", ["calibrate", P("a.parquet"), "--test", P("link.parquet"), "--trainer", "linear"], 2,
     "--test"),
    # bad numbers and names
    ("turn-on-sigma-negative", ["calibrate", P("a.parquet"), "--turn-on-sigma", "-1"], 2, "--turn-on-sigma"),
    ("hidden-zero", ["calibrate", P("a.parquet"), "--hidden", "0"], 2, "hidden"),
    ("axes-unknown", ["calibrate", P("a.parquet"), "--axes", "q"], 2, "--axes"),
    ("trainer-unknown", ["calibrate", P("a.parquet"), "--trainer", "levenberg"], 2, "trainer"),
    ("online-unknown", ["calibrate", P("a.parquet"), "--online", "magic"], 2, "--online"),
    ("drive-missing", ["calibrate", P("nope.parquet")], 2, "nope.parquet"),
    ("drive-not-a-drive", ["calibrate", P("notes.txt")], 2, "notes.txt"),
    ("model-not-a-model", ["apply", P("a.parquet"), P("b.parquet"), "--out", P("c.parquet")], 2, "a.parquet"),
    ("duration-negative", ["drive", "--scenario", "brake", "--duration", "-3", "--out", P("d.parquet")], 2,
     "--duration"),
    ("duration-huge", ["drive", "--scenario", "brake", "--duration", "1e9", "--out", P("d.parquet")], 2, "--duration"),
    ("scenario-unknown", ["drive", "--scenario", "nowhere", "--out", P("d.parquet")], 2, "nowhere"),
    ("sensor-unknown", ["drive", "--scenario", "brake", "--sensor", "quantum", "--out", P("d.parquet")], 2, "quantum"),
    ("sensor-override-bad", ["drive", "--scenario", "brake", "--set", "noise.density_ug=-5", "--out",
                             P("d.parquet")], 2, "noise.density_ug"),
    ("driver-unknown", ["drive", "--scenario", "highway", "--driver", "sleepy", "--out", P("d.parquet")], 2,
     "--driver"),
    ("stress-out-is-file", ["stress", P("sweep.toml"), "--out", P("notes.txt")], 2, "notes.txt"),
    ("stress-spec-missing", ["stress", P("none.toml"), "--out", P("o")], 2, "none.toml"),
    ("stress-progress-bad", ["stress", P("sweep.toml"), "--out", P("o"), "--progress", "loud"], 2, "--progress"),
    ("sensors-show-unknown", ["sensors", "--show", "quantum"], 2, "quantum"),
    ("demo-repeats-zero", ["demo", "--repeats", "0", "--out", P("demo")], 2, "--repeats"),
    ("import-map-missing-column", ["import", P("rec.csv"), "--map", "a_raw_x=nope", "--out", P("r.parquet")], 2,
     "--map"),
    ("import-resample-zero", ["import", P("rec.csv"), "--resample", "0", "--out", P("r.parquet")], 2, "--resample"),
    ("import-resample-negative-with-findings", ["import", P("gap.csv"), "--resample", "-5", "--out", P("r.parquet")], 2,
     "--resample"),
    ("allan-on-a-moving-drive", ["allan", P("a.parquet")], 2, "column 'v'"),
    ("lanes-count-zero", ["drive", "--scenario", P("zero.toml"), "--duration", "5", "--out", P("d.parquet")], 2,
     "lanes_count"),
    ("apply-kalman-without-encoder", ["apply", P("m.npz"), P("rec.csv"), "--online", "kalman", "--out",
                                      P("c.parquet")], 2, "--online"),
]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_fault(ws, capsys, case):
    run_case(main, ws, capsys, case)


def test_there_are_at_least_forty_cases():
    assert len(CASES) >= 40


def test_json_error_on_stdout(ws, capsys):
    rc = main(["apply", str(ws / "m.npz"), str(ws / "a.parquet"), "--out", str(ws / "a.parquet"), "--json"])
    out, _ = capsys.readouterr()
    assert rc == 2 and json.loads(out)["error"]["field"] == "--out"


# -- the defects of issue 23, one test each ------------------------------------------------------
def test_apply_json_works_on_an_offset_only_axis_and_keeps_the_drive(ws, tmp_path, capsys):
    """Defect 4: `apply --json` crashed (NaN sigma of an offset-only axis), the file got an all-NaN
    column and no metadata. Now: JSON, finite columns only, the drive's metadata and columns kept."""
    brake = generate_drive("brake", sensor="consumer", truth="kinematic", duration=15.0, seed=3, unit_seed=1)
    brake.save(tmp_path / "brake.parquet")          # y and z hardly move: offset-only there
    assert main(["calibrate", str(tmp_path / "brake.parquet"), "--trainer", "lm", "--axes", "xyz", "--features",
                 "taps", "--hidden", "3", "--save", str(tmp_path / "m.npz"), "--quiet"]) == 0
    capsys.readouterr()
    rc = main(["apply", str(tmp_path / "m.npz"), str(ws / "b.parquet"), "--out", str(tmp_path / "c.parquet"),
               "--json"])
    out, err = capsys.readouterr()
    res = json.loads(out)
    assert rc == 0 and "Traceback" not in err
    d = Drive.load(tmp_path / "c.parquet")                 # a drive: view and drives read it
    assert all(np.isfinite(v).all() for v in d.columns.values())
    assert d.meta["seeds"] == Drive.load(ws / "b.parquet").meta["seeds"] and d.meta["applied"]["model_trainer"] == "lm"
    assert res["left_out"] and all(c.endswith("_std") for c in res["left_out"])
    assert main(["drives", str(tmp_path / "c.parquet"), "--quiet"]) == 0


def test_default_view_name_needs_force(ws, tmp_path, capsys):
    """Defect 1: `view DRIVE` without --save replaced an existing DRIVE.rrd."""
    shutil.copy(ws / "a.parquet", tmp_path / "a.parquet")
    (tmp_path / "a.rrd").write_bytes(b"keep me")
    assert main(["view", str(tmp_path / "a.parquet"), "--quiet"]) == 2
    assert (tmp_path / "a.rrd").read_bytes() == b"keep me"
    assert main(["view", str(tmp_path / "a.parquet"), "--force", "--quiet"]) == 0
    assert (tmp_path / "a.rrd").read_bytes() != b"keep me"


def test_driver_style_is_another_drive():
    """Defect 2: `drive --driver aggressive` shared its power-up and noise with the normal drive of the
    same seed (noise correlation 0.94)."""
    from accelcal.sim.path import scenario, scenario_spec
    from accelcal.sim import pipeline

    kw = dict(sensor="consumer", truth="kinematic", seed=3, unit_seed=1)
    normal = pipeline.generate_drive("highway", duration=10.0, **kw)
    spec = scenario_spec.with_style(scenario.load_scenario("highway"), "aggressive")
    fast = pipeline.generate_drive(scenario.reference_path(spec, seed=3, duration=10.0), **kw)
    assert normal.meta["drive_key"] == "highway" and fast.meta["drive_key"].startswith("highway#")
    assert normal.meta["power_up"] != fast.meta["power_up"]
    # the white noise, first differences of the error (the slow warm-up drift is alike in both by design)
    e1 = np.diff(normal["a_raw_z"] - normal["f_band_z"])
    e2 = np.diff(fast["a_raw_z"] - fast["f_band_z"])
    n = min(len(e1), len(e2))
    assert abs(np.corrcoef(e1[:n], e2[:n])[0, 1]) < 0.1


def test_test_drive_equal_to_training_drive_is_refused_or_flagged(ws, capsys):
    """Defect 2: `calibrate d --test d` was accepted (test rows = training rows)."""
    assert main(["calibrate", str(ws / "a.parquet"), "--test", str(ws / "a.parquet"), "--trainer", "linear",
                 "--quiet"]) == 2
    capsys.readouterr()
    assert main(["calibrate", str(ws / "a.parquet"), "--test", str(ws / "a.parquet"), "--trainer", "linear",
                 "--allow-same-drive", "--json", "--quiet"]) == 0
    rows = json.loads(capsys.readouterr()[0])["results"]
    assert rows and all(r["same_drive"] for r in rows)


def _defective(drive: Drive, rng) -> np.ndarray:
    """Rows kept of a recording with a 20 s gap and 1 % of samples dropped, and ±3 ms of timestamp jitter."""
    n = drive.n
    keep = np.ones(n, dtype=bool)
    t = np.asarray(drive["t"])
    keep[(t > 40.0) & (t <= 60.0)] = False                      # the logger stopped for 20 s
    keep[rng.choice(n, size=n // 100, replace=False)] = False  # 1 % dropped
    return keep


def test_recording_defects_reported_and_resampled(tmp_path, capsys):
    """Done-when of issue 23: a recording with a 20 s gap, 1 % dropped samples and ±3 ms jitter: import
    reports each; import --resample 100 then calibrate scores within 10 % of the clean recording."""
    d = generate_drive("slalom", sensor="consumer", truth="kinematic", duration=120.0, seed=4, unit_seed=2)
    rng = np.random.default_rng(0)
    clean = _to_csv(d, tmp_path / "clean.csv")
    keep = _defective(d, rng)
    cols = {c: np.asarray(d[c], dtype=np.float64)[keep] for c in ("t", "a_raw_x", "a_raw_y", "a_raw_z",
                                                                    "f_band_x", "f_band_y", "f_band_z")}
    cols["t"] = cols["t"] + rng.uniform(-0.003, 0.003, size=len(cols["t"]))
    pcsv.write_csv(pa.table(cols), tmp_path / "bad.csv")
    rc = main(["import", str(tmp_path / "bad.csv"), "--out", str(tmp_path / "bad_raw.parquet"), "--json"])
    out, err = capsys.readouterr()
    tb = json.loads(out)["findings"]["time"]
    assert rc == 0 and tb["longest_gap_s"] == pytest.approx(20.0, abs=0.05)
    assert tb["dropped"] >= 2000 + len(d.t) // 100 - 50                      # the gap's rows and the 1 %
    # a step between two instants each off by uniform +/-3 ms: sd sqrt(2) x 1.73 = 2.45 ms
    assert 2.2 < tb["jitter_ms"] < 2.7
    assert tb["rate_hz"] == pytest.approx(100.0, rel=5e-4)     # the nominal rate (a median step read 99.71)
    assert "gaps" in err and "jitter" in err
    for name, src, extra in (("clean", clean, []), ("fixed", tmp_path / "bad.csv", ["--resample", "100"])):
        assert main(["import", str(src), "--out", str(tmp_path / f"{name}.parquet"), "--quiet", *extra]) == 0
    capsys.readouterr()
    rmse = {}
    for name in ("clean", "fixed"):
        assert main(["calibrate", str(tmp_path / f"{name}.parquet"), "--trainer", "linear", "--axes", "xy",
                     "--features", "taps", "--json", "--quiet"]) == 0
        rows = json.loads(capsys.readouterr()[0])["results"]
        rmse[name] = np.array([r["rmse"] for r in rows])
    assert (np.abs(rmse["fixed"] / rmse["clean"] - 1.0) <= 0.10).all(), rmse
    # the resampled file is on the grid, with no rows invented in the gap
    fixed = Drive.load(tmp_path / "fixed.parquet")
    assert fixed.meta["odr_hz"] == 100.0 and fixed.meta["resampled"]["method"].startswith("linear")
    assert not ((fixed.t > 40.5) & (fixed.t < 59.5)).any()


def test_calibrate_leaves_out_rows_across_a_gap(tmp_path, capsys):
    """Without --resample the gap is kept, and the rows whose delayed inputs span it are left out and counted."""
    d = generate_drive("slalom", sensor="consumer", truth="kinematic", duration=40.0, seed=5, unit_seed=2)
    t = np.asarray(d["t"])
    _to_csv(d, tmp_path / "gap.csv", rows=~((t > 10.0) & (t <= 15.0)))
    assert main(["import", str(tmp_path / "gap.csv"), "--out", str(tmp_path / "gap.parquet"), "--quiet"]) == 0
    capsys.readouterr()
    assert main(["calibrate", str(tmp_path / "gap.parquet"), "--trainer", "linear", "--features", "taps", "--json",
                 "--quiet"]) == 0
    info = json.loads(capsys.readouterr()[0])["info"]
    from accelcal.calib.features import resolve
    # the rows right after the one gap whose delayed inputs a_o(k-d), d <= max_delay, are from before it
    assert list(info["masked_rows"].values()) == [resolve("taps", ("x",), 0).max_delay]


def test_time_in_milliseconds_is_refused_then_read(tmp_path, capsys):
    """Smaller defect: millisecond timestamps went through as seconds."""
    d = generate_drive("brake", sensor="consumer", truth="kinematic", duration=10.0, seed=1, unit_seed=1)
    cols = {"t": np.asarray(d["t"]) * 1e3, **{c: np.asarray(d[c]) for c in ("a_raw_x", "a_raw_y", "a_raw_z")}}
    pcsv.write_csv(pa.table(cols), tmp_path / "ms.csv")
    assert main(["import", str(tmp_path / "ms.csv"), "--out", str(tmp_path / "ms.parquet"), "--quiet"]) == 2
    err = capsys.readouterr()[1]
    assert "--time-unit ms" in err and not (tmp_path / "ms.parquet").exists()
    assert main(["import", str(tmp_path / "ms.csv"), "--out", str(tmp_path / "ms.parquet"), "--time-unit", "ms",
                 "--quiet"]) == 0
    assert Drive.load(tmp_path / "ms.parquet").meta["odr_hz"] == pytest.approx(100.0, rel=1e-6)


def test_clipped_axis_is_found_and_left_out(tmp_path, capsys):
    """Smaller defect: a sensor saturated at 0.2 g reported a "perfect" z."""
    d = generate_drive("slalom", sensor="consumer", truth="kinematic", duration=20.0, seed=1, unit_seed=1,
                       sensor_overrides={"output.range_g": 0.6})
    d.save(tmp_path / "clip.parquet")
    # z sits at the +-0.6 g rail on every row: nothing to calibrate, said so
    assert main(["calibrate", str(tmp_path / "clip.parquet"), "--trainer", "linear", "--axes", "z", "--quiet"]) == 2
    err = capsys.readouterr()[1]
    assert "rail" in err and len(err.strip().splitlines()) == 1
    # y reaches it in the slalom's turns: those rows are left out, the rest calibrated (on y's own inputs: the
    # plain features read z too, whose rail then leaves out every row, which the first call shows)
    assert main(["calibrate", str(tmp_path / "clip.parquet"), "--trainer", "lm", "--axes", "y", "--features", "paper",
                 "--json",
                 "--save", str(tmp_path / "y.npz"), "--quiet"]) == 0
    info = json.loads(capsys.readouterr()[0])["info"]
    left = sum(info["masked_rows"].values())
    assert left > 100
    # apply leaves out the same rows: those of the raw axes the model reads (z's rail is not y's)
    assert main(["apply", str(tmp_path / "y.npz"), str(tmp_path / "clip.parquet"), "--out", str(tmp_path / "c.parquet"),
                 "--json", "--quiet"]) == 0
    assert json.loads(capsys.readouterr()[0])["rows_left_out"] == left


def test_beats_floor_is_flagged():
    """Defect 6: LM beat floor_filtered on brake cells without a word: rows now say beats_floor."""
    from accelcal.calib.api import calibrate
    from accelcal.evaluate.oracle import oracle_floor

    kw = dict(sensor="consumer", truth="kinematic", duration=20.0, unit_seed=1)
    train = [generate_drive("brake", seed=1, **kw)]
    test = [generate_drive("brake", seed=2, **kw)]
    rep = calibrate(train, test=test, trainers=("lm", "linear"), axes="x", floor=oracle_floor, seed=0)
    for r in rep.rows:
        assert r["beats_floor"] == (r["rmse"] < r["floor_filtered"])
    assert "beats_floor" in rep.rows[0]


def test_drives_folder_skips_foreign_parquet(ws, tmp_path, capsys):
    """Smaller defect: `drives DIR` aborted on the first Parquet file that is no drive."""
    shutil.copy(ws / "a.parquet", tmp_path / "a.parquet")
    pa.parquet.write_table(pa.table({"x": [1.0, 2.0]}), tmp_path / "other.parquet")
    assert main(["drives", str(tmp_path), "--json", "--quiet"]) == 0
    out, err = capsys.readouterr()
    res = json.loads(out)
    assert len(res["drives"]) == 1 and [Path(s["path"]).name for s in res["skipped"]] == ["other.parquet"]
    assert "skipped" in err
    assert main(["drives", str(tmp_path / "other.parquet"), "--quiet"]) == 2      # named: it must be a drive


def test_stress_takes_progress_off_and_sweeps_lists_the_shipped(capsys):
    from accelcal.cli import build_parser

    args = build_parser().parse_args(["stress", "example", "--out", "x", "--progress", "off"])
    assert args.progress == "off"
    assert main(["sweeps", "--json"]) == 0
    names = {s["name"] for s in json.loads(capsys.readouterr()[0])["sweeps"]}
    assert {"example", "roads-drivers"} <= names


def test_training_curve_is_in_the_units_it_says(ws):
    """Defect 6: the training curve of `calibrate --plot` read 0.15-0.7 m/s^2 where the table said
    0.013-0.031 (three outputs scaled by one mean span). One output: m/s^2, equal to the model's own
    training RMSE at its best iteration; several: normalized, and labelled so."""
    from accelcal.calib.api import calibrate
    from accelcal.calib.plots import rmse_curve, rmse_unit

    d = Drive.load(ws / "a.parquet")
    for axes in ("x", "xyz"):
        rep = calibrate([d], trainers=("lm",), axes=axes, features="taps", hidden=(3,), seed=0, with_uncertainty=False)
        m = rep.models["lm"]
        it, tr, _ = rmse_curve(m)
        k = list(it).index(m.best_iteration)
        if axes == "x":
            assert rmse_unit(m) == "m/s^2"
            from accelcal.calib.protocol import make_parts, truth_columns
            from accelcal.calib.features import resolve
            cols = truth_columns("truth", ("x",), "band", [d])
            part = make_parts(d, 0, resolve("taps", ("x",), 0), cols, ("x",), (0.70, 0.15, 0.15))[0]
            direct = np.sqrt(np.mean((part.T - m.predict_inputs(part.X)) ** 2))
            assert tr[k] == pytest.approx(direct, rel=1e-6)
        else:
            assert rmse_unit(m).startswith("normalized")


# --- issue 35's slips ------------------------------------------------------------------------------

def test_every_listed_scenario_drives_and_a_fileless_manoeuvre_too(tmp_path, capsys):
    """`accelcal scenarios` listed `lane-change` (a built-in manoeuvre no file names) while `drive
    --scenario lane-change` exited 2 with "unknown scenario 'lane-change' (did you mean 'lane-change'?)":
    every listed name passes drive's check, and the manoeuvre drives to the pipeline's own drive."""
    from accelcal.core.errors import BadInput, did_you_mean
    from accelcal.sim import pipeline
    from accelcal.sim.path import manoeuvres, scenario

    assert main(["scenarios", "--json"]) == 0
    names = [r["name"] for r in json.loads(capsys.readouterr().out)["scenarios"]]
    fileless = [n for n in manoeuvres.KINDS if n not in scenario._scenario_files()]
    assert "lane-change" in fileless and set(fileless) <= set(names)
    for n in names:
        spec = scenario.check_scenario(n)
        assert (spec is None) == (n in fileless), n
    out = tmp_path / "lc.parquet"
    rc = main(["drive", "--scenario", "lane-change", "--duration", "3", "--out", str(out), "--quiet", "--json"])
    assert rc == 0, capsys.readouterr().err
    assert json.loads(capsys.readouterr().out)["scenario"] == "lane-change"
    want = pipeline.generate_drive("lane-change", duration=3.0)
    got = Drive.load(out)
    assert set(got.columns) == set(want.columns)
    for k, v in want.columns.items():
        np.testing.assert_array_equal(got[k], v, err_msg=k)
    # a name that is known but not a file is never its own "did you mean"
    with pytest.raises(BadInput) as exc:
        scenario.load_scenario("lane-change")
    assert "did you mean" not in str(exc.value) and "built-in manoeuvre" in str(exc.value)
    assert did_you_mean("lane-change", manoeuvres.KINDS) == ""
    assert main(["drive", "--scenario", "lane-change", "--driver", "calm", "--out", str(tmp_path / "x.parquet"),
                 "--quiet"]) == 2
    assert "--driver" in capsys.readouterr().err


def test_the_synthetic_evaluator_sweeps_keys_the_sensor_schema_knows():
    """The stand-in evaluator read `bias.instability_ug`, a key the sensor schema rejects (a sweep of it
    fails on the real evaluator): each key it follows is a schema key, and sweeping it moves the cell."""
    from accelcal.evaluate.stress import synthetic
    from accelcal.sim.sensor.spec import SensorSpec

    schema = SensorSpec.schema()
    for key in (synthetic.NOISE_KEY, synthetic.INSTABILITY_KEY):
        sec, name = key.split(".")
        assert name in schema.get(sec, {}), key

        def raw(value):
            cell = {"scenario": "brake", "sensor": "consumer", "params": {key: value}, "seed": 0, "trainer": "lm",
                    "protocol": "same"}
            return synthetic.evaluate({"cell": cell, "settings": {"axes": ["x"]}, "options": {}})["rows"][0]["raw_rmse"]

        assert raw(1000.0) > raw(10.0), key


# -- a real drive's segment, broken one way at a time (issue 36) -------------------------------------------
SEGMENT = Path(__file__).resolve().parent / "data" / "comma2k19" / "b0c9d2329ad1606b_2018-08-02--08-34-47" / "40"
ACC = "processed_log/IMU/accelerometer"
SPEED = "processed_log/CAN/speed"


def _save(path: Path, a) -> None:
    with open(path, "wb") as fh:          # numpy.save without the .npy suffix, as the dataset is laid out
        np.save(fh, a)


def _load(seg: Path, rel: str):
    return np.load(seg / rel, allow_pickle=False)


def _truncate(seg):
    p = seg / ACC / "value"
    p.write_bytes(p.read_bytes()[:1000])


def _shuffle(seg):
    t = _load(seg, f"{SPEED}/t")
    _save(seg / SPEED / "t", np.random.default_rng(0).permutation(t))


def _missing(seg):
    shutil.rmtree(seg / "processed_log/CAN/wheel_speed")


def _length(seg):
    t = _load(seg, "processed_log/IMU/gyro_uncalibrated/t")
    _save(seg / "processed_log/IMU/gyro_uncalibrated/t", t[:-7])


def _many_nan(seg):
    v = _load(seg, f"{SPEED}/value").copy()
    v[::4] = np.nan
    _save(seg / SPEED / "value", v)


def _not_a_segment(seg):
    shutil.rmtree(seg / "processed_log")
    shutil.rmtree(seg / "global_pose")
    (seg / "readme.txt").write_text("an empty folder\n")


def _file_for_a_stream(seg):
    shutil.rmtree(seg / ACC)
    (seg / ACC).write_bytes(b"a file where a stream folder should be")


def _corrupt(seg):
    (seg / "global_pose/frame_positions").write_bytes(b"\x93NUMPY garbage that is no header")


def _empty(seg):
    d = seg / "processed_log/GNSS/live_gnss_ublox"
    _save(d / "t", np.zeros(0))
    _save(d / "value", np.zeros((0, 6)))


def _pickled(seg):
    with open(seg / SPEED / "value", "wb") as fh:
        np.save(fh, np.array([{"speed": 1.0}] * 10, dtype=object), allow_pickle=True)


def _not_unit_quaternion(seg):
    q = _load(seg, "global_pose/frame_orientations").copy()
    q[100] *= 2.0
    _save(seg / "global_pose/frame_orientations", q)


def _inf_time(seg):
    t = _load(seg, "global_pose/frame_times").copy()
    t[50] = np.inf
    _save(seg / "global_pose/frame_times", t)


def _wrong_width(seg):
    v = _load(seg, "processed_log/CAN/wheel_speed/value")
    _save(seg / "processed_log/CAN/wheel_speed/value", v[:, :3])


def _no_overlap(seg):
    t = _load(seg, f"{SPEED}/t")
    _save(seg / SPEED / "t", t + 1000.0)
    _save(seg / "processed_log/CAN/wheel_speed/t", t + 1000.0)


#: (id, how the copy is broken, extra argv, what the one line must name)
SEGMENT_CASES = [
    ("segment-stream-truncated", _truncate, [], "accelerometer"),
    ("segment-time-shuffled", _shuffle, [], "CAN/speed: 't': t is not strictly increasing"),
    ("segment-stream-missing", _missing, [], "wheel_speed"),
    ("segment-t-and-value-lengths-differ", _length, [], "gyro_uncalibrated"),
    ("segment-mostly-nan", _many_nan, [], "CAN/speed"),
    ("segment-folder-not-a-segment", _not_a_segment, [], "not a comma2k19 segment"),
    ("segment-file-where-a-stream-folder-is", _file_for_a_stream, [], "accelerometer"),
    ("segment-corrupt-npy", _corrupt, [], "frame_positions"),
    ("segment-empty-stream", _empty, [], "live_gnss_ublox"),
    ("segment-pickled-array", _pickled, [], "CAN/speed"),
    ("segment-quaternion-not-unit", _not_unit_quaternion, [], "frame_orientations"),
    ("segment-time-not-finite", _inf_time, [], "frame_times"),
    ("segment-value-width", _wrong_width, [], "wheel_speed"),
    ("segment-streams-do-not-overlap", _no_overlap, [], "CAN"),
    ("segment-can-latency-not-a-number", None, ["--can-latency", "soon"], "--can-latency"),
    ("segment-with-a-table-flag", None, ["--map", "t=time"], "--map"),
    ("streams-unknown-stream", None, None, "--stream"),
]


@pytest.mark.parametrize("case", SEGMENT_CASES, ids=[c[0] for c in SEGMENT_CASES])
def test_segment_fault(tmp_path, capsys, case):
    name, breaker, extra, names = case
    seg = tmp_path / "seg"
    shutil.copytree(SEGMENT, seg)
    if breaker is not None:
        breaker(seg)
    if extra is None:          # the generic form: a stream name it does not know
        argv = ["import", "--format", "streams", "--stream", "acel=x.csv", "--out", "{ws}/out.parquet"]
    else:
        argv = ["import", "{ws}/seg", "--format", "comma2k19", *extra, "--out", "{ws}/out.parquet"]
    run_case(main, tmp_path, capsys, (name, argv, 2, names))
    assert not (tmp_path / "out.parquet").exists()


def test_segment_that_is_a_file_and_an_out_that_exists(tmp_path, capsys):
    (tmp_path / "seg.tar").write_bytes(b"an archive, not a folder")
    run_case(main, tmp_path, capsys, ("file", ["import", "{ws}/seg.tar", "--format", "comma2k19", "--out",
                                               "{ws}/o.parquet"], 2, "is a file"))
    (tmp_path / "o.parquet").write_bytes(b"an earlier drive")
    run_case(main, tmp_path, capsys, ("exists", ["import", str(SEGMENT), "--format", "comma2k19", "--out",
                                                 "{ws}/o.parquet"], 2, "--out"))
    assert (tmp_path / "o.parquet").read_bytes() == b"an earlier drive"


def test_a_few_nan_rows_in_a_smooth_stream_are_masked_and_reported(tmp_path, capsys):
    seg = tmp_path / "seg"
    shutil.copytree(SEGMENT, seg)
    v = _load(seg, f"{SPEED}/value").copy()
    v[[1000, 1001, 3000]] = np.nan                 # two neighbours and one alone: 3 of 4974 samples
    _save(seg / SPEED / "value", v)
    a = _load(seg, f"{ACC}/value").copy()
    a[2000] = np.nan                               # and one accelerometer row
    _save(seg / ACC / "value", a)
    out = tmp_path / "d.parquet"
    assert main(["import", str(seg), "--format", "comma2k19", "--out", str(out), "--quiet", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    masked = {m["stream"]: m["nonfinite_samples"] for m in res["masked_nonfinite"]}
    assert masked == {"speed": 3, "accel": 1}
    d = Drive.load(out)
    assert all(np.isfinite(c).all() for c in d.columns.values())
    clean = tmp_path / "clean.parquet"
    assert main(["import", str(SEGMENT), "--format", "comma2k19", "--out", str(clean), "--quiet"]) == 0
    assert d.n == Drive.load(clean).n - 1          # the accelerometer's NaN row is the only row lost
