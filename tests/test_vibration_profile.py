"""Mount vibration profiles (accelcal.sim.sensor.vibration) and their fit to a real drive
(accelcal.real.vibration_fit).

Oracles, each independent of the generator's own numbers: scipy's Welch PSD of what it generates
against the configured PSD; the block average of an input-rate realization (numpy) against the
chain's alias sum at the ODR; the configured band integrals against a trapezoid integration of the
test's own log-log interpolation (Parseval); the speed law against its closed form; the real minute's
second half (not fitted) against the profile fitted on its first half.
"""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from accelcal.core.errors import BadInput
from accelcal.real import vibration_fit as vf
from accelcal.sim import seeds
from accelcal.sim.sensor import chain, spec_file, vibration
from accelcal.sim.sensor import unit as sensor_unit

SEGMENT = Path(__file__).parent / "data/comma2k19/b0c9d2329ad1606b_2018-08-02--08-34-47/40/processed_log"

BANDS = dict(form="bands", band_edges_hz=[1.0, 5.0, 12.0, 30.0, 60.0], psd_x=[0.01, 0.002, 0.005, 0.001],
             psd_y=[0.001, 0.004, 0.0005, 0.003], psd_z=[0.02, 0.01, 0.002, 0.0002], v_ref_mps=15.0,
             speed_exponent=1.5)
LOGLOG = dict(form="loglog", freq_hz=[10.0, 55.0, 180.0, 300.0], psd_x=[2.0, 0.65, 0.025, 0.025],
              psd_y=[1.0, 1.0, 0.1, 0.1], psd_z=[0.5, 0.05, 0.05, 0.01], speed_exponent=1.0)


def _streams(seed):
    return seeds.streams(np.random.default_rng(seed), "noise")


def _welch_band_mean(x, fs, lo, hi):
    f, p = signal.welch(x, fs=fs, nperseg=2048, axis=-1)
    df = f[1] - f[0]
    sel = (f > lo + 2 * df) & (f < hi - 2 * df)          # away from the band's edges (window leakage)
    return p[:, sel].mean(axis=1)


def test_generated_psd_matches_configured_psd():
    """Welch PSD of the generated vibration (m = 1, no averaging: the output PSD is the input PSD)
    equals the configured level in each band within 8 % (n = 2^19: each band mean averages hundreds of
    Welch bins, so its relative standard error is ~1 %)."""
    prof = vibration.from_table(BANDS, "test")
    fs, n = 200.0, 2 ** 19
    x = vibration.generate(prof, None, n, 1, fs, False, _streams(1))
    e = BANDS["band_edges_hz"]
    for b in range(len(e) - 1):
        got = _welch_band_mean(x, fs, e[b], e[b + 1])
        want = np.array([BANDS[f"psd_{a}"][b] for a in "xyz"])
        np.testing.assert_allclose(got, want, rtol=0.08, err_msg=f"band {e[b]}-{e[b + 1]} Hz")
    # outside the profile: nothing (below the first edge and above the last)
    f, p = signal.welch(x, fs=fs, nperseg=2048, axis=-1)
    assert np.all(p[:, (f > 0.2) & (f < 0.6)].mean(axis=1) < 1e-2 * 0.001)   # Hann leakage only
    assert np.all(p[:, f > 70].mean(axis=1) < 1e-2 * 0.0002)


def test_loglog_profile_psd_at_its_breakpoints():
    prof = vibration.from_table(LOGLOG, "test")
    fs, n = 1000.0, 2 ** 19
    x = vibration.generate(prof, None, n, 1, fs, False, _streams(2))
    f, p = signal.welch(x, fs=fs, nperseg=4096, axis=-1)
    for fb, j in ((30.0, None), (100.0, None), (250.0, None)):
        sel = np.abs(f - fb) < 3.0
        # the test's own log-log interpolation of the table (np.interp on logs), not the profile's
        want = [math.exp(np.interp(math.log(fb), np.log(LOGLOG["freq_hz"]), np.log(LOGLOG[f"psd_{a}"])))
                for a in "xyz"]
        np.testing.assert_allclose(p[:, sel].mean(axis=1), want, rtol=0.12, err_msg=f"{fb} Hz")


