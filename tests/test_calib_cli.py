"""`accelcal calibrate` and `accelcal apply` end to end (in-process), bad input -> exit 2."""
import json

import numpy as np
import pyarrow as pa
import pyarrow.csv as pcsv
import pyarrow.parquet as pq
import pytest

from accelcal.cli import main
from accelcal.core.drive import Drive
from accelcal.calib.synthetic import synthetic_drive


#: the paper's protocol (the plain command's defaults are the three axes' inputs and axes, issue 37): these
#: tests are of the command's mechanics on one axis, written for it
PAPER = ["--features", "paper", "--axes", "x"]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("calib")
    train = synthetic_drive(2500, seed=11)
    test = synthetic_drive(1200, seed=12)
    train.save(d / "train.parquet")
    test.save(d / "test.parquet")
    # an imported recording: CSV with the user's own column names
    cols = {"time": train["t"], "ax": train["a_raw_x"], "ay": train["a_raw_y"], "az": train["a_raw_z"],
            "ref": train["a_enc"]}
    pcsv.write_csv(pa.table(cols), d / "rec.csv")
    return d


def run_json(capsys, argv):
    rc = main(argv + ["--json"])
    out, err = capsys.readouterr()
    return rc, (json.loads(out) if rc == 0 else None), err


def test_calibrate_json_shape_save_apply(files, capsys, tmp_path):
    model = tmp_path / "lm.npz"
    plot = tmp_path / "c.png"
    rc, res, _ = run_json(capsys, ["calibrate", str(files / "train.parquet"), "--trainer", "lm,linear",
                                   "--test", str(files / "test.parquet"), "--save", str(model),
                                   "--plot", str(plot), "--epochs", "30", *PAPER])
    assert rc == 0
    rows = res["results"]
    assert [(r["trainer"], r["axis"]) for r in rows] == [("lm", "x"), ("linear", "x")]
    for r in rows:
        assert {"trainer", "axis", "rmse", "raw_rmse", "reduction_pct", "floor_static", "floor_filtered",
                "scored_against", "iterations", "seconds"} <= set(r)
        assert r["rmse"] < r["raw_rmse"]
    assert model.is_file() and plot.stat().st_size > 1000
    out = tmp_path / "cal.parquet"
    rc, res2, _ = run_json(capsys, ["apply", str(model), str(files / "test.parquet"), "--out", str(out)])
    assert rc == 0 and res2["rows"] == 1200
    t = pq.read_table(out)
    # issue 16: the predictive std; issue 23: the drive's own columns and metadata come along, so the
    # applied file is a drive that view, drives and calibrate read
    src = pq.read_table(files / "test.parquet")
    assert t.column_names == [*[c for c in src.column_names if c != "t"], "t", "a_cal_x", "a_cal_x_std"] or \
        set(t.column_names) == set(src.column_names) | {"a_cal_x", "a_cal_x_std"}
    applied = Drive.load(out)
    assert applied.meta["applied"]["model_trainer"] == "lm" and applied.meta["scenario"] == Drive.load(
        files / "test.parquet").meta["scenario"]
    # apply reproduces the calibrate-time test RMSE on the same rows (the whole test drive)
    assert res2["rmse"]["x"] == pytest.approx(rows[0]["rmse"], rel=1e-9)


def test_calibrate_all_trainers_human_output(files, capsys):
    rc = main(["calibrate", str(files / "train.parquet"), "--trainer", "all", "--epochs", "5"])
    out, _ = capsys.readouterr()
    assert rc == 0
    for name in ("lm", "gn", "gd", "adam", "linear", "none"):
        assert f"\n{name} " in out


def test_calibrate_imported_recording_with_map(files, capsys):
    rc, res, err = run_json(capsys, ["calibrate", str(files / "rec.csv"), "--reference", "encoder",
                                     "--map", "t=time,a_raw_x=ax,a_raw_y=ay,a_raw_z=az,a_enc=ref",
                                     "--trainer", "linear"])
    assert rc == 0, err
    row = res["results"][0]
    assert row["floor_static"] is None and row["floor_filtered"] is None   # no simulated unit behind a recording
    assert row["scored_against"] == "encoder" and "a recording" in res["info"]["truth_note"]  # no truth either


