"""Per-drive offsets (accelcal.calib.drive_offsets): the projected objective against the explicit
augmented problem, the closed forms against least squares with indicator columns, LM against
scipy.optimize.least_squares on (weights, offsets), and the fitted offsets against the true
turn-on biases of simulated drives."""
from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.optimize import least_squares

from accelcal.calib import drive_offsets as do
from accelcal.calib.api import calibrate
from accelcal.evaluate.oracle import add_true_turn_on
from accelcal.calib.first_order import mse_and_grad
from accelcal.calib.lm import LMOptions, train_lm
from accelcal.calib.lsq import Problem
from accelcal.calib.network import MLP, init_weights
from accelcal.sim.pipeline import generate_drive

LAB = np.repeat([0, 1, 2], [70, 90, 60])


def _data(sizes, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, (len(LAB), sizes[0]))
    T = np.tanh(X @ rng.normal(size=(sizes[0], sizes[-1]))) + 0.3 * rng.normal(size=(3, sizes[-1]))[LAB]
    return X, T + 0.05 * rng.normal(size=T.shape)


def _explicit(net, p, X, T):
    """J^T M J, J^T M r, r^T M r with M = I - P_D + P_1 formed densely (eq. 1)."""
    n, O = T.shape

    def res(q):
        return (net.forward(q, torch.as_tensor(X)) - torch.as_tensor(T)).reshape(-1)

    J, r = torch.autograd.functional.jacobian(res, p), res(p)
    D = torch.zeros((n * O, 3 * O), dtype=torch.float64)
    one = torch.zeros((n * O, O), dtype=torch.float64)
    for i in range(n):
        for a in range(O):
            D[i * O + a, LAB[i] * O + a] = 1.0
            one[i * O + a, a] = 1.0
    M = torch.eye(n * O, dtype=torch.float64) - D @ torch.linalg.pinv(D) + one @ torch.linalg.pinv(one)
    A, g = J.T @ M @ J, J.T @ M @ r
    if net.skip and net.fixed_skip:
        k = net.n_layer_params
        A[k:], A[:, k:], g[k:] = 0.0, 0.0, 0.0
    return A, g, float(r @ M @ r)


@pytest.mark.parametrize("sizes,kw", [((3, 5, 1), {}), ((4, 6, 3), {}), ((3, 5, 2), {"skip": True}),
                                      ((3, 5, 1), {"skip": True, "fixed_skip": True, "clamp": True}),
                                      ((3, 4, 3, 2), {})])
def test_projected_sums_equal_the_explicit_projection(sizes, kw):
    net = MLP(sizes, **kw)
    X, T = _data(sizes)
    p = init_weights(net, torch.Generator().manual_seed(1))
    A0, g0, s0 = _explicit(net, p, X, T)
    for prob in (Problem(net, X, T, groups=LAB), Problem(net, X, T, groups=LAB, structured=False),
                 Problem(net, X, T, groups=LAB, chunk_bytes=net.n_params * sizes[-1] * 8 * 37, cache_bytes=0)):
        A, g, s = prob.normal_equations(p)
        assert float((A - A0).abs().max()) <= 1e-12 * float(A0.abs().max())
        assert float((g - g0).abs().max()) <= 1e-12 * float(g0.abs().max())
        assert abs(s - s0) <= 1e-12 * s0 and abs(prob.sse(p) - s0) <= 1e-12 * s0


def test_one_label_is_the_plain_problem():
    net = MLP((3, 5, 1))
    X, T = _data((3, 5, 1))
    p = init_weights(net, torch.Generator().manual_seed(2))
    a = Problem(net, X, T).normal_equations(p)
    b = Problem(net, X, T, groups=np.zeros(len(LAB), dtype=int)).normal_equations(p)
    assert torch.equal(a[0], b[0]) and torch.equal(a[1], b[1]) and a[2] == b[2]


def test_first_order_gradient_is_that_of_the_projected_loss():
    net = MLP((3, 5, 2))
    X, T = _data((3, 5, 2))
    p = init_weights(net, torch.Generator().manual_seed(3))
    prob = Problem(net, X, T, groups=LAB)
    loss, grad = mse_and_grad(prob, p)
    _, g, sse = prob.normal_equations(p)
    assert abs(loss - sse / prob.m) <= 1e-12 * loss
    assert float((grad - 2.0 * g / prob.m).abs().max()) <= 1e-10 * float(grad.abs().max())


def test_lm_with_offsets_is_an_optimum_of_the_augmented_least_squares_problem():
    """LM on the projected problem against scipy's trust-region least squares on the weights AND the
    three offsets as free parameters (indicator columns, nothing eliminated), started at LM's answer
    with the best offsets for it: it cannot lower the sum of squares (LM stopped at a minimum of the
    augmented problem), and those offsets are the drives' mean residuals."""
    net = MLP((3, 4, 1))
    X, T = _data((3, 4, 1), seed=3)
    p0 = init_weights(net, torch.Generator().manual_seed(5))
    prob = Problem(net, X, T, groups=LAB)
    res = train_lm(prob, p0, LMOptions(epochs=1000, max_fail=0, min_grad=1e-12))
    Xt = torch.as_tensor(X)

    def fun(q):
        return net.forward(torch.as_tensor(q[:net.n_params]), Xt).numpy()[:, 0] + q[net.n_params:][LAB] - T[:, 0]

    r = net.forward(res.params, Xt).numpy()[:, 0] - T[:, 0]
    offsets = -np.array([r[LAB == d].mean() for d in range(3)])
    q = np.concatenate([res.params.numpy(), offsets])
    ours = prob.sse(res.params)
    assert abs(float(fun(q) @ fun(q)) - ours) <= 1e-10 * ours
    ref = least_squares(fun, q, method="trf", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000)
    assert float(ref.fun @ ref.fun) >= ours * (1 - 1e-7)
    # the same weights without the offsets leave the turn-on differences in the residual
    assert Problem(net, X, T).sse(res.params) > 5 * ours