def test_block_average_at_the_odr_is_the_alias_sum():
    """The chain synthesizes the profile at the ODR with the alias sum of the block-averaged PSD; a
    realization at the input rate, block-averaged by numpy, has the same Welch PSD (8 %)."""
    prof = vibration.from_table(LOGLOG, "test")
    m, fs_in, n = 10, 1000.0, 2 ** 16
    fast = vibration.generate(prof, None, n * m, 1, fs_in, False, _streams(3))
    avg = fast.reshape(3, n, m).mean(axis=2)
    odr = vibration.generate(prof, None, n, m, fs_in, True, _streams(4))
    fa, pa = signal.welch(avg, fs=fs_in / m, nperseg=1024, axis=-1)
    fo, po = signal.welch(odr, fs=fs_in / m, nperseg=1024, axis=-1)
    for lo, hi in ((5, 15), (15, 30), (30, 45)):
        sel = (fa >= lo) & (fa < hi)
        np.testing.assert_allclose(po[:, sel].mean(axis=1), pa[:, sel].mean(axis=1), rtol=0.08, err_msg=f"{lo}-{hi}")


def _trapz_loglog(table, lo, hi):
    f = np.geomspace(max(lo, table["freq_hz"][0]), min(hi, table["freq_hz"][-1]), 200001)
    lf = np.log(f)
    return np.array([np.trapezoid(np.exp(np.interp(lf, np.log(table["freq_hz"]), np.log(table[f"psd_{a}"]))), f)
                     for a in "xyz"])


def test_band_power_is_the_psd_integral():
    """Parseval: the configured band integrals (the profile's closed forms) against the test's own
    integration; and a realization's variance against the total band power."""
    bands = vibration.from_table(BANDS, "test")
    np.testing.assert_allclose(bands.band_power(3.0, 20.0),
                               [0.01 * 2 + 0.002 * 7 + 0.005 * 8, 0.001 * 2 + 0.004 * 7 + 0.0005 * 8,
                                0.02 * 2 + 0.01 * 7 + 0.002 * 8], rtol=1e-12)
    ll = vibration.from_table(LOGLOG, "test")
    for lo, hi in ((10, 55), (20, 250), (0, 1000)):
        np.testing.assert_allclose(ll.band_power(lo, hi), _trapz_loglog(LOGLOG, lo, hi), rtol=1e-6)
    x = vibration.generate(bands, None, 2 ** 19, 1, 200.0, False, _streams(5))
    np.testing.assert_allclose(x.var(axis=1), bands.band_power(0, 100), rtol=0.04)


def test_chassis_profile_is_the_iso_figure_scaled():
    """chassis-ecu: ISO 16750-3 Test IV's table (27.8 m/s^2 RMS, the standard's stated figure) times
    its stated scale; its 10-20 Hz band equals the windshield profile's z there (its anchor)."""
    c = vibration.load("chassis-ecu")
    iso = dict(form="loglog", freq_hz=[10.0, 55.0, 180.0, 300.0, 360.0, 1000.0],
               **{f"psd_{a}": [20.0, 6.5, 0.25, 0.25, 0.14, 0.14] for a in "xyz"})
    assert np.sqrt(_trapz_loglog(iso, 0, 2000)) == pytest.approx([27.8] * 3, abs=0.05)
    scale = c.psd[0, 0] / 20.0
    np.testing.assert_allclose(c.band_power(0, 2000), scale * _trapz_loglog(iso, 0, 2000), rtol=1e-6)
    w = vibration.load("windshield-phone")
    assert c.band_power(10, 20)[2] == pytest.approx(w.band_power(10, 20)[2], rel=1e-3)


def test_speed_law():
    """At a constant speed the RMS goes as (v / v_ref)^(p/2): exactly for one seed (the same
    realization scaled), and within the estimate's spread for independent seeds."""
    prof = vibration.from_table(BANDS, "test")
    n, fs = 2 ** 16, 200.0
    a = vibration.generate(prof, np.full(n, 10.0), n, 1, fs, False, _streams(6))
    b = vibration.generate(prof, np.full(n, 25.0), n, 1, fs, False, _streams(6))
    np.testing.assert_allclose(a.std(axis=1) / b.std(axis=1), (10.0 / 25.0) ** (1.5 / 2), rtol=1e-9)
    c = vibration.generate(prof, np.full(n, 25.0), n, 1, fs, False, _streams(7))
    np.testing.assert_allclose(a.std(axis=1) / c.std(axis=1), (10.0 / 25.0) ** 0.75, rtol=0.03)
    # standing still: no road vibration; reversing: the speed's magnitude
    assert not np.any(vibration.generate(prof, np.zeros(n), n, 1, fs, False, _streams(6)))
    np.testing.assert_array_equal(vibration.generate(prof, np.full(n, -10.0), n, 1, fs, False, _streams(6)), a)


