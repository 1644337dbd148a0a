"""The on-road power-up offset estimator (:mod:`accelcal.calib.standstill`, project issue 26).

Closed form and Monte Carlo on synthetic records (no simulator), causality to the bit, the
detector's three tests one by one, a simulated stop-and-go drive against the oracle offset, the
levelling ambiguity and gravity's value, and bad input.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from accelcal.calib.standstill import STANDARD_GRAVITY, StandstillConfig, estimate
from accelcal.core.errors import BadInput

FS = 100.0
G = STANDARD_GRAVITY


def _rest(n: int, bias, sigma: float, rng, *, g: float = G, grade: float = 0.0) -> np.ndarray:
    """(n, 3) output of a unit at rest on a road of ``grade`` (rise/run, nose up): gravity's
    reaction (sin, 0, cos) g, plus ``bias`` and white noise of per-sample sigma ``sigma``."""
    th = math.atan(grade)
    f = np.array([g * math.sin(th), 0.0, g * math.cos(th)])
    return f + np.asarray(bias, float) + sigma * rng.standard_normal((n, 3))


def _t(n: int) -> np.ndarray:
    return np.arange(n) / FS


# -- 1. closed form ------------------------------------------------------------------------------

SIGMA, S0, T_STOP = 0.01, 0.001, 3.0
MU0 = np.array([0.002, -0.001, 0.003])


def test_posterior_sigma_is_the_closed_form_at_every_row():
    """Known white noise: after n samples the variance is exactly 1 / (1/s0^2 + n/s^2), and n is
    what the window and the guard leave of the record (its first window_s + guard_s)."""
    cfg = StandstillConfig()
    n_rows = int(T_STOP * FS)
    a = _rest(n_rows, MU0, SIGMA, np.random.default_rng(1))
    e = estimate(a, _t(n_rows), prior_mean=MU0, prior_sigma=S0, noise_sigma=SIGMA, config=cfg)
    n_used = n_rows - round(cfg.window_s * FS) - round(cfg.guard_s * FS)
    assert e.updates[-1] == n_used == 240
    closed = 1.0 / np.sqrt(1.0 / S0 ** 2 + e.updates / SIGMA ** 2)
    np.testing.assert_allclose(e.sigma, np.repeat(closed[:, None], 3, axis=1), rtol=1e-12, atol=0)
    # the prior weighs: without it the same samples would give 6.45e-4, not 5.42e-4
    assert e.sigma[-1, 2] < 0.9 * SIGMA / math.sqrt(n_used)
    # before the first sample the estimate is the prior itself
    first = int(np.argmax(e.updates > 0))
    assert first == round((cfg.window_s + cfg.guard_s) * FS)
    np.testing.assert_array_equal(e.bias[:first], np.repeat(MU0[None], first, axis=0))
    np.testing.assert_array_equal(e.sigma[:first], np.full((first, 3), S0))


def _monte_carlo(n_seeds: int, noise_sigma):
    n_rows = int(T_STOP * FS)
    errs, sig = [], []
    for seed in range(n_seeds):
        rng = np.random.default_rng(seed)
        b = MU0 + S0 * rng.standard_normal(3)      # the bias drawn from the prior it is told
        e = estimate(_rest(n_rows, b, SIGMA, rng), _t(n_rows), prior_mean=MU0, prior_sigma=S0,
                     noise_sigma=noise_sigma)
        errs.append(e.bias[-1] - b)
        sig.append(e.sigma[-1])
    return np.sqrt(np.mean(np.square(errs), axis=0)), np.mean(sig, axis=0)


def test_error_rms_over_200_records_matches_the_posterior_sigma():
    """200 records, bias drawn from the prior: the RMS error of every axis is within 10 % of the
    posterior sigma (z through |f| = g, whose second-order term h^2 / 2g is 1e-5 here: 2 % of it).
    Measured ratios x, y, z: 1.056, 1.019, 1.024 (the RMS of 200 draws scatters by 5 %)."""
    rms, sig = _monte_carlo(200, SIGMA)
    closed = 1.0 / math.sqrt(1.0 / S0 ** 2 + 240 / SIGMA ** 2)
    np.testing.assert_allclose(sig, closed, rtol=1e-12)
    ratio = rms / closed
    assert np.all(np.abs(ratio - 1.0) < 0.10), ratio


def test_estimated_noise_costs_little_on_white_noise():
    """Without noise_sigma the window's first differences stand in for it. On the same 200 white-
    noise records: the mean reported sigma is within 3 % of the closed form (measured -1.2, -1.6,
    -1.6 %: 1/s^2 of an estimated s is biased high, Jensen), and the RMS error is at most 5 % above
    the known-noise one, paired record by record (measured +3.5, +3.1, +2.2 %: weights that vary
    with the window's estimate). Unpaired, RMS / closed form is 1.093, 1.051, 1.047."""
    rms_known, _ = _monte_carlo(200, SIGMA)
    rms, sig = _monte_carlo(200, None)
    closed = 1.0 / math.sqrt(1.0 / S0 ** 2 + 240 / SIGMA ** 2)
    assert np.all(np.abs(sig / closed - 1.0) < 0.03), sig / closed
    assert np.all((rms / rms_known > 1.0) & (rms / rms_known < 1.05)), rms / rms_known


def test_bias_walk_grows_the_variance_between_stops():
    """With process noise q the variance grows by q^2 dt per row while no sample is used
    (the car moves: counts advance), from the prior's s0^2."""
    n = 500
    a = _rest(n, MU0, SIGMA, np.random.default_rng(2))
    q = 1e-4
    e = estimate(a, _t(n), enc_counts=np.arange(n), prior_sigma=S0, noise_sigma=SIGMA,
                 config=StandstillConfig(bias_walk=q))
    assert not e.standstill.any() and e.updates[-1] == 0
    np.testing.assert_allclose(e.sigma[:, 0], np.sqrt(S0 ** 2 + q ** 2 * _t(n)), rtol=1e-12)


def test_z_holds_with_a_large_horizontal_offset():
    """z comes from |a - b_xy| = g, the horizontal offset taken out first: with b_xy = (0.5,
    -0.3) m/s^2 (a 3 deg mounting tilt's worth) z is still within 4 sigma of the truth; |a| - g
    would read it 0.017 m/s^2 high, (0.5^2 + 0.3^2) / 2g, 30 sigma."""
    n = 800
    b = np.array([0.5, -0.3, 0.02])
    e = estimate(_rest(n, b, SIGMA, np.random.default_rng(10)), _t(n), prior_sigma=1.0, noise_sigma=SIGMA)
    assert np.all(np.abs(e.bias[-1] - b) < 4 * e.sigma[-1]), (e.bias[-1] - b) / e.sigma[-1]
    assert (b[0] ** 2 + b[1] ** 2) / (2 * G) > 30 * e.sigma[-1, 2]


# -- 2. causality --------------------------------------------------------------------------------

def _drive_like(rng, n=1200):
    """Moves (counts advance, accelerations, yaw), stops, moves again: every branch of the filter."""
    t = _t(n)
    moving = (t < 3.0) | ((t >= 7.0) & (t < 8.0))
    a = _rest(n, MU0, SIGMA, rng)
    a[moving, 0] += 1.5 * np.sin(2 * np.pi * 0.7 * t[moving])
    counts = np.cumsum(moving.astype(int))
    w = 0.002 * rng.standard_normal((n, 3))
    w[moving, 2] += 0.2
    return a, t, counts, w


@pytest.mark.parametrize("noise_sigma", [None, SIGMA])
def test_rows_after_k_never_reach_row_k(noise_sigma):
    """Perturb every input after row k (values, counts, gyro, later times kept increasing): rows
    <= k are bit-identical, and the perturbation is seen after k (the test is not vacuous)."""
    a, t, counts, w = _drive_like(np.random.default_rng(3))
    kw = dict(prior_sigma=0.05, noise_sigma=noise_sigma)
    base = estimate(a, t, enc_counts=counts, w_raw=w, **kw)
    assert base.standstill.any() and (~base.standstill).any()
    for k in (40, 299, 350, 420, 555, 699, 760, 1100):
        rng = np.random.default_rng(k)
        a2, t2, c2, w2 = a.copy(), t.copy(), counts.copy(), w.copy()
        a2[k + 1:] += rng.standard_normal(a2[k + 1:].shape)
        t2[k + 1:] += 0.003 * np.arange(1, len(t) - k)
        c2[k + 1:] += rng.integers(0, 5, len(t) - k - 1)
        w2[k + 1:] += rng.standard_normal(w2[k + 1:].shape)
        got = estimate(a2, t2, enc_counts=c2, w_raw=w2, **kw)
        for name in ("bias", "sigma", "standstill", "updates", "noise"):
            np.testing.assert_array_equal(getattr(got, name)[: k + 1], getattr(base, name)[: k + 1],
                                          err_msg=f"{name} at rows <= {k}")
        assert not np.array_equal(got.bias[k + 1:], base.bias[k + 1:]) or \
            not np.array_equal(got.standstill[k + 1:], base.standstill[k + 1:]), k


# -- 3. the detector -----------------------------------------------------------------------------

def _braking_then_stop(ripple: float, n=600, s=300):
    rng = np.random.default_rng(4)
    a = _rest(n, MU0, SIGMA, rng)
    a[:s, 0] += -2.0 + ripple * np.sin(2 * np.pi * 1.3 * _t(s))
    counts = np.where(np.arange(n) < s, np.arange(n), s - 1)
    w = 0.002 * rng.standard_normal((n, 3))
    return a, counts, w


def test_mask_off_while_moving_on_once_the_window_is_quiet():
    """Braking at 2 m/s^2 with a 0.5 m/s^2 ripple (brake pressure, road), counts advancing, then a
    stop at row s: with any set of sensors the mask is off while moving and turns on at the first
    window that holds only rest rows (s + 49 for a 50-row window), not one row earlier or later."""
    s = 300
    a, counts, w = _braking_then_stop(0.5, s=s)
    cfg = StandstillConfig()
    win = round(cfg.window_s * FS)
    for kw in (dict(enc_counts=counts, w_raw=w), dict(enc_counts=counts), dict(w_raw=w), {}):
        m = estimate(a, _t(len(a)), prior_sigma=0.05, config=cfg, **kw).standstill
        assert not m[: s + win - 1].any(), kw.keys()
        assert m[s + win - 1:].all(), kw.keys()


def test_steady_braking_passes_the_accelerometer_alone():
    """The same stop after a steady 2 m/s^2 braking (no ripple): the accelerometer's spread is
    noise only, so by itself it takes the braking for rest (the documented blind spot); the
    counts reject it, and the window straddling the stop's step still sees the step."""
    s = 300
    a, counts, w = _braking_then_stop(0.0, s=s)
    alone = estimate(a, _t(len(a)), w_raw=w, prior_sigma=0.05).standstill
    assert alone[50:s].all() and not alone[s:s + 49].any() and alone[s + 49:].all()
    full = estimate(a, _t(len(a)), enc_counts=counts, w_raw=w, prior_sigma=0.05).standstill
    assert not full[: s + 49].any() and full[s + 49:].all()


def test_counts_reject_a_quiet_cruise():
    """Constant speed on a smooth road: the accelerometer and the gyro read exactly like rest.
    Only the counts tell; with them the mask stays off, without them it (wrongly) turns on --
    what the counts test guards against."""
    n = 600
    rng = np.random.default_rng(5)
    a = _rest(n, MU0, SIGMA, rng)
    w = 0.002 * rng.standard_normal((n, 3))
    counts = (np.arange(n) * 1.7).astype(int)         # ~170 counts/s: ~10 km/h
    assert not estimate(a, _t(n), enc_counts=counts, w_raw=w, prior_sigma=0.05).standstill.any()
    assert estimate(a, _t(n), w_raw=w, prior_sigma=0.05).standstill[60:].all()


def test_gyro_rejects_a_steady_turn_without_counts():
    """A steady turn (constant 2 m/s^2 lateral, 0.2 rad/s yaw) in a recording with no encoder:
    the accelerometer is quiet, the gyro is not -- what the gyro test guards against."""
    n = 600
    rng = np.random.default_rng(6)
    a = _rest(n, MU0, SIGMA, rng)
    a[:, 1] += 2.0
    w = 0.002 * rng.standard_normal((n, 3))
    w[:, 2] += 0.2
    assert not estimate(a, _t(n), w_raw=w, prior_sigma=0.05).standstill.any()
    assert estimate(a, _t(n), prior_sigma=0.05).standstill[60:].all()


def test_accelerometer_rejects_shaking_with_counts_still():
    """Wheels still (counts constant), the body shaken (loading, a door, someone climbing in):
    the spread test keeps those samples out -- what the accelerometer test guards against."""
    n = 600
    rng = np.random.default_rng(7)
    a = _rest(n, MU0, SIGMA, rng)
    a[200:400] += 0.3 * rng.standard_normal((200, 3))
    m = estimate(a, _t(n), enc_counts=np.zeros(n, int), prior_sigma=0.05).standstill
    assert not m[200:449].any()
    assert m[50:200].all() and m[449:].all()


# -- 4. a simulated drive ------------------------------------------------------------------------

SIM_GRAVITY = 9.81   # the simulator's world (models/car.xml: gravity="0 0 -9.81")
REST_V = 1e-4        # m/s: the truth's standstill (the kinematic car's speed decays to 1e-20)


@pytest.fixture(scope="module")
def drives():
    """The stop-and-go drive of the consumer unit, and the same drive without white noise and
    quantization (every other realization is its own seeded stream, so it is unchanged: the
    realized parameters differ in n2 alone), whose a_raw - f_band is the offset without noise."""
    from accelcal.sim.pipeline import generate_drive

    kw = dict(sensor="consumer", truth="kinematic", seed=0, unit_seed=0)
    d = generate_drive("stop-and-go", **kw)
    clean = generate_drive("stop-and-go", sensor_overrides={"noise.enabled": False,
                                                            "quantization.enabled": False}, **kw)
    rd, rc = d.meta["sensor"]["realized"], clean.meta["sensor"]["realized"]
    assert {k for k in rd if rd[k] != rc[k]} == {"n2"}
    return d, clean


def _stops(d) -> list[tuple[int, int]]:
    rest = np.asarray(d["v"]) < REST_V
    e = np.flatnonzero(np.diff(np.r_[0, rest.astype(int), 0]))
    return list(zip(e[::2].tolist(), e[1::2].tolist()))


def _run(d, **kw):
    # prior: no map, zero mean, 0.1 m/s^2 (~10 mg): covers the datasheet's +-20 mg zero-g offset
    # (3 sigma), +-1 % scale on z's 1 g and +-1 deg mounting tilt on x/y (0.17 m/s^2 at 3 sigma)
    return estimate(d.stack("a_raw"), d.t, enc_counts=d["enc_counts"], w_raw=d.stack("w_raw"),
                    prior_sigma=0.1, **kw)


def _white_sigma(d) -> float:
    """Per-sample 1-sigma of the white noise at the ODR, from the realized two-sided density n2
    (m/s^2/sqrt(Hz)): n2 sqrt(fs). It is added before the part's 25 Hz low-pass, whose gain at DC
    is 1, so the mean of n outputs has sigma n2 sqrt(fs) / sqrt(n) = n2 / sqrt(T)."""
    n2 = np.asarray(d.meta["sensor"]["realized"]["n2"])
    assert d.meta["sensor"]["units"]["n2"] == "m/s^2/sqrt(Hz) two-sided"
    return float(n2[2]) * math.sqrt(d.meta["odr_hz"])


def test_first_stop_z_within_twice_the_white_noise_limit(drives):
    """At the end of the drive's first stop (the standstill at power-up, 1.82 s) the z error is
    within 2 x s / sqrt(T fs), s the white-noise sigma from the sensor metadata (7.63e-3 m/s^2;
    figure 5.65e-4 m/s^2), against both oracles: the mean of a_raw - f_band over the stop's rows
    (measured error: +0.43 figures) and the noise-free offset (+0.08). x and y, first oracle:
    -1.48 and +0.03 figures. The estimator uses 116 of the 182 rows (window 0.5 s, guard 0.1 s),
    so its own white-noise sigma is 1.25 figures (0.76 against the first oracle, which shares
    the noise of those rows). Gravity is the simulator's 9.81 (next test: the default's error)."""
    d, clean = drives
    a0, a1 = _stops(d)[0]
    assert a0 == 0 and a1 - a0 >= 150
    fs = d.meta["odr_hz"]
    stop_s = (a1 - a0) / fs
    figure = _white_sigma(d) / math.sqrt(stop_s * fs)
    e = _run(d, config=StandstillConfig(gravity=SIM_GRAVITY))
    k = a1 - 1
    oracle = (d.stack("a_raw") - d.stack("f_band"))[a0:a1].mean(axis=0)
    noise_free = (clean.stack("a_raw") - d.stack("f_band"))[a0:a1].mean(axis=0)
    err = e.bias[k] - oracle
    assert np.all(np.abs(err) <= 2 * figure), err / figure
    assert abs(e.bias[k, 2] - noise_free[2]) <= 2 * figure, (e.bias[k, 2] - noise_free[2]) / figure
    assert e.updates[k] == a1 - a0 - 66
    # the unit's offset is far from the prior's zero mean: the estimate moved there
    assert np.all(np.abs(oracle) > 40 * figure)


def test_standard_gravity_reads_z_high_by_the_gravity_difference(drives):
    """The estimate of z is only as good as the gravity it is given: with the default
    9.80665 m/s^2 on the simulator's 9.81 world, z reads 3.35e-3 m/s^2 high (6 figures), one
    for one -- why the drive tests pass the simulator's gravity."""
    d, _ = drives
    a0, a1 = _stops(d)[0]
    e_std, e_sim = _run(d), _run(d, config=StandstillConfig(gravity=SIM_GRAVITY))
    shift = e_std.bias[a1 - 1] - e_sim.bias[a1 - 1]
    np.testing.assert_allclose(shift, [0.0, 0.0, SIM_GRAVITY - G], rtol=1e-3, atol=1e-12)
    figure = _white_sigma(d) / math.sqrt(a1 - a0)
    oracle = (d.stack("a_raw") - d.stack("f_band"))[a0:a1, 2].mean()
    assert abs(e_std.bias[a1 - 1, 2] - oracle) > 2 * figure


def test_no_launch_sample_enters_the_estimate(drives):
    """Each launch: the counts first change 0.09-0.18 s after the car moves and the spread test
    needs 3-4 rows, so the mask stays on for up to 4 rows of acceleration. With the 0.1 s guard
    every sample used lies at rest; without it (guard_s=0) launch samples enter x (f_band_x up
    to 0.29 m/s^2 in them). A sample used at row k is row k - guard (uniform grid)."""
    d, _ = drives
    v = np.asarray(d["v"])
    fs = d.meta["odr_hz"]
    for guard in (0.1, 0.0):
        e = _run(d, config=StandstillConfig(gravity=SIM_GRAVITY, guard_s=guard))
        rows = np.flatnonzero(np.diff(np.r_[0, e.updates])) - round(guard * fs)
        assert np.array_equal(np.diff(np.r_[0, e.updates])[rows + round(guard * fs)], np.ones(len(rows)))
        moving = rows[v[rows] >= REST_V]
        if guard:
            assert len(moving) == 0, moving
        else:
            assert len(moving) >= 10 and np.abs(d["f_band_x"][moving]).max() > 0.2
        # the mask's own lag: never more than 5 rows of motion per launch
        on_moving = np.flatnonzero(e.standstill & (v >= REST_V))
        assert len(on_moving) <= 5 * len(_stops(d))


def test_accelerometer_alone_takes_the_cruise_for_rest(drives):
    """Without counts and gyro the smooth kinematic cruise passes the spread test (the documented
    limit): the mask is on over most of the drive and the estimate is corrupted (x and z by
    tens of figures by the second stop); with counts and gyro it is on at the stops alone."""
    d, _ = drives
    v = np.asarray(d["v"])
    cfg = StandstillConfig(gravity=SIM_GRAVITY)
    alone = estimate(d.stack("a_raw"), d.t, prior_sigma=0.1, config=cfg)
    full = _run(d, config=cfg)
    assert alone.standstill[v > 1.0].mean() > 0.5
    assert not full.standstill[v > 0.02].any()
    a0, a1 = _stops(d)[1]
    oracle = (d.stack("a_raw") - d.stack("f_band"))[a0:a1].mean(axis=0)
    figure = _white_sigma(d) / math.sqrt(a1 - a0)
    assert abs(alone.bias[a1 - 1, 0] - oracle[0]) > 20 * figure
    assert abs(full.bias[a1 - 1, 2] - oracle[2]) <= 2 * figure


def test_window_noise_reads_low_behind_the_parts_low_pass(drives):
    """The consumer part's white noise passes its 25 Hz low-pass (order 2, at fs/4: noise power
    gain 1/2, lag-one correlation 0.586) before the register, so the window's first differences
    read sqrt(0.5 x 0.414) = 0.455 of n2 sqrt(fs) (0.49 with quantization), and the reported
    sigma is overconfident by about that factor; given noise_sigma = n2 sqrt(fs) it is not."""
    d, _ = drives
    a0, a1 = _stops(d)[1]
    s_white = _white_sigma(d)
    e = _run(d, config=StandstillConfig(gravity=SIM_GRAVITY))
    ratio = np.nanmedian(e.noise[a0:a1][e.standstill[a0:a1]], axis=0) / s_white
    assert np.all((ratio > 0.42) & (ratio < 0.56)), ratio
    given = _run(d, config=StandstillConfig(gravity=SIM_GRAVITY), noise_sigma=s_white)
    k = a1 - 1
    np.testing.assert_allclose(given.sigma[k], 1.0 / np.sqrt(1 / 0.1 ** 2 + given.updates[k] / s_white ** 2),
                               rtol=1e-12)
    assert np.all(e.sigma[k] < 0.6 * given.sigma[k])


# -- the levelling ambiguity ---------------------------------------------------------------------

def test_a_grade_reads_as_x_offset_and_lowers_z():
    """At rest on a 5 % grade the x estimate is b_x + g sin(theta) (0.4897 m/s^2) and z is low
    by g (1 - cos(theta)) (0.0122 m/s^2): tilt and offset cannot be told apart at rest."""
    n = 800
    b = np.array([0.02, -0.01, 0.03])
    e = estimate(_rest(n, b, SIGMA, np.random.default_rng(8), grade=0.05), _t(n), prior_sigma=0.1,
                 noise_sigma=SIGMA)
    th = math.atan(0.05)
    want = b + [G * math.sin(th), 0.0, -G * (1 - math.cos(th))]
    tol = 4 * e.sigma[-1]
    assert np.all(np.abs(e.bias[-1] - want) < tol), (e.bias[-1] - want) / e.sigma[-1]


# -- 5. bad input --------------------------------------------------------------------------------

def _good(n=100):
    return _rest(n, MU0, SIGMA, np.random.default_rng(9)), _t(n)


@pytest.mark.parametrize("field, change", [
    ("a_raw", lambda a, t, kw: (a[:-1], t, kw)),
    ("a_raw", lambda a, t, kw: (a[:, :2], t, kw)),
    ("a_raw", lambda a, t, kw: (np.where(np.arange(len(a))[:, None] == 7, np.nan, a), t, kw)),
    ("t", lambda a, t, kw: (a, np.r_[t[:50], t[49:-1]], kw)),
    ("t", lambda a, t, kw: (a, t[::-1], kw)),
    ("t", lambda a, t, kw: (a, t[:, None], kw)),
    ("enc_counts", lambda a, t, kw: (a, t, {**kw, "enc_counts": np.zeros(len(t) + 1)})),
    ("w_raw", lambda a, t, kw: (a, t, {**kw, "w_raw": np.zeros((len(t) - 3, 3))})),
    ("prior_sigma", lambda a, t, kw: (a, t, {**kw, "prior_sigma": -0.01})),
    ("prior_sigma", lambda a, t, kw: (a, t, {**kw, "prior_sigma": (0.01, 0.0, 0.01)})),
    ("prior_sigma", lambda a, t, kw: (a, t, {**kw, "prior_sigma": (0.01, 0.01)})),
    ("prior_mean", lambda a, t, kw: (a, t, {**kw, "prior_mean": (0.0, math.inf, 0.0)})),
    ("noise_sigma", lambda a, t, kw: (a, t, {**kw, "noise_sigma": 0.0})),
    ("config", lambda a, t, kw: (a, t, {**kw, "config": {"window_s": 0.5}})),
])
def test_bad_input_names_the_field(field, change):
    a, t = _good()
    a, t, kw = change(a, t, {"prior_sigma": 0.01})
    with pytest.raises(BadInput) as exc:
        estimate(a, t, **kw)
    assert exc.value.field == field
    assert repr(field) in str(exc.value)


def test_non_increasing_time_says_where():
    a, t = _good()
    t[30] = t[29]
    with pytest.raises(BadInput, match=r"not strictly increasing at row 30"):
        estimate(a, t, prior_sigma=0.01)


@pytest.mark.parametrize("field, value", [
    ("window_s", 0.0), ("window_s", math.nan), ("guard_s", -0.1), ("accel_spread_max", -1.0),
    ("gyro_rate_max", 0.0), ("gravity", math.inf), ("bias_walk", -1e-5), ("window_s", True),
    ("window_s", "0.5"),
])
def test_config_is_validated_once(field, value):
    with pytest.raises(BadInput) as exc:
        StandstillConfig(**{field: value})
    assert exc.value.field == field


def test_prior_sigma_is_required():
    a, t = _good()
    with pytest.raises(TypeError):
        estimate(a, t)
