"""The online protocol (issue 26): a static map plus a causal estimate of the new power-up's offset."""
from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from accelcal.calib.api import calibrate
from accelcal.cli import main
from accelcal.core.drive import Drive
from accelcal.core.errors import BadInput
from accelcal.evaluate.datasheet import drive_turn_on_sigma
from accelcal.evaluate.oracle import oracle_floor
from accelcal.sim.pipeline import generate_drive


@pytest.fixture(scope="module")
def pair():
    kw = dict(sensor="automotive", truth="kinematic", unit_seed=2)
    return generate_drive("stop-and-go", seed=0, **kw), generate_drive("stop-and-go", seed=1, **kw)


def _run(pair, online, trainers="linear"):
    train, test = pair
    return calibrate([train], trainers=trainers, axes="x", test=[test], floor=oracle_floor, online=online,
                     turn_on_sigma=drive_turn_on_sigma([train], "x"), gravity=train.meta["vehicle"]["gravity"])


def test_standstill_removes_the_new_power_ups_offset(pair):
    off, on = _run(pair, "none").row("linear", "x"), _run(pair, "standstill").row("linear", "x")
    assert off["online"] == "none" and on["online"] == "standstill"
    # offline the error is the turn-on change (floor_blind); at rest the offset is measured
    assert off["rmse"] > 0.8 * off["floor_blind"]
    assert on["rmse"] < 0.5 * off["rmse"], (on["rmse"], off["rmse"])
    assert on["rmse"] < 1.5 * on["floor_static"]
    assert on["raw_rmse"] == off["raw_rmse"] and on["floor_static"] == off["floor_static"]


def test_the_band_shrinks_to_the_estimators_sigma(pair):
    rep_off, rep_on = _run(pair, "none"), _run(pair, "standstill")
    info = rep_on.models["linear"].info["online"]
    assert info["method"] == "standstill" and info["drives"][0]["standstill_rows"] > 100
    off, on = rep_off.row("linear", "x"), rep_on.row("linear", "x")
    assert on["sigma_mean"] < off["sigma_mean"]
    assert 0.85 <= on["coverage_2sigma"] <= 1.0


def test_online_correction_is_causal(pair):
    """Row k of the corrected output depends on the test drive's rows <= k only: cutting the drive
    after row k leaves the first k rows of the prediction bit-identical."""
    train, test = pair
    k = test.n // 2
    cut = Drive({c: np.asarray(v)[:k] for c, v in test.columns.items()}, dict(test.meta))
    kw = dict(trainers="linear", axes="x", online="standstill", turn_on_sigma=0.004, gravity=9.81)
    full = calibrate([train], test=[test], **kw).test["predictions"]["linear"]
    part = calibrate([train], test=[cut], **kw).test["predictions"]["linear"]
    assert np.array_equal(full[:k], part)


def test_kalman_runs_and_says_what_it_cannot_know(pair):
    rep = _run(pair, "kalman")
    d = rep.models["linear"].info["online"]["drives"][0]
    # a level car at rest and a constant x offset are one sum on x: the filter keeps b_x near its prior
    assert d["final_sigma"][0] > 0.5 * rep.models["linear"].info["online"]["prior_sigma"][0]
    assert rep.row("linear", "x")["online"] == "kalman"


def test_bad_input_names_the_flag(pair, tmp_path, capsys):
    train, test = pair
    with pytest.raises(BadInput) as e:
        calibrate([train], trainers="linear", test=[test], online="standstill")   # no prior
    assert e.value.field == "--online"
    with pytest.raises(BadInput) as e:
        calibrate([train], trainers="linear", test=[test], online="zupt", turn_on_sigma=0.004)
    assert e.value.field == "--online" and "standstill" in str(e.value)
    no_counts = Drive({c: v for c, v in test.columns.items() if c != "enc_counts"}, dict(test.meta))
    with pytest.raises(BadInput) as e:
        calibrate([train], trainers="linear", test=[no_counts], online="kalman", turn_on_sigma=0.004)
    assert e.value.field == "--online" and "enc_counts" in str(e.value)
    p_train, p_test = train.save(tmp_path / "a.parquet"), test.save(tmp_path / "b.parquet")
    model = tmp_path / "m.npz"
    for flags, field in ((["--turn-on-sigma", "-1"], "--turn-on-sigma"), (["--turn-on-sigma", "x"], "--turn-on-sigma"),
                         (["--gravity", "3"], "--gravity"), (["--online", "zupt"], "--online")):
        rc = main(["calibrate", str(p_train), "--test", str(p_test), "--trainer", "linear", "--save", str(model),
                   *flags, "--json"])
        out, err = capsys.readouterr()
        assert rc == 2 and field in err, (flags, err)
        if out.strip():
            assert json.loads(out)["error"]["field"] == field
        assert not model.exists()


