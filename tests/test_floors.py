"""The floors (accelcal.evaluate.oracle) are floors: scored against the calibrators' own truth, on
their test rows, non-causal, never across drives, and beaten by no trainer."""
import json

import numpy as np
import pytest

from accelcal.calib.api import calibrate
from accelcal.calib.report import NEGLIGIBLE, floor_ratio
from accelcal.calib.metrics import rmse
from accelcal.calib.synthetic import synthetic_drive, synthetic_oracle
from accelcal.cli import main
from accelcal.core.vocab import AXES
from accelcal.evaluate import oracle
from accelcal.evaluate.oracle import OracleFloor, floors, oracle_estimate, oracle_floor, taps
from accelcal.sim.pipeline import generate_drive

XYZ = ("x", "y", "z")


@pytest.fixture(scope="module")
def slalom():
    """30 s of slalom with dynamic truth: every axis moves in the test block (z by pitch and heave)."""
    return generate_drive("slalom", sensor="consumer", truth="dynamic", duration=30, seed=2)


@pytest.fixture(scope="module")
def slalom_other_unit():
    return generate_drive("slalom", sensor="consumer", truth="dynamic", duration=30, seed=3)


def brute_floors(pieces, prefix, w):
    """Both floors by the definition, written out: per drive the corrected output (minus the true
    gravity part for a truth without it), an explicit design of taps k-W..k+W (indices clipped to
    the drive: the first / last sample held) on all three axes plus a constant, the drives' designs
    stacked, one numpy.linalg.lstsq (SVD) against the truth columns."""
    f = {"a_band": "f_band", "a_kin": "f_true"}.get(prefix)
    designs, targets, statics = [], [], []
    for d, rows in pieces:
        est = oracle_estimate(d)
        if f is not None:
            est = est - np.stack([d[f"{f}_{a}"] - d[f"{prefix}_{a}"] for a in AXES], axis=1)
        k = np.arange(rows.start, rows.stop)
        cols = [est[np.clip(k + lag, 0, d.n - 1), j] for j in range(3) for lag in range(-w, w + 1)]
        designs.append(np.column_stack(cols + [np.ones(len(k))]))
        targets.append(np.stack([d[f"{prefix}_{a}"][k] for a in AXES], axis=1))
        statics.append(est[k])
    A, Y, S = np.concatenate(designs), np.concatenate(targets), np.concatenate(statics)
    coef = np.linalg.lstsq(A, Y, rcond=None)[0]
    return rmse(Y, S), rmse(Y, A @ coef)


def _floors(rep):
    return (np.array([rep.row("none", a)["floor_static"] for a in rep.axes]),
            np.array([rep.row("none", a)["floor_filtered"] for a in rep.axes]))


@pytest.mark.parametrize("reference,timing,prefix", [("truth", "band", "f_band"), ("kinematic", "band", "a_band"),
                                                     ("truth", "instant", "f_true"), ("kinematic", "instant", "a_kin")])
def test_floors_are_the_definition_on_the_truth_scored_against(slalom, reference, timing, prefix):
    """The floors of calibrate's rows are the definition evaluated on the truth the trainers are
    scored against: it fails if the floors used another truth (f_true while scoring against
    f_band, f_true for the kinematic reference: the old bug), causal taps only, another window,
    or other rows."""
    rep = calibrate([slalom], trainers="none", axes="xyz", reference=reference, timing=timing, floor=oracle_floor)
    assert {r["scored_against"] for r in rep.rows} == {prefix} and rep.info["truth_note"] is None
    w = rep.info["floor"]["taps"]
    # 0.25 s is 25 taps; 450 test rows hold 8 rows per coefficient up to W = 8
    assert taps(slalom, oracle.WINDOW_S) == 25 and w == 8 and rep.info["floor"]["rows"] == 450
    test_rows = slice(slalom.n - rep.info["n_test"], slalom.n)
    static, filtered = brute_floors([(slalom, test_rows)], prefix, w)
    got_static, got_filtered = _floors(rep)
    np.testing.assert_allclose(got_static, static, rtol=1e-9)
    np.testing.assert_allclose(got_filtered, filtered, rtol=1e-6)
    # the trainers' truth is the floors' truth: the raw output's RMSE against it, recomputed
    raw = np.stack([slalom[f"a_raw_{a}"][test_rows] for a in AXES], axis=1)
    truth = np.stack([slalom[f"{prefix}_{a}"][test_rows] for a in AXES], axis=1)
    np.testing.assert_allclose([rep.row("none", a)["raw_rmse"] for a in XYZ], rmse(truth, raw), rtol=1e-12)
    assert np.all(got_filtered <= got_static)


def test_kinematic_floors_are_not_scored_against_the_specific_force(slalom):
    """Against a_band the true gravity part is removed sample by sample: the static floor is the
    truth reference's (the same corrected output minus the same truth), not the lag-dominated
    floor against f_true the old code reported beside rows scored against a_kin."""
    kin = calibrate([slalom], trainers="none", axes="xyz", reference="kinematic", floor=oracle_floor)
    spf = calibrate([slalom], trainers="none", axes="xyz", reference="truth", floor=oracle_floor)
    np.testing.assert_allclose(_floors(kin)[0], _floors(spf)[0], rtol=1e-9)
    test_rows = slice(slalom.n - kin.info["n_test"], slalom.n)
    vs_f_true = rmse(np.stack([slalom[f"f_true_{a}"][test_rows] for a in AXES], axis=1),
                     oracle_estimate(slalom, test_rows))
    # what the old floor would have said: the lag of the sensor's filters, 30x the noise on y
    assert np.all(_floors(kin)[0] < vs_f_true) and _floors(kin)[0][1] < 0.1 * vs_f_true[1]
    assert kin.row("none", "z")["raw_rmse"] > 9.0 > 0.1 > kin.row("none", "z")["floor_static"]


