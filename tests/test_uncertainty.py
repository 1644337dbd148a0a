"""Predictive uncertainty (issue 16): the delta method against the closed-form OLS prediction
variance, coverage of the +/- 2 sigma band where the model is right, and the model file."""
import numpy as np
import pytest

from accelcal.calib.api import apply, calibrate
from accelcal.calib.model import CalibrationModel
from accelcal.calib.synthetic import C_TRUE, synthetic_drive
from accelcal.core.drive import Drive
from accelcal.core.errors import BadInput


def _linear_gaussian(seed: int, n: int = 3000, sigma: float = 0.02) -> Drive:
    """A drive whose raw output is exactly affine in the truth plus white Gaussian noise."""
    d = synthetic_drive(n, seed=seed, sigma=sigma)
    rng = np.random.default_rng(100 + seed)
    f = d.stack("f_true")
    raw = f @ C_TRUE.T + np.array([0.05, -0.03, 0.08]) + rng.normal(0.0, sigma, f.shape)
    cols = dict(d.columns) | {f"a_raw_{a}": raw[:, j] for j, a in enumerate("xyz")}
    return Drive(cols, dict(d.meta))


@pytest.fixture(scope="module")
def gaussian():
    return _linear_gaussian(1, 6000), _linear_gaussian(2, 6000)


def test_fir_delta_method_std_is_the_ols_prediction_std(gaussian):
    train, test = gaussian
    rep = calibrate([train], test=[test], trainers="fir", features="x:0;y:0;z:0", axes="xyz",
                    fractions=(0.7, 0.3, 0.0))
    m = rep.models["fir"]
    n = train.n
    X = np.stack([train[f"a_raw_{a}"] for a in "xyz"], axis=1)
    T = np.stack([train[f"f_band_{a}"] if f"f_band_{a}" in train else train[f"f_true_{a}"] for a in "xyz"], axis=1)
    a = int(round(0.7 * n))
    # independent oracle: numpy lstsq on the training rows, the validation RMS as sigma, and
    # var = sigma^2 + s_w^2 x~^T (X~^T X~)^-1 x~ (Seber & Wild 1989, sec. 5.1; x~ = [x, 1]), where the
    # parameter part takes s_w, the validation residuals' scatter about their mean: the noise of the
    # fitted rows, while the drive's offset adds to the prediction only
    Xt = np.column_stack([X[:a], np.ones(a)])
    coef, *_ = np.linalg.lstsq(Xt, T[:a], rcond=None)
    Xv = np.column_stack([X[a:], np.ones(n - a)])
    sigma = np.sqrt(((T[a:] - Xv @ coef) ** 2).mean(axis=0))
    s_w = (T[a:] - Xv @ coef).std(axis=0)
    Xs = np.column_stack([np.stack([test[f"a_raw_{ax}"] for ax in "xyz"], axis=1), np.ones(test.n)])
    h = np.einsum("ni,ij,nj->n", Xs, np.linalg.inv(Xt.T @ Xt), Xs)
    want = np.sqrt(sigma[None, :] ** 2 + s_w[None, :] ** 2 * h[:, None])
    y, std = m.predict_with_std(test)
    np.testing.assert_allclose(y, Xs @ coef, rtol=0, atol=1e-8)   # fir_params: a 1e-10 ridge
    np.testing.assert_allclose(std, want, rtol=1e-6)


def test_two_sigma_band_covers_about_95_percent_where_the_model_is_right(gaussian):
    train, test = gaussian
    rep = calibrate([train], test=[test], trainers="fir,linear,lm", features="x:0;y:0;z:0", axes="xyz",
                    hidden=(2,), options={"lm": {"epochs": 5}})
    for r in rep.rows:
        # 0.954 for a Gaussian; the validation sigma from 900 rows moves it by about +/- 0.01
        assert 0.93 <= r["coverage_2sigma"] <= 0.975, r
        assert r["sigma_mean"] == pytest.approx(0.02 * np.abs(np.linalg.inv(C_TRUE)).max(), rel=0.15)


def test_model_round_trip_keeps_the_new_arrays_and_old_files_still_load(gaussian, tmp_path):
    train, test = gaussian
    rep = calibrate([train], trainers="lm,linear", features="paper", axes="x", seed=0, options={"lm": {"epochs": 4}})
    for name in ("lm", "linear"):
        m = rep.models[name]
        path = m.save(tmp_path / f"{name}.npz")
        back = CalibrationModel.load(path)
        assert back.sample_rate_hz == pytest.approx(100.0)
        np.testing.assert_array_equal(back.unc_cov, m.unc_cov)
        np.testing.assert_array_equal(back.unc_sigma, m.unc_sigma)
        if name == "lm":
            np.testing.assert_array_equal(back.extension, m.extension)
        np.testing.assert_array_equal(apply(back, test)["a_cal_x_std"], apply(m, test)["a_cal_x_std"])
    # a file written before issue 16: no ext_L, no unc_*, no sample_rate_hz -> loads, predicts, no std
    m = rep.models["lm"]
    old = CalibrationModel(**{**m.__dict__, "extension": None, "unc_cov": None, "unc_sigma": None,
                              "sample_rate_hz": None, "clamp": False})
    path = old.save(tmp_path / "old.npz")
    with np.load(path) as z:
        assert not {"ext_L", "unc_cov", "unc_sigma"} & set(z.files)
    back = CalibrationModel.load(path)
    assert back.extension is None and back.unc_cov is None and back.sample_rate_hz is None
    assert set(apply(back, test)) == {"t", "a_cal_x"}


def test_malformed_uncertainty_or_extension_arrays_are_bad_input(gaussian, tmp_path):
    train, _ = gaussian
    m = calibrate([train], trainers="lm", features="paper", axes="x", options={"lm": {"epochs": 2}}).models["lm"]
    for change in ({"unc_cov": m.unc_cov[:-1]}, {"extension": np.full_like(m.extension, np.nan)},
                   {"unc_sigma": -m.unc_sigma}, {"unc_sigma": None}):
        path = CalibrationModel(**{**m.__dict__, **change}).save(tmp_path / "bad.npz")
        with pytest.raises(BadInput):
            CalibrationModel.load(path)
