"""The ``fir`` baseline: least squares on exactly the network's inputs (accelcal.calib.fir)."""
import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from accelcal.cli import main
from accelcal.calib.api import calibrate
from accelcal.calib.features import resolve
from accelcal.calib.metrics import rmse
from accelcal.calib.model import CalibrationModel
from accelcal.core.drive import Drive
from accelcal.calib.synthetic import synthetic_drive

N = 3000
TRAIN = slice(0, 2100)     # the 70 % training block of calibrate's default (70/15/15) cut


@pytest.fixture(scope="module")
def drive():
    return synthetic_drive(N, seed=5, sigma=0.02)


def lstsq_oracle(drive, features, axes, seed=0):
    """numpy.linalg.lstsq of the truth on [features, 1] in physical units over the training rows
    (padded warm-up rows dropped), and its prediction on every row: an independent computation
    (no normalization, no normal equations, no torch)."""
    spec = resolve(features, axes, seed)
    X = np.concatenate([spec.matrix(drive), np.ones((drive.n, 1))], axis=1)
    T = np.stack([drive[f"f_true_{a}"] for a in axes], axis=1)
    rows = slice(TRAIN.start + spec.max_delay, TRAIN.stop)
    coef, *_ = np.linalg.lstsq(X[rows], T[rows], rcond=None)
    return X @ coef


@pytest.mark.parametrize("features,axes", [("paper", "x"), ("paper", "xz"), ("taps", "xyz"),
                                           ("full+gyro", "xyz"), ("x:0,1,2,5;z:0,3;temp;noise", "xy")])
def test_fir_is_least_squares_on_the_networks_inputs(drive, features, axes):
    if "gyro" in features:      # a part with a (perfect) gyro: the gyro features read w_raw_*, never the truth
        drive = Drive({**drive.columns, **{f"w_raw_{a}": drive[f"w_true_{a}"].copy() for a in "xyz"}}, drive.meta)
    rep = calibrate([drive], trainers="fir,linear", features=features, axes=axes, seed=2)
    model = rep.models["fir"]
    assert model.feature_spec == resolve(features, tuple(axes), 2).to_dict()   # the network's inputs
    want = lstsq_oracle(drive, features, tuple(axes), seed=2)
    got = model.predict(drive)
    # normal equations with a 1e-10 ridge on nearly collinear taps vs an SVD solve: ~2e-8 m/s^2
    # apart, 1e-4 of the smallest noise floor; a different input set is 1e-3 apart or more
    assert np.abs(got - want).max() < 1e-6
    # the rows score the same prediction on the test block
    te = slice(2550, N)
    truth = np.stack([drive[f"f_true_{a}"] for a in axes], axis=1)
    for k, a in enumerate(rep.axes):
        assert rep.row("fir", a)["rmse"] == pytest.approx(rmse(truth[te], want[te])[k], rel=1e-6)
    assert model.iterations == 0 and model.stop_reason == "closed_form"


def test_fir_sees_more_than_linear_but_is_linear_with_linears_inputs(drive):
    # linear: the three current raw samples and a constant; fir with exactly those inputs is the
    # same least-squares problem, so the two must agree; with the taps and temperature it differs
    same = calibrate([drive], trainers="fir,linear", features="x:0;y:0;z:0", axes="xyz")
    for a in "xyz":
        assert same.row("fir", a)["rmse"] == pytest.approx(same.row("linear", a)["rmse"], rel=1e-6)
    full = calibrate([drive], trainers="fir,linear", features="full", axes="xyz")
    # a superset of linear's inputs: never a worse fit on the training rows
    tr = slice(1, 2100)
    truth = drive.stack("f_true")[tr]
    fit = {k: rmse(truth, full.models[k].predict(drive)[tr]) for k in ("fir", "linear")}
    assert (fit["fir"] <= fit["linear"]).all()
    # temperature is in the synthetic sensor's bias and only fir's inputs carry it (measured:
    # test RMSE 0.96x linear's on x, 0.54x on y, 0.50x on z)
    ratio = [full.row("fir", a)["rmse"] / full.row("linear", a)["rmse"] for a in "xyz"]
    assert ratio[0] < 1.0 and max(ratio[1:]) < 0.6


def test_fir_equals_lm_fixed_linear_part_at_0_epochs(drive):
    # with features other than paper the network is residual: its skip part is fir, held fixed
    rep = calibrate([drive], trainers="lm,fir", features="taps", axes="xyz", hidden=(3,),
                    options={"lm": {"epochs": 0}})
    lm, fir = rep.test["predictions"]["lm"], rep.test["predictions"]["fir"]
    assert rep.models["lm"].iterations == 0
    assert np.abs(lm - fir).max() < 1e-12 * np.abs(fir).max()
    for a in "xyz":
        assert rep.row("lm", a)["rmse"] == pytest.approx(rep.row("fir", a)["rmse"], rel=1e-12)


def test_fir_round_trips_through_save_load_and_apply(drive, tmp_path, capsys):
    test = synthetic_drive(1200, seed=6, sigma=0.02)
    rep = calibrate([drive], trainers="fir", features="full", axes="xyz", test=[test])
    model = rep.models["fir"]
    p1, p2 = tmp_path / "fir1.npz", tmp_path / "fir2.npz"
    model.save(p1)
    model.save(p2)
    assert p1.read_bytes() == p2.read_bytes()
    back = CalibrationModel.load(p1, features="full", axes=("x", "y", "z"))
    assert back.trainer == "fir" and back.sizes == model.sizes
    assert np.array_equal(back.predict(test), model.predict(test))
    test.save(tmp_path / "test.parquet")
    out = tmp_path / "cal.parquet"
    assert main(["apply", str(p1), str(tmp_path / "test.parquet"), "--out", str(out), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    t = pq.read_table(out)
    assert np.array_equal(np.stack([t.column(f"a_cal_{a}").to_numpy() for a in "xyz"], 1), model.predict(test))
    for a in "xyz":
        assert res["rmse"][a] == pytest.approx(rep.row("fir", a)["rmse"], rel=1e-9)