def test_wheel_order_follows_the_distance():
    """A wheel order is a sine in the distance driven: at 20 m/s and C = 2 m, order 1 is a 10 Hz line
    of the configured RMS (its least-squares amplitude, numpy)."""
    t = dict(BANDS, psd_x=[0.0] * 4, psd_y=[0.0] * 4, psd_z=[0.0] * 4, v_ref_mps=20.0, wheel_circumference_m=2.0,
             wheel_orders=[1.0], wheel_order_rms=[[0.1, 0.0, 0.05]])
    prof = vibration.from_table(t, "test")
    fs, n = 200.0, 4000
    x = vibration.generate(prof, np.full(n, 20.0), n, 1, fs, False, _streams(8))
    tt = np.arange(n) / fs
    a = np.stack([np.sin(2 * np.pi * 10 * tt), np.cos(2 * np.pi * 10 * tt)], 1)
    coef, res, *_ = np.linalg.lstsq(a, x.T, rcond=None)
    np.testing.assert_allclose(np.sqrt((coef ** 2).sum(0) / 2), [0.1, 0.0, 0.05], atol=1e-9)


def test_same_seed_same_bytes_and_the_chain_streams():
    """The profile through the chain: same rng state, same bytes; another seed, other bytes; and it
    draws from its own named streams: the white noise of a drive with the profile is the white noise
    without it (the difference of the two outputs is the vibration through the chain alone)."""
    spec = spec_file.load_spec("consumer", {"vibration.enabled": True, "vibration.profile": "windshield-phone",
                                            "vibration.random_g2_hz": 0.0, "vibration.orders": [],
                                            "vibration.order_amp_mg": [], "quantization.enabled": False,
                                            "scale.quadratic_3sigma_pct_fs": 0.0, "scale.cubic_3sigma_pct_fs": 0.0})
    u = sensor_unit.unit_for(spec, 1, 2)
    n, fs = 20000, 1000.0
    f = np.zeros((n, 3))
    f[:, 2] = 9.8
    temp = np.full(n, 25.0)
    v = np.linspace(5.0, 25.0, n)
    a = chain.simulate(u, f, temp, fs, np.random.default_rng(3), speed=v).a_raw
    b = chain.simulate(u, f, temp, fs, np.random.default_rng(3), speed=v).a_raw
    assert a.tobytes() == b.tobytes()
    assert a.tobytes() != chain.simulate(u, f, temp, fs, np.random.default_rng(4), speed=v).a_raw.tobytes()
    off = spec_file.load_spec("consumer", {"vibration.enabled": False, "quantization.enabled": False,
                                           "scale.quadratic_3sigma_pct_fs": 0.0, "scale.cubic_3sigma_pct_fs": 0.0})
    u0 = sensor_unit.unit_for(off, 1, 2)
    c = chain.simulate(u0, f, temp, fs, np.random.default_rng(3), speed=v).a_raw
    vib = vibration.generate(vibration.load("windshield-phone"), v, n // 10, 10, fs, True, _streams(3))
    # the linear chain on the vibration alone: axes, gain, low-pass (the unit's error model is linear here)
    g = ((1 + u.scale)[:, None] * (u.C @ vib))
    want = chain._lowpass_rows(spec, g, fs / 10).T
    np.testing.assert_allclose(a - c, want, atol=1e-9)


def _real_minute():
    """The segment's raw accelerometer in forward-left-up, its CAN and rear wheel speeds on the
    accelerometer's rows (no f_ref: this test reads bands >= 2 Hz, above the motion)."""
    ld = lambda s: (np.load(SEGMENT / s / "t"), np.load(SEGMENT / s / "value"))  # noqa: E731
    ta, a = ld("IMU/accelerometer")
    ts, sp = ld("CAN/speed")
    tw, wh = ld("CAN/wheel_speed")
    keep = (ta >= max(ts[0], tw[0])) & (ta <= min(ts[-1], tw[-1]))
    ta, a = ta[keep], a[keep]
    cols = {"t": ta - ta[0], "a_raw_x": a[:, 0], "a_raw_y": -a[:, 1], "a_raw_z": -a[:, 2],
            "v": np.interp(ta, ts, sp.ravel()), "v_wheel_rl": np.interp(ta, tw, wh[:, 2]),
            "v_wheel_rr": np.interp(ta, tw, wh[:, 3])}

    class D:
        columns = cols
    return D()


def test_fitted_profile_holds_on_the_half_not_fitted():
    """Fitted on t < 30 s of the real minute, the profile's synthetic vibration at the second half's
    speeds has every band from 2 Hz to Nyquist on each axis within 0.5-2x of the real second half's raw
    band RMS (the shipped windshield-phone profile, and a refit here on the raw output)."""
    d = _real_minute()
    fs, t, r, v, s = vf._series(d, 30.0, 1e9)
    edges = list(vf.CHECK_EDGES[1:]) + [fs / 2]
    real = vf.band_rms(r, fs, edges)
    refit = vibration.from_table({k: x for k, x in vf.fit_profile(d, t_max=30.0).items() if k != "fit"}, "refit")
    for prof in (vibration.load("windshield-phone"), refit):
        syn = vibration.generate(prof, v, len(v), 1, fs, False, _streams(11))
        ratio = vf.band_rms(syn, fs, edges) / real
        assert np.all((ratio > 0.5) & (ratio < 2.0)), (prof.name, np.round(ratio, 2))
    # the shipped numbers are the fit's above the motion (f_ref has no content there): within 10 %
    shipped = vibration.load("windshield-phone")
    e = shipped.freq_hz
    for b in range(len(e) - 1):
        if e[b] >= 5.0:
            np.testing.assert_allclose(refit.psd[:, b], shipped.psd[:, b], rtol=0.10, err_msg=f"band {e[b]} Hz")


# -- bad input -------------------------------------------------------------------------------------
def _bad_profile(tmp_path, **kw):
    p = tmp_path / "bad.toml"
    t = dict(BANDS, **kw)
    p.write_text(vf.to_toml(t), encoding="utf-8")
    return p


@pytest.mark.parametrize("kw,key", [
    ({"psd_x": [0.01, -0.002, 0.005, 0.001]}, "psd_x"),
    ({"speed_exponent": -1.0}, "speed_exponent"),
    ({"speed_exponent": 9.0}, "speed_exponent"),
    ({"psd_y": [0.01, 0.002]}, "psd_y"),
    ({"band_edges_hz": [1.0, 5.0, 3.0, 30.0, 60.0]}, "band_edges_hz"),
    ({"v_ref_mps": 0.0}, "v_ref_mps"),
    ({"wheel_orders": [1.0], "wheel_order_rms": [[0.1, 0.1]]}, "wheel_order_rms"),
    ({"form": "octaves"}, "form"),
])
def test_bad_profile_names_the_file_and_key(tmp_path, kw, key):
    p = _bad_profile(tmp_path, **kw)
    with pytest.raises(BadInput) as exc:
        spec_file.load_spec("consumer", {"vibration.profile": str(p)})
    assert str(p) in str(exc.value) and f"'{key}'" in str(exc.value)


def test_unknown_profile_name():
    with pytest.raises(BadInput) as exc:
        spec_file.load_spec("consumer", {"vibration.profile": "windshield-fone"})
    msg = str(exc.value)
    assert "vibration.profile" in msg and "consumer.toml" in msg and "windshield-phone" in msg


@pytest.mark.parametrize("value", ["windshield-fone", "/nonexistent/x.toml"])
def test_cli_bad_profile_exits_2_with_one_line(tmp_path, value):
    out = tmp_path / "d.parquet"
    r = subprocess.run([sys.executable, "-m", "accelcal.cli", "drive", "--scenario", "highway", "--duration", "5",
                        "--sensor", "consumer", "--set", f"vibration.profile={value}", "--out", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "vibration.profile" in r.stderr
    assert not out.exists()


def test_bad_speed_exponent_cli(tmp_path):
    p = _bad_profile(tmp_path, speed_exponent=-2.0)
    r = subprocess.run([sys.executable, "-m", "accelcal.cli", "sensors", "--show", "consumer",
                        "--set", f"vibration.profile={p}"], capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert str(p) in r.stderr and "speed_exponent" in r.stderr


def test_a_profile_stands_in_for_the_flat_band_and_the_engine_orders():
    """With a named profile the preset's generic flat band and engine orders add nothing: the consumer unit
    with them at their preset levels and at zero gives the same raw output, and the unit's record (which
    still draws them) is the same."""
    from accelcal.sim.pipeline import generate_drive

    on = {"vibration.enabled": True, "vibration.profile": "windshield-phone"}
    zero = {**on, "vibration.random_g2_hz": [0.0, 0.0, 0.0], "vibration.order_amp_mg": [[0.0, 0.0, 0.0]] * 2}
    kw = dict(sensor="consumer", duration=8.0, seed=0)
    a, b = generate_drive("brake", sensor_overrides=on, **kw), generate_drive("brake", sensor_overrides=zero, **kw)
    np.testing.assert_array_equal(a.stack("a_raw"), b.stack("a_raw"))
    flat = generate_drive("brake", sensor_overrides={"vibration.enabled": True}, **kw)
    assert np.abs(flat.stack("a_raw") - a.stack("a_raw")).max() > 1e-3   # the flat band alone is another input