def test_the_cli_reads_the_datasheet_prior_and_the_worlds_gravity(pair, tmp_path, capsys):
    train, test = pair
    p_train, p_test = train.save(tmp_path / "a.parquet"), test.save(tmp_path / "b.parquet")
    rc = main(["calibrate", str(p_train), "--test", str(p_test), "--trainer", "linear", "--online", "standstill",
               "--axes", "x", "--features", "paper", "--json", "--quiet"])
    res = json.loads(capsys.readouterr().out)
    assert rc == 0
    mg = train.meta["sensor"]["spec"]["bias"]["turn_on_mg"]
    assert res["info"]["turn_on_sigma"] == pytest.approx([mg[0] * 9.80665e-3])
    assert res["results"][0]["online"] == "standstill"
    assert res["results"][0]["rmse"] == pytest.approx(_run(pair, "standstill").row("linear", "x")["rmse"], rel=1e-12)


def test_apply_online_writes_the_estimate_and_refuses_a_model_without_its_prior(pair, tmp_path, capsys):
    train, test = pair
    p_train, p_test = train.save(tmp_path / "a.parquet"), test.save(tmp_path / "b.parquet")
    with_prior, without = tmp_path / "m.npz", tmp_path / "m0.npz"
    assert main(["calibrate", str(p_train), "--trainer", "linear", "--save", str(with_prior), "--quiet"]) == 0
    assert main(["calibrate", str(p_train), "--trainer", "linear", "--turn-on-sigma", "none", "--save", str(without),
                 "--quiet"]) == 0
    capsys.readouterr()
    out = tmp_path / "applied.parquet"
    assert main(["apply", str(with_prior), str(p_test), "--out", str(out), "--online", "standstill", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    applied = pq.read_table(out).to_pydict()   # an applied file is a table, not a drive (no drive metadata)
    est = np.asarray(applied["bias_est_x"])
    assert res["online"] == "standstill" and np.isfinite(est).all() and np.isfinite(applied["bias_est_x_std"]).all()
    # the estimate moves off its prior mean (0) only once the car has stood still, and is causal
    assert est[0] == 0.0 and abs(est[-1]) > 1e-4
    offline = tmp_path / "offline.parquet"
    assert main(["apply", str(with_prior), str(p_test), "--out", str(offline), "--json"]) == 0
    res_off = json.loads(capsys.readouterr().out)
    assert res["rmse"]["x"] < 0.5 * res_off["rmse"]["x"]
    bad = tmp_path / "bad.parquet"
    rc = main(["apply", str(without), str(p_test), "--out", str(bad), "--online", "standstill", "--json"])
    o, err = capsys.readouterr()
    assert rc == 2 and "--online" in err and json.loads(o)["error"]["field"] == "--online" and not bad.exists()


def test_rescore_equals_calibrating_with_the_online_protocol(pair):
    """demo and paper put both protocols side by side by rescoring the offline models: the same rows
    as training with ``online=`` (the estimator sees the same outputs and priors)."""
    from accelcal.calib.online import rescore

    train, test = pair
    off, on = _run(pair, "none", trainers="linear,fir"), _run(pair, "standstill", trainers="linear,fir")
    again = rescore(off, [test], "standstill", gravity=train.meta["vehicle"]["gravity"])
    for t in ("linear", "fir"):
        a, b = again.row(t, "x"), on.row(t, "x")
        assert a["online"] == b["online"] == "standstill"
        for k in ("rmse", "max_error", "sigma_mean", "coverage_2sigma", "floor_blind", "raw_rmse"):
            assert a[k] == pytest.approx(b[k], rel=1e-12), (t, k)
    assert "online" not in off.models["linear"].info       # the offline report's models are not stamped