def test_floors_never_reach_across_drives(slalom, slalom_other_unit):
    """Two separate test drives: each drive's taps read only its own samples (held at its ends);
    one filter for both. Concatenating the drives in time would change the rows near the seam."""
    rep = calibrate([slalom], trainers="none", axes="xyz", test=[slalom, slalom_other_unit], floor=oracle_floor,
                    allow_other_unit=True,    # another unit's drive on purpose (issue 16: refused by default)
                    allow_same_drive=True)    # and the training drive itself: only the floors are looked at
    w = rep.info["floor"]["taps"]
    static, filtered = brute_floors([(slalom, slice(0, slalom.n)),
                                     (slalom_other_unit, slice(0, slalom_other_unit.n))], "f_band", w)
    np.testing.assert_allclose(_floors(rep)[0], static, rtol=1e-9)
    np.testing.assert_allclose(_floors(rep)[1], filtered, rtol=1e-6)


def test_no_trainer_beats_the_filtered_floor_on_a_simulated_drive(slalom):
    rep = calibrate([slalom], trainers="all", axes="xyz", features="taps", hidden=(3,), floor=oracle_floor,
                    options={"gd": {"epochs": 50}, "adam": {"epochs": 50}})
    for r in rep.rows:
        assert r["floor_filtered"] <= r["floor_static"], r
        assert floor_ratio(r) >= 0.97, r
    # and the floor is no trivial one: the calibrators are within a small factor of it
    assert min(floor_ratio(r) for r in rep.rows) < 3.0


def test_the_window_narrows_on_a_short_test_block_and_chunks_change_nothing(slalom, monkeypatch):
    rows = slice(slalom.n - 600, slalom.n)
    got = floors([slalom], [rows], [f"f_band_{a}" for a in AXES])
    w = got["taps"]
    assert w < 25 and 600 >= oracle.MIN_ROWS_PER_COEF * got["coefficients"] == 8 * (3 * (2 * w + 1) + 1)
    assert 600 < oracle.MIN_ROWS_PER_COEF * (3 * (2 * (w + 1) + 1) + 1)
    monkeypatch.setattr(oracle, "_CHUNK", 37)     # the QR accumulated over 17 chunks
    again = floors([slalom], [rows], [f"f_band_{a}" for a in AXES])
    np.testing.assert_allclose(again["floor_filtered"], got["floor_filtered"], rtol=1e-9)
    np.testing.assert_allclose(got["floor_filtered"], brute_floors([(slalom, rows)], "f_band", w)[1], rtol=1e-6)


def test_a_constant_truth_gives_a_zero_floor_and_no_ratio():
    """Kinematic truth on a flat road: f_band_z is constant, the floor's constant term fits it to
    rounding (a rank-deficient design for a noise-free part), and the ratio is not reported."""
    d = generate_drive("slalom", sensor="ideal", duration=20, seed=1)
    rep = calibrate([d], trainers="linear", axes="xyz", floor=oracle_floor)
    z = rep.row("linear", "z")
    assert np.isfinite(z["floor_filtered"]) and z["floor_filtered"] < 1e-9 < NEGLIGIBLE and floor_ratio(z) is None
    assert all(np.isfinite(r["floor_filtered"]) and r["floor_filtered"] <= r["floor_static"] + 1e-12
               for r in rep.rows)
    last = rep.table().splitlines()[-1].split()          # the table's linear z row: ratio column empty
    assert last[:2] == ["linear", "z"] and last[7] == "-"


def test_synthetic_floors_and_fallback_to_the_instantaneous_truth():
    """A drive without band-limited columns is scored against f_true, and says so; the floor hook
    takes any per-sample estimate (here the synthetic sensor's known inverse)."""
    drive = synthetic_drive(3000, seed=3, sigma=0.02)
    fl = OracleFloor(estimate=lambda d, rows: synthetic_oracle(d)[rows])
    rep = calibrate([drive], trainers="linear", axes="xyz", floor=fl)
    assert {r["scored_against"] for r in rep.rows} == {"f_true"}
    assert "no band-limited truth" in rep.info["truth_note"] and "note: " in rep.table()
    assert "scored against: f_true" in rep.table()
    # without a unit (the default oracle on a synthetic drive, or a recording): no floors
    rep = calibrate([drive], trainers="linear", axes="x", floor=oracle_floor)
    assert rep.rows[0]["floor_static"] is None and rep.rows[0]["floor_filtered"] is None


def test_cli_kinematic_reference_and_timing(slalom, tmp_path, capsys):
    path = slalom.save(tmp_path / "slalom.parquet")
    for timing, prefix in (("band", "a_band"), ("instant", "a_kin")):
        rc = main(["calibrate", str(path), "--trainer", "linear", "--axes", "xyz", "--reference", "kinematic",
                   "--timing", timing, "--json"])
        out, err = capsys.readouterr()
        assert rc == 0, err
        res = json.loads(out)
        assert {r["scored_against"] for r in res["results"]} == {prefix}
        assert all(r["floor_filtered"] <= r["floor_static"] for r in res["results"])
        assert f"scored against: {prefix}" in res["table"]
    with pytest.raises(SystemExit) as exc:  # argparse's choices: exit 2 before any work
        main(["calibrate", str(path), "--timing", "late"])
    assert exc.value.code == 2 and "timing" in capsys.readouterr().err
