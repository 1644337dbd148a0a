"""The road (accelcal.sim.path.road): grade/bank profiles, ISO 8608 roughness, the analytic quarter car."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import integrate, signal

from accelcal.sim.path import road
from accelcal.sim.path.road import ISO8608, N_MAX, N_MIN, RoadSpec, realise, road_rng

GRADE = ((10.0, 0.02), (60.0, 0.05), (100.0, 0.05), (180.0, -0.03), (200.0, 0.01))
BANK = ((0.0, 0.0), (40.0, 4.0), (90.0, -2.5))
#: One FFT period of the roughness grid (65536 samples of 0.02 m): the whole realisation.
PERIOD_M = 65535 * 0.02
#: A passenger-car quarter (Gillespie ch. 5 / Wong ch. 7 magnitudes): body 1.2 Hz, wheel hop ~11 Hz.
QC = dict(m_s=400.0, m_u=45.0, k_s=22000.0, c_s=1800.0, k_t=190000.0, c_t=60.0)


def profile(**kw):
    spec = RoadSpec(**{"grade": GRADE, "bank": BANK, **kw})
    return realise(spec, 0.0, 300.0, road_rng("test", 0))


# -- grade and bank tables ----------------------------------------------------------
@pytest.mark.parametrize("which", ["grade", "bank"])
def test_profile_is_c2_at_table_rows_and_derivatives_are_consistent(which):
    p = profile()
    f, d1, d2 = getattr(p, which), getattr(p, which + "_d1"), getattr(p, which + "_d2")
    rows = GRADE if which == "grade" else BANK
    eps = 1e-7
    for s_i, _ in rows:
        for fn in (f, d1, d2):
            left, right = fn(np.array([s_i - eps])), fn(np.array([s_i + eps]))
            # a kink (C1 break) in d2 would jump by O(dv / L^2) ~ 1e-4 here; continuity leaves O(eps)
            assert abs(left - right)[0] < 1e-9, (which, s_i, fn.__name__)
        assert abs(d1(np.array([s_i]))[0]) < 1e-12 and abs(d2(np.array([s_i]))[0]) < 1e-12
    s = np.linspace(-20.0, 260.0, 280001)
    h = s[1] - s[0]
    assert np.allclose(np.gradient(f(s), h), d1(s), atol=1e-7)
    assert np.allclose(np.gradient(d1(s), h), d2(s), atol=1e-6)


def test_profile_interpolates_without_overshoot_and_holds_outside():
    p = profile()
    for (s0, g0), (s1, g1) in zip(GRADE, GRADE[1:]):
        g = p.grade(np.linspace(s0, s1, 1001))
        assert g.min() >= min(g0, g1) - 1e-15 and g.max() <= max(g0, g1) + 1e-15
        assert np.all(np.diff(g) * np.sign(g1 - g0) >= -1e-15)   # monotone between rows
    assert np.all(p.grade(np.array([-50.0, 0.0, 10.0])) == GRADE[0][1])
    assert np.all(p.grade(np.array([200.0, 500.0])) == GRADE[-1][1])
    assert p.grade(np.array([35.0]))[0] == pytest.approx(0.035)   # S(1/2) = 1/2
    # bank is in radians, sign as given (positive: rises to the left)
    assert p.bank(np.array([40.0]))[0] == pytest.approx(math.radians(4.0))
    assert p.bank(np.array([400.0]))[0] == pytest.approx(math.radians(-2.5))


def test_elevation_is_the_integral_of_the_grade():
    p = profile()
    s = np.linspace(-30.0, 260.0, 290001)
    num = integrate.cumulative_trapezoid(p.grade(s), s, initial=0.0)
    num -= num[np.searchsorted(s, 0.0)]
    assert abs(p.elevation(np.array([0.0]))[0]) == 0.0
    assert np.max(np.abs(p.elevation(s) - num)) < 1e-8
    # before s = 0 the first grade continues; after the last row the last grade
    assert p.elevation(np.array([-10.0]))[0] == pytest.approx(-10.0 * GRADE[0][1], abs=1e-15)
    assert np.diff(p.elevation(np.array([300.0, 310.0])))[0] == pytest.approx(10 * GRADE[-1][1])


def test_empty_and_one_row_tables():
    flat = realise(RoadSpec(), 0.0, 100.0, road_rng("x", 0))
    s = np.linspace(-5, 105, 50)
    for fn in (flat.grade, flat.grade_d1, flat.elevation, flat.bank, flat.bank_d2):
        assert np.all(fn(s) == 0.0)
    assert np.all(flat.rough(s, "left") == 0.0) and np.all(flat.rough_slope(s, "right") == 0.0)
    const = realise(RoadSpec(grade=((50.0, 0.05),)), 0.0, 100.0, road_rng("x", 0))
    assert np.all(const.grade(s) == 0.05) and np.all(const.grade_d1(s) == 0.0)
    assert np.allclose(const.elevation(s), 0.05 * s)


def test_spec_round_trip_and_flatness():
    spec = RoadSpec(grade=GRADE, bank=BANK, roughness="C", waviness=2.5)
    assert RoadSpec.from_dict(json.loads(json.dumps(spec.to_dict()))) == spec
    assert RoadSpec().is_flat and RoadSpec(grade=((0.0, 0.0),)).is_flat and RoadSpec(gd_n0=0.0).is_flat
    assert not RoadSpec(roughness="A").is_flat and not RoadSpec(bank=((5.0, 1.0),)).is_flat
    assert RoadSpec(roughness="E", gd_n0=1e-6).gd == 1e-6          # explicit Gd(n0) overrides the class
    assert RoadSpec(roughness="B").gd == 64e-6


# -- roughness --------------------------------------------------------------------
def test_iso8608_classes_are_the_standard_geometric_means():
    assert ISO8608 == {"A": 16e-6, "B": 64e-6, "C": 256e-6, "D": 1024e-6, "E": 4096e-6}
    assert road.iso8608_psd(0.1, 256e-6) == pytest.approx(256e-6)
    assert road.iso8608_psd(1.0, 256e-6) == pytest.approx(256e-6 / 100)   # n^-2
    # the closed-form band integral against quadrature of the PSD itself
    for w in (1.0, 2.0, 2.5):
        quad = integrate.quad(lambda n: float(road.iso8608_psd(n, 256e-6, w)), N_MIN, N_MAX, limit=200)[0]
        assert road.band_variance(256e-6, w) == pytest.approx(quad, rel=1e-8)


@pytest.mark.parametrize("length", [PERIOD_M, 3000.0])
def test_roughness_variance_is_the_psd_integral(length):
    p = realise(RoadSpec(roughness="C"), 0.0, length, road_rng("variance", 1))
    target = road.band_variance(ISO8608["C"])
    for side in ("left", "right"):
        z = p.rough(p.grid, side)
        assert abs(z.mean()) < 0.05 * z.std()
        assert np.var(z) == pytest.approx(target, rel=0.01), side
    st = p.stats()
    assert st["rms_left"] == pytest.approx(math.sqrt(target), rel=0.02)


def test_roughness_welch_psd_matches_iso8608_in_the_band():
    p = realise(RoadSpec(roughness="D"), 0.0, 4 * PERIOD_M, road_rng("welch", 0))
    z = p.rough(p.grid, "left")
    n, pxx = signal.welch(z, fs=1.0 / p.ds, nperseg=1 << 15, detrend=False)
    sel = (n > 3 * N_MIN) & (n < 0.9 * N_MAX)
    ratio = pxx[sel] / road.iso8608_psd(n[sel], ISO8608["D"])
    assert np.median(ratio) == pytest.approx(1.0, abs=0.05)
    # in octaves across the band the spectrum follows n^-2 (not just on average)
    edges = np.geomspace(3 * N_MIN, 0.9 * N_MAX, 7)
    for lo, hi in zip(edges, edges[1:]):
        m = (n[sel] >= lo) & (n[sel] < hi)
        assert np.mean(ratio[m]) == pytest.approx(1.0, abs=0.2), (lo, hi)
    # nothing outside the band
    out = n > 1.2 * N_MAX
    assert np.max(pxx[out] / road.iso8608_psd(n[out], ISO8608["D"])) < 0.02


def test_rms_orders_the_classes_by_a_factor_two():
    rms = [realise(RoadSpec(roughness=c), 0.0, PERIOD_M, road_rng("order", 0)).stats()["rms_left"] for c in "ABCDE"]
    assert rms == sorted(rms)
    assert np.allclose(np.array(rms[1:]) / rms[:-1], 2.0, rtol=1e-6)   # Gd x 4 -> rms x 2


def test_same_rng_same_bytes_and_seeds_differ():
    spec = RoadSpec(roughness="B")
    a = realise(spec, 0.0, PERIOD_M, road_rng("highway", 3))
    b = realise(spec, 0.0, PERIOD_M, road_rng("highway", 3))
    c = realise(spec, 0.0, PERIOD_M, road_rng("highway", 4))
    d = realise(spec, 0.0, PERIOD_M, road_rng("country-road", 3))
    s = a.grid
    assert a.rough(s, "left").tobytes() == b.rough(s, "left").tobytes()
    assert a.rough(s, "right").tobytes() == b.rough(s, "right").tobytes()
    assert a.rough(s, "left").tobytes() != c.rough(s, "left").tobytes()
    assert a.rough(s, "left").tobytes() != d.rough(s, "left").tobytes()
    # the two wheel tracks are independent draws
    assert abs(np.corrcoef(a.rough(s, "left"), a.rough(s, "right"))[0, 1]) < 0.15
    assert a.rough(s, "left").tobytes() != a.rough(s, "right").tobytes()


def test_rough_interpolates_the_grid_and_slope_is_its_gradient():
    p = realise(RoadSpec(roughness="C"), 10.0, 60.0, road_rng("interp", 0))
    g = p.grid
    assert g[0] == 10.0 and g[-1] == pytest.approx(60.0)
    mid = 0.5 * (g[1:] + g[:-1])
    z = p.rough(g, "left")
    assert np.allclose(p.rough(mid, "left"), 0.5 * (z[1:] + z[:-1]))
    assert np.allclose(p.rough_slope(g, "left"), np.gradient(z, p.ds))
    with pytest.raises(ValueError):
        p.rough(g, "middle")
    json.dumps(p.stats(), allow_nan=False)


# -- quarter car ---------------------------------------------------------------------
def test_quarter_car_closed_form_limits():
    H = road.quarter_car_h
    assert H(np.array([0.0]), **QC)[0] == 0.0                                   # acceleration: H(0) = 0
    f = np.array([1e-3])
    # quasi-static: the body follows the road (displacement transmissibility 1)
    assert H(f, **QC)[0] / (2j * np.pi * f[0]) ** 2 == pytest.approx(1.0, rel=1e-4)
    # high frequency, no tyre damping: B D / (A C) -> c_s p k_t / (m_s m_u p^4), so H -> c_s k_t / (m_s m_u p)
    qc = {**QC, "c_t": 0.0}
    f = np.array([1e4])
    p = 2j * np.pi * f[0]
    assert H(f, **qc)[0] == pytest.approx(qc["c_s"] * qc["k_t"] / (qc["m_s"] * qc["m_u"] * p), rel=1e-3)
    # rms scales with sqrt(Gd(n0))
    a1 = road.quarter_car_accel_rms(**QC, gd_n0=64e-6, speed=20.0)
    a4 = road.quarter_car_accel_rms(**QC, gd_n0=256e-6, speed=20.0)
    assert a4 / a1 == pytest.approx(2.0, rel=1e-12)
    assert road.quarter_car_accel_rms(**QC, gd_n0=0.0, speed=20.0) == 0.0


@pytest.mark.parametrize("speed, c_t", [(20.0, 60.0), (12.0, 0.0)])
def test_quarter_car_rms_matches_a_time_domain_simulation(speed, c_t):
    """Oracle: the same 2-dof ODE integrated by scipy.signal.lsim over a realised class C road."""
    qc = {**QC, "c_t": c_t}
    m_s, m_u, k_s, c_s, k_t = qc["m_s"], qc["m_u"], qc["k_s"], qc["c_s"], qc["k_t"]
    p = realise(RoadSpec(roughness="C"), 0.0, PERIOD_M, road_rng("quarter", 0))
    s = p.grid
    t = s / speed
    u = np.column_stack([p.rough(s, "left"), speed * p.rough_slope(s, "left")])   # z_r, dz_r/dt
    # x = [z_s, z_s', z_u, z_u']
    A = np.array([[0, 1, 0, 0],
                  [-k_s / m_s, -c_s / m_s, k_s / m_s, c_s / m_s],
                  [0, 0, 0, 1],
                  [k_s / m_u, c_s / m_u, -(k_s + k_t) / m_u, -(c_s + c_t) / m_u]])
    B = np.array([[0, 0], [0, 0], [0, 0], [k_t / m_u, c_t / m_u]])
    C = A[1:2]
    D = np.zeros((1, 2))
    _, y, _ = signal.lsim((A, B, C, D), u, t)
    keep = t > 5.0                       # past the start transient (body time constant ~ 0.5 s)
    sim = float(np.sqrt(np.mean(y[keep] ** 2)))
    ana = road.quarter_car_accel_rms(**qc, gd_n0=ISO8608["C"], speed=speed)
    assert sim == pytest.approx(ana, rel=0.05)
    f, psd = road.quarter_car_response(**qc, gd_n0=ISO8608["C"], speed=speed)
    assert f[0] == pytest.approx(speed * N_MIN) and f[-1] == pytest.approx(speed * N_MAX)
    assert np.all(psd >= 0)
