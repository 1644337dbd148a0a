"""accelcal.evaluate.repeat: repeats of a calibration, their spread, win rates without unexcited axes."""
import numpy as np
import pytest

from accelcal.calib.api import calibrate
from accelcal.calib.report import CalibrationReport
from accelcal.calib.synthetic import synthetic_drive
from accelcal.core.errors import BadInput
from accelcal.evaluate.repeat import aggregate, repeat_calibrate, seeds_for
from accelcal.evaluate.stats import fmt, summarize


def _report(values: dict, unexcited=(), seed=0) -> CalibrationReport:
    """A report with only rows: values = {(trainer, axis): rmse}."""
    rows = [{"trainer": t, "axis": a, "rmse": v, "raw_rmse": 0.1, "floor_static": 0.005, "floor_filtered": 0.004,
             "iterations": 7, "stop_reason": "max_fail", "scored_against": "f_band", "truth_rms": 1.0,
             "unexcited": a in unexcited} for (t, a), v in values.items()]
    return CalibrationReport(rows, {}, ("x", "y"), "truth", {"name": "taps"}, info={"seed": seed})


def test_summary_rows_carry_mean_std_ci95_and_the_agreed_keys():
    vals = [0.010, 0.013, 0.011]
    reps = [_report({("lm", "x"): v, ("lm", "y"): 2 * v, ("fir", "x"): 0.012, ("fir", "y"): 0.02}, seed=i)
            for i, v in enumerate(vals)]
    agg = aggregate(reps)
    row = agg.rows[0]
    s = summarize(vals)
    assert (row["trainer"], row["axis"], row["n"]) == ("lm", "x", 3)
    assert row["rmse_mean"] == pytest.approx(s["mean"]) == pytest.approx(row["rmse"])
    assert row["rmse_std"] == pytest.approx(s["std"]) and row["rmse_ci95"] == pytest.approx(s["ci95"])
    assert row["scored_against"] == "f_band" and row["stop_reasons"] == {"max_fail": 3}
    assert row["rmse_over_ff"]["mean"] == pytest.approx(np.mean(vals) / 0.004)
    assert [r["seed"] for r in agg.repeats] == [0, 1, 2] and agg.repeats[1]["results"][0]["rmse"] == 0.013
    one = aggregate(reps[:1]).rows[0]
    assert one["iterations"] == 7 and isinstance(one["iterations"], int) and one["rmse_ci95"] is None
    assert "repeats: 3 (seed 0, seed 1, seed 2)" in agg.table() and f"lm       x    {fmt(s):>19}" in agg.table()
    assert "UNEXCITED" not in agg.table()


def test_wins_leave_unexcited_axes_out():
    # lm wins y (unexcited, a constant "wins" there) and loses x in every repeat
    reps = [_report({("lm", "x"): 0.02, ("lm", "y"): 0.001, ("fir", "x"): 0.01, ("fir", "y"): 0.003},
                    unexcited=("y",)) for _ in range(3)]
    agg = aggregate(reps)
    w = agg.wins["lm_vs_fir"]
    assert (w["wins"], w["losses"], w["n"], w["rate"]) == (0, 3, 3, 0.0)
    assert w["unexcited_left_out"] == 3 and set(w["per_axis"]) == {"x"}
    y = next(r for r in agg.rows if r["trainer"] == "lm" and r["axis"] == "y")
    assert y["unexcited"] is True and y["unexcited_n"] == 3
    assert "UNEXCITED" in agg.table()


def test_repeats_must_match_and_seed_flags_are_checked():
    with pytest.raises(ValueError):
        aggregate([_report({("lm", "x"): 0.1}), _report({("fir", "x"): 0.1})])
    assert seeds_for(None, None, 4) == [4]
    assert seeds_for(3, None, 5) == [5, 6, 7]
    assert seeds_for(None, "0,3,7") == [0, 3, 7]
    for repeat, seeds, field in ((0, None, "--repeat"), (-1, None, "--repeat"), (2, "1,2", "--seeds"),
                                 (None, "1,1", "--seeds"), (None, "x", "--seeds"), (None, "-1", "--seeds")):
        with pytest.raises(BadInput) as e:
            seeds_for(repeat, seeds)
        assert e.value.field == field


def test_repeat_calibrate_is_calibrate_per_seed():
    tr, te = synthetic_drive(1500, seed=1), synthetic_drive(800, seed=2)
    kw = dict(trainers="lm,linear", options={"lm": {"epochs": 5}})
    rep = repeat_calibrate([tr], test=[te], seeds=[3, 8], **kw)
    for seed, got in zip((3, 8), rep.reports):
        want = calibrate([tr], test=[te], seed=seed, **kw)
        assert [r["rmse"] for r in got.rows] == [r["rmse"] for r in want.rows]
    assert [r["seed"] for r in rep.repeats] == [3, 8] and rep.rows[0]["n"] == 2
    with pytest.raises(TypeError):
        repeat_calibrate([tr], seeds=[1], seed=2)
