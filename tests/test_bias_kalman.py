"""The encoder-aided bias Kalman filter (calib/bias_kalman.py): closed-form synthetic cases,
causality, the levelling ambiguity, simulated drives scored against the oracle offset, bad input."""
from __future__ import annotations

import math

import numpy as np
import pytest

from accelcal.calib.bias_kalman import BiasKalmanConfig, estimate
from accelcal.core.errors import BadInput

G = 9.80665
MG = 0.00980665
FS = 100.0


def _synthetic(grade=0.0, bias=(0.02, -0.01, 0.015), duration=120.0, noise=0.01, seed=0, ppr=200, radius=0.31):
    """A straight road at a speed 10 + 3 sin(0.2 t) m/s on a constant grade, white noise, floor counts."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(duration * FS)) / FS
    v = 10.0 + 3.0 * np.sin(0.2 * t)
    vdot = 0.6 * np.cos(0.2 * t)
    dist = 10.0 * t + 15.0 * (1.0 - np.cos(0.2 * t))
    th = math.atan(grade)
    b = np.asarray(bias)
    a = np.column_stack([vdot + G * math.sin(th), np.zeros_like(t), np.full_like(t, G * math.cos(th))])
    a = a + b + noise * rng.normal(size=a.shape)
    counts = np.floor(dist * ppr / (2 * math.pi * radius)).astype(np.int64)
    return t, a, counts, v


def test_flat_known_grade_converges_within_two_sigma():
    """(a) the road known flat (tight grade prior): b_x converges, its error within 2 sigma, sigma shrinks."""
    t, a, counts, _ = _synthetic()
    cfg = BiasKalmanConfig(grade_prior_sigma=1e-4, grade_walk_rt_m=0.0)
    prior = 10 * MG
    e = estimate(t, a, enc_counts=counts, prior_bias_sigma=prior, config=cfg)
    err = e.bias[-1, 0] - 0.02
    assert abs(err) <= 2 * e.bias_sigma[-1, 0]
    assert abs(err) < 1 * MG
    assert e.bias_sigma[-1, 0] < 0.2 * prior
    assert e.bias_sigma[6000, 0] < e.bias_sigma[1000, 0] < prior
    assert abs(e.speed[-1] - (10 + 3 * math.sin(0.2 * t[-1]))) < 0.05


def test_constant_grade_keeps_x_at_prior():
    """(b) a constant 5 % grade the filter does not know: b_x stays at its prior, sigma does not shrink."""
    bias_x = 0.02
    t, a, counts, _ = _synthetic(grade=0.05, bias=(bias_x, 0.0, 0.0))
    prior = 3 * MG                     # a map's turn-on spread: far tighter than g * grade prior
    cfg = BiasKalmanConfig(grade_prior_sigma=0.05)
    e = estimate(t, a, enc_counts=counts, prior_bias_sigma=prior, config=cfg)
    assert np.abs(e.bias[:, 0]).max() <= 1 * MG
    assert e.bias_sigma[:, 0].min() >= 0.9 * prior
    # the filter's answer is the combination of the two priors (module docstring), nothing more:
    sg = G * 0.05
    expect_sigma = prior * sg / math.hypot(prior, sg)
    assert e.bias_sigma[-1, 0] == pytest.approx(expect_sigma, rel=0.02)
    expect_shift = prior ** 2 / (prior ** 2 + sg ** 2) * (bias_x + G * math.sin(math.atan(0.05)))
    assert e.bias[-1, 0] == pytest.approx(expect_shift, abs=0.2 * MG)
    assert e.corr_bx_grade[-1] < -0.05
    # the grade takes the rest: b_x + g sin(theta) is what x sees
    assert G * math.sin(e.grade[-1]) + e.bias[-1, 0] == pytest.approx(bias_x + G * math.sin(math.atan(0.05)),
                                                                       abs=1.0 * MG)


def test_causal():
    """(c) row k uses rows <= k: perturbing rows > k leaves rows <= k bit-identical."""
    t, a, counts, _ = _synthetic(duration=20.0)
    rng = np.random.default_rng(1)
    w = 0.05 * rng.normal(size=a.shape)
    ref = estimate(t, a, enc_counts=counts, w=w, prior_bias_sigma=5 * MG)
    k = 900
    a2, c2, w2 = a.copy(), counts.copy(), w.copy()
    a2[k + 1:] += 3.0
    c2[k + 1:] += 1000
    w2[k + 1:] -= 0.5
    t2 = t.copy()
    t2[k + 1:] += 0.5
    got = estimate(t2, a2, enc_counts=c2, w=w2, prior_bias_sigma=5 * MG)
    for name in ("bias", "bias_sigma", "speed", "grade", "grade_sigma", "bank", "corr_bx_grade"):
        np.testing.assert_array_equal(getattr(got, name)[:k + 1], getattr(ref, name)[:k + 1], err_msg=name)
        assert not np.array_equal(getattr(got, name)[k + 1:], getattr(ref, name)[k + 1:]), name


# ---- simulated drives, scored against the oracle offset (the filter never sees it) ----

def _prior_sigma(meta_sensor_spec_mg=20.0, mounting_3sigma_deg=1.0, scale_3sigma=0.01):
    """What a user knows from the consumer datasheet: zero-g offset 20 mg 3-sigma, 1 deg mounting (x, y:
    g sin of it), 1 % scale (z: times g). 1-sigma per axis, m/s^2."""
    off = meta_sensor_spec_mg / 3 * MG
    mnt = G * math.radians(mounting_3sigma_deg / 3)
    sc = G * scale_3sigma / 3
    return np.array([math.hypot(off, mnt), math.hypot(off, mnt), math.hypot(off, sc)])


@pytest.fixture(scope="module")
def run_drive():
    from accelcal.sim.pipeline import generate_drive

    cache = {}

    def run(scenario, **cfg_kw):
        key = (scenario, tuple(sorted(cfg_kw.items())))
        if key not in cache:
            d = generate_drive(scenario, sensor="consumer", truth="kinematic", seed=0, unit_seed=0)
            veh, enc = d.meta["vehicle"], d.meta["encoder"]
            # geometry a user measures: the sensor from the car's reference point, the encoder wheel's side
            cfg = BiasKalmanConfig(encoder_ppr=int(enc["ppr"]), wheel_radius_m=float(enc["radius"]),
                                   lever_arm_m=tuple(veh["lever_arm"]), wheel_y_m=veh["params"]["rl_wheel_y"],
                                   **cfg_kw)
            a, t = d.stack("a_raw"), d["t"]
            prior = _prior_sigma()
            e = estimate(t, a, enc_counts=d["enc_counts"], w=d.stack("w_raw"), prior_bias_sigma=prior, config=cfg)
            true = np.cumsum(a - d.stack("f_band"), axis=0) / np.arange(1, len(t) + 1)[:, None]
            grade = d["grade"] if "grade" in d else np.zeros(len(t))
            cache[key] = (t, e, true, prior, grade)
        return cache[key]

    return run


def _row(t, s):
    return min(int(np.searchsorted(t, s)), len(t) - 1)


@pytest.mark.slow
def test_sim_grade_x_not_separated(run_drive):
    """grade (constant 5 % at 15 m/s): b_x keeps its prior's sigma; its shift is the two-prior combination.

    Measured (consumer, seed 0, unit 0, prior 8.85 mg): b_x 1.77 mg from the prior mean (1 mg of the
    brief does not hold: the optimal shift is prior^2 / (prior^2 + (g 0.05)^2) x (b + g sin theta) =
    1.7 mg with this prior), sigma 8.71 mg = 0.98 x prior, error -5.7 mg.
    """
    t, e, true, prior, grade = run_drive("grade")
    sg = G * BiasKalmanConfig().grade_prior_sigma
    k = len(t) - 1
    assert e.bias_sigma[:, 0].min() >= 0.9 * prior[0]
    shift = prior[0] ** 2 / (prior[0] ** 2 + sg ** 2) * (true[k, 0] + G * math.sin(math.atan(grade[k])))
    assert abs(e.bias[k, 0] - shift) < 0.5 * MG
    assert abs(e.bias[k, 0]) < shift + 1 * MG


@pytest.mark.slow
def test_sim_country_road_within_two_sigma(run_drive):
    """country-road (hills, bends): after 60 s the x error is within 2 of its own sigmas, the grade tracked."""
    t, e, true, prior, grade = run_drive("country-road")
    for s in (60.0, 90.0):
        k = _row(t, s)
        assert abs(e.bias[k, 0] - true[k, 0]) <= 2 * e.bias_sigma[k, 0]
    k = _row(t, 60.0)
    assert np.abs(e.grade[k:] - np.arctan(grade[k:])).max() < 0.04


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["stop-and-go", "highway", "slalom"])
def test_sim_flat_x(run_drive, scenario):
    """Flat scenarios: with the grade unknown (5 % prior) b_x is not observable on a straight road, so the
    2 mg of the brief is not reached; the error stays within 2 of its sigmas. With the road known flat
    (as a map gives it) the error after 60 s is <= 2 mg."""
    t, e, true, prior, _ = run_drive(scenario)
    k = _row(t, 60.0)
    assert abs(e.bias[k, 0] - true[k, 0]) <= 2 * e.bias_sigma[k, 0]
    if scenario == "highway":
        return          # not flat: +2 / -1.5 % grades
    t, e, true, prior, _ = run_drive(scenario, grade_prior_sigma=1e-4, grade_walk_rt_m=0.0, bank_prior_sigma=1e-4,
                                     bank_walk_rt_m=0.0)
    k = _row(t, min(60.0, t[-1]))
    assert abs(e.bias[k, 0] - true[k, 0]) <= 2 * MG
    assert abs(e.bias[k, 0] - true[k, 0]) <= 2 * e.bias_sigma[k, 0]


# ---- bad input ----

def _good():
    t, a, counts, _ = _synthetic(duration=2.0)
    return t, a, counts


@pytest.mark.parametrize("change, field", [
    (lambda kw: kw.update(enc_counts=None), "enc_counts"),
    (lambda kw: kw.update(enc_counts=kw["enc_counts"][:-1]), "enc_counts"),
    (lambda kw: kw.update(a=kw["a"][:-1]), "a"),
    (lambda kw: kw.update(w=np.zeros((3, 3))), "w"),
    (lambda kw: kw["t"].__setitem__(50, kw["t"][49]), "t"),
    (lambda kw: kw.update(prior_bias_sigma=-0.01), "prior_bias_sigma"),
    (lambda kw: kw.update(prior_bias_sigma=(0.01, 0.0, 0.01)), "prior_bias_sigma"),
    (lambda kw: kw["a"].__setitem__((3, 1), np.nan), "a"),
])
def test_bad_input_names_field(change, field):
    t, a, counts = _good()
    kw = dict(t=t.copy(), a=a.copy(), enc_counts=counts.copy(), prior_bias_sigma=0.01)
    change(kw)
    with pytest.raises(BadInput) as err:
        estimate(kw.pop("t"), kw.pop("a"), **kw)
    assert err.value.field == field


@pytest.mark.parametrize("kw, field", [
    ({"grade_prior_sigma": -0.01}, "grade_prior_sigma"),
    ({"encoder_ppr": 0}, "encoder_ppr"),
    ({"wheel_radius_m": float("nan")}, "wheel_radius_m"),
    ({"bias_walk_m_s2_rt_s": -1.0}, "bias_walk_m_s2_rt_s"),
    ({"lever_arm_m": (1.0, 2.0)}, "lever_arm_m"),
])
def test_bad_config_names_field(kw, field):
    with pytest.raises(BadInput) as err:
        BiasKalmanConfig(**kw)
    assert err.value.field == field