@pytest.mark.parametrize("argv,needle", [
    (["--reference", "encoder", "--axes", "xyz"], "encoder"),
    (["--features", "nope"], "unknown feature"),
    (["--trainer", "sgd"], "trainer"),
    (["--hidden", "a"], "hidden"),
])
def test_calibrate_bad_options_exit_2(files, capsys, argv, needle):
    rc = main(["calibrate", str(files / "train.parquet")] + argv)
    _, err = capsys.readouterr()
    assert rc == 2 and needle in err and "Traceback" not in err


def test_bad_data_exit_2(files, capsys, tmp_path):
    t = np.arange(300) / 100.0
    x = np.sin(t)
    x[50] = np.nan
    pcsv.write_csv(pa.table({"t": t, "a_raw_x": x, "a_raw_y": x, "a_raw_z": x, "f_true_x": x}),
                   tmp_path / "nan.csv")
    rc = main(["calibrate", str(tmp_path / "nan.csv"), "--axes", "x"])
    _, err = capsys.readouterr()
    assert rc == 2 and "non-finite" in err
    # missing reference column: a recording without a_enc
    rc = main(["calibrate", str(files / "rec.csv"), "--reference", "encoder",
               "--map", "t=time,a_raw_x=ax,a_raw_y=ay,a_raw_z=az"])
    _, err = capsys.readouterr()
    assert rc == 2 and "a_enc" in err
    # too few samples for the network's parameters
    pcsv.write_csv(pa.table({"t": t[:30], "a_raw_x": t[:30], "a_raw_y": t[:30], "a_raw_z": t[:30],
                             "f_true_x": t[:30]}), tmp_path / "short.csv")
    rc = main(["calibrate", str(tmp_path / "short.csv"), "--axes", "x"])
    _, err = capsys.readouterr()
    assert rc == 2 and "too few" in err
    rc = main(["calibrate", str(tmp_path / "missing.parquet")])
    assert rc == 2


def test_apply_bad_model_and_mismatch_exit_2(files, capsys, tmp_path):
    model = tmp_path / "m.npz"
    assert main(["calibrate", str(files / "train.parquet"), "--save", str(model), "--epochs", "3", *PAPER]) == 0
    capsys.readouterr()
    out = tmp_path / "o.parquet"
    for argv, needle in [(["--features", "full"], "feature set"), (["--axes", "xyz"], "axes")]:
        rc = main(["apply", str(model), str(files / "test.parquet"), "--out", str(out)] + argv)
        _, err = capsys.readouterr()
        assert rc == 2 and needle in err
    (tmp_path / "bad.npz").write_bytes(b"\x00" * 10)
    rc = main(["apply", str(tmp_path / "bad.npz"), str(files / "test.parquet"), "--out", str(out)])
    _, err = capsys.readouterr()
    assert rc == 2 and not out.exists()
    rc = main(["apply", str(model), str(files / "test.parquet"), "--out", str(tmp_path / "o.txt")])
    assert rc == 2


# -- trainlm's knobs, --repeat / --seeds, --allow-other-unit, --plot-regression (issues 16, 18) --------------


def _stops(res):
    return {r["trainer"]: (r["stop_reason"], r["iterations"]) for r in res["results"] if r["axis"] == "x"}


def test_max_fail_and_goal_change_the_stop_as_trainlm_would(files, capsys):
    base = ["calibrate", str(files / "train.parquet"), "--test", str(files / "test.parquet"), "--trainer", "lm",
            "--epochs", "30", *PAPER]
    rc, res, err = run_json(capsys, base)
    assert rc == 0, err
    stop, it = _stops(res)["lm"]
    assert stop == "max_fail" and it < 30          # trainlm's max_fail 6 ends it first
    rc, res, err = run_json(capsys, base + ["--max-fail", "20", "--goal", "0"])
    assert rc == 0, err
    assert _stops(res)["lm"] == ("epochs", 30)     # 20 failures in a row never come within 30 epochs