def test_closed_form_on_projected_data_is_least_squares_with_indicator_columns():
    rng = np.random.default_rng(6)
    A = rng.normal(size=(len(LAB), 3))
    t = A @ [0.5, -1.0, 2.0] + np.array([0.1, -0.3, 0.2])[LAB] + 0.01 * rng.normal(size=len(LAB))
    # Frisch-Waugh-Lovell: slopes on the projected data = slopes of [A, 1, indicators of drives 1, 2]
    slopes = np.linalg.lstsq(np.c_[do.within(A, LAB), np.ones(len(LAB))], do.within(t[:, None], LAB), rcond=None)[0]
    full = np.linalg.lstsq(np.c_[A, np.ones(len(LAB)), LAB == 1, LAB == 2], t, rcond=None)[0]
    assert np.allclose(slopes[:3, 0], full[:3], atol=1e-12)
    # the plain fit of the same data has its slopes pulled by the offsets
    plain = np.linalg.lstsq(np.c_[A, np.ones(len(LAB))], t, rcond=None)[0]
    assert np.abs(plain[:3] - full[:3]).max() > 10 * np.abs(slopes[:3, 0] - full[:3]).max() + 1e-6


def test_gauge_is_equal_weight_per_power_up():
    resid = np.concatenate([np.full((70, 1), 1.0), np.full((90, 1), 2.0), np.full((60, 1), 6.0)])
    fit = do.offsets(resid, LAB)
    assert np.allclose(fit.shift, 3.0) and np.allclose(fit.offset[:, 0], [-2.0, -1.0, 3.0])
    assert abs(fit.offset.sum()) < 1e-12


#: the turn-on bias is the only thing that differs between power-ups of this unit: no scale,
#: misalignment, temperature or vibration terms, no slow bias wander; consumer turn-on 10 mg
TURN_ON_ONLY = {**{f"{s}.enabled": False for s in ("scale", "misalignment", "temperature", "vibration",
                                                    "gauss_markov", "flicker", "random_walk")},
                "bias.turn_on_mg": [10.0, 10.0, 10.0]}


@pytest.fixture(scope="module")
def three_power_ups():
    kw = dict(sensor="consumer", truth="kinematic", duration=30.0, unit_seed=2)
    return [generate_drive(sc, seed=s, sensor_overrides=TURN_ON_ONLY, **kw)
            for sc, s in (("highway", 1), ("slalom", 2), ("accel-brake", 3))]


def test_fitted_offsets_match_the_true_turn_on_differences(three_power_ups):
    """Done-when of issue 26: on three training drives with known turn-on biases the fitted offset
    differences match the true ones within 3 sigma of their reported uncertainty. On x and y, which
    the drives excite; z is left out: its truth is constant on the two manoeuvres and moves 0.02 m/s^2
    on the highway, against 0.004 of noise, so the fitted z scale is attenuated by the noise in the
    regressor (errors in variables: 0.81 where the unit has 1) and the offsets with it, a bias no
    variance covers."""
    rep = add_true_turn_on(calibrate(three_power_ups, trainers=("lm", "fir", "linear"), axes="xy", features="taps",
                                     hidden=(3,), seed=0, with_uncertainty=False), three_power_ups)
    true = None
    for name in ("lm", "fir", "linear"):
        info = rep.models[name].info["drive_offsets"]
        est, std = np.asarray(info["turn_on_est"]), np.asarray(info["offset_std"])
        true = np.asarray(info["turn_on_true"])
        assert np.abs(true).max() > 5e-3          # the drives' turn-ons do differ (10 mg sigma)
        for d in (1, 2):
            diff_est, diff_true = est[d] - est[0], true[d] - true[0]
            sigma = np.hypot(std[d], std[0])
            assert (np.abs(diff_est - diff_true) <= 3 * sigma).all(), (name, d, diff_est, diff_true, sigma)
            assert (sigma < 0.05 * np.abs(true).max()).all()     # an uncertainty that says something
    assert rep.info["power_ups"] == 3 and rep.info["drive_offsets"] is True


def test_pooled_fit_learns_turn_on_differences_as_signal(three_power_ups):
    """Why the offsets are there: the fit without them is pulled (its map of a new power-up differs
    from the map with them by more than the offsets' own uncertainty)."""
    kw = dict(trainers=("fir",), axes="x", features="taps", hidden=(3,), seed=0, with_uncertainty=False)
    a = calibrate(three_power_ups, drive_offsets=True, **kw)
    b = calibrate(three_power_ups, drive_offsets=False, **kw)
    assert "drive_offsets" not in b.models["fir"].info and b.info["power_ups"] == 1
    assert not np.allclose(a.models["fir"].params, b.models["fir"].params, rtol=1e-3)


def test_power_up_labels(three_power_ups):
    d = three_power_ups

    class Part:   # the fields labels() reads
        def __init__(self, drive, n):
            self.drive, self.t = drive, np.zeros(n)

    assert do.labels(d, [Part(0, 3), Part(1, 2)]).tolist() == [0, 0, 0, 1, 1]
    assert do.labels(d, [Part(0, 3), Part(0, 2)]) is None          # one power-up: the plain fit
    bare = type(d[0])(d[0].columns, {})                             # a recording without seeds
    assert do.labels([bare, bare], [Part(0, 1), Part(1, 1)]).tolist() == [0, 1]