def test_goal_and_min_grad_stop_at_epoch_0_for_every_trainer_that_has_them(files, capsys):
    base = ["calibrate", str(files / "train.parquet"), "--trainer", "lm,gn,gd,linear"]
    for flag, reason in (("--goal", "goal"), ("--min-grad", "min_grad")):
        rc, res, err = run_json(capsys, base + [flag, "1000"])
        assert rc == 0, err
        stops = _stops(res)
        assert stops["lm"] == stops["gn"] == stops["gd"] == (reason, 0), (flag, stops)
        assert stops["linear"] == ("closed_form", 0)


def test_mu_knobs_drive_the_damping_and_mu_max_stops(files, capsys, tmp_path):
    from accelcal.calib.model import CalibrationModel

    model = tmp_path / "lm.npz"
    rc, res, err = run_json(capsys, ["calibrate", str(files / "train.parquet"), "--trainer", "lm", "--epochs", "8",
                                     "--mu", "0.5", "--mu-dec", "0.5", "--mu-inc", "3", "--save", str(model)])
    assert rc == 0, err
    rec = CalibrationModel.load(model).record
    assert rec[0]["mu"] == 0.5
    for prev, row in zip(rec, rec[1:]):
        # trainlm: x mu_inc per rejected trial step, x mu_dec on the accepted one
        assert row["mu"] == pytest.approx(prev["mu"] * 3.0 ** (row["tries"] - 1) * 0.5, rel=1e-12)
    # mu starts at 1e-3: the first rejected trial step (x 10) passes 2e-3
    rc, res, err = run_json(capsys, ["calibrate", str(files / "train.parquet"), "--trainer", "lm,gn",
                                     "--mu-max", "2e-3"])
    assert rc == 0, err
    stops = _stops(res)
    assert stops["lm"][0] == "mu_max" and stops["gn"][0] != "mu_max"   # GN has no damping


@pytest.mark.parametrize("flag,value", [("--max-fail", "-1"), ("--goal", "-1"), ("--goal", "nan"), ("--mu", "0"),
                                        ("--mu-dec", "1"), ("--mu-inc", "1"), ("--mu-max", "inf"),
                                        ("--min-grad", "-1e-9"), ("--repeat", "0"), ("--repeat", "-2"),
                                        ("--seeds", "1,1"), ("--seeds", "a")])
def test_bad_knob_or_repeat_exits_2_naming_the_flag_nothing_written(files, capsys, tmp_path, flag, value):
    model = tmp_path / "m.npz"
    rc = main(["calibrate", str(files / "train.parquet"), "--save", str(model), f"{flag}={value}", "--json"])
    out, err = capsys.readouterr()
    assert rc == 2 and flag in err, err
    assert json.loads(out)["error"]["field"] == flag
    assert not model.exists() and list(tmp_path.iterdir()) == []


def test_repeat_gives_mean_ci_per_seed_rows_and_win_rates(files, capsys, tmp_path):
    rc, res, err = run_json(capsys, ["calibrate", str(files / "train.parquet"), "--test", str(files / "test.parquet"),
                                     "--trainer", "lm,linear", "--epochs", "15", "--repeat", "3", "--seed", "4",
                                     *PAPER])
    assert rc == 0, err
    assert [r["seed"] for r in res["repeats"]] == [4, 5, 6]
    lm = next(r for r in res["results"] if r["trainer"] == "lm")
    per = [next(x for x in rep["results"] if x["trainer"] == "lm")["rmse"] for rep in res["repeats"]]
    assert lm["n"] == 3 and lm["rmse_mean"] == pytest.approx(np.mean(per)) == pytest.approx(lm["rmse"])
    assert lm["rmse_std"] == pytest.approx(np.std(per, ddof=1)) and lm["rmse_ci95"] > 0
    assert len(set(per)) == 3                      # the seed moves the initial weights
    lin = next(r for r in res["results"] if r["trainer"] == "linear")
    assert lin["rmse_std"] == 0.0                  # closed form: no seed in it
    w = res["wins"]["lm_vs_linear"]
    assert w["n"] == 3 and w["wins"] == sum(p < lin["rmse"] for p in per)
    assert f"{lm['rmse_mean']:.4f} +/- {lm['rmse_ci95']:.4f}" in res["table"]
    rc, res, err = run_json(capsys, ["calibrate", str(files / "train.parquet"), "--trainer", "linear",
                                     "--seeds", "0,3,7"])
    assert rc == 0 and [r["seed"] for r in res["repeats"]] == [0, 3, 7]


def test_test_drive_of_another_unit_needs_allow_other_unit(capsys, tmp_path):
    from accelcal.sim.pipeline import generate_drive

    for name, unit in (("a", 0), ("b", 1)):
        generate_drive("slalom", sensor="consumer", duration=12.0, seed=unit + 1, unit_seed=unit).save(
            tmp_path / f"{name}.parquet")
    model = tmp_path / "m.npz"
    argv = ["calibrate", str(tmp_path / "a.parquet"), "--test", str(tmp_path / "b.parquet"), "--trainer", "linear",
            "--save", str(model), "--json"]
    rc = main(argv)
    out, err = capsys.readouterr()
    assert rc == 2 and "--allow-other-unit" in err and json.loads(out)["error"]["field"] == "--test"
    assert not model.exists()
    rc = main(argv + ["--allow-other-unit"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert model.exists() and json.loads(out)["info"]["allow_other_unit"] is True


def test_plot_regression_writes_the_figure_and_r_per_trainer_and_axis(files, capsys, tmp_path):
    png = tmp_path / "reg.png"
    rc, res, err = run_json(capsys, ["calibrate", str(files / "train.parquet"), "--test", str(files / "test.parquet"),
                                     "--trainer", "linear,none", "--axes", "xy", "--plot-regression", str(png)])
    assert rc == 0, err
    assert png.stat().st_size > 5000 and res["plot_regression"] == str(png)
    reg = {(r["trainer"], r["axis"]): r for r in res["regression"]}
    assert set(reg) == {("linear", "x"), ("linear", "y"), ("none", "x"), ("none", "y")}
    for a in "xy":
        assert reg[("linear", a)]["r"] > 0.99 and reg[("linear", a)]["n"] == 1200
    # the raw output's offset (0.14 m/s^2 on x) shows in its fit line, the calibrated one's far less
    assert abs(reg[("none", "x")]["intercept"]) > 5 * abs(reg[("linear", "x")]["intercept"])
    rc = main(["calibrate", str(files / "train.parquet"), "--plot-regression", str(tmp_path / "r.txt")])
    assert rc == 2 and not (tmp_path / "r.txt").exists()


def test_regression_fit_is_the_least_squares_line_and_pearson_r():
    from accelcal.calib.plots import regression_fit

    t = np.linspace(-3, 3, 50)
    f = regression_fit(t, 2.0 * t + 1.0)
    assert f["slope"] == pytest.approx(2.0) and f["intercept"] == pytest.approx(1.0) and f["r"] == pytest.approx(1.0)
    noisy = 0.5 * t + np.random.default_rng(0).normal(0, 1.0, t.size)
    assert regression_fit(t, noisy)["r"] == pytest.approx(np.corrcoef(t, noisy)[0, 1])
    assert regression_fit(np.ones(5), t[:5])["r"] is None   # a constant target has no line


def test_lm_knob_help_shows_lmoptions_defaults(capsys):
    from accelcal.calib.lm import LMOptions

    with pytest.raises(SystemExit):
        main(["calibrate", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    o = LMOptions()
    for flag, field in (("--max-fail", "max_fail"), ("--mu-max", "mu_max"), ("--min-grad", "min_grad")):
        meta = "INT" if flag == "--max-fail" else "FLOAT"
        assert f"trainlm default {getattr(o, field):g}" in out.split(f"{flag} {meta} ", 1)[1][:300], flag
