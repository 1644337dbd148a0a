"""The sensor error terms beyond a linear map (issue 24): thermal hysteresis, vibration
rectification, g^2 cross-coupling and micro-nonlinearity. Each has a closed form that fails when the
term is dropped or its sign flipped, the oracle inverse undoing it, its own draw stream, and bad
values refused at the boundary."""
from __future__ import annotations

import math
import numpy as np
import pytest

from accelcal.cli import main
from accelcal.sim.sensor import chain
from accelcal.sim.sensor.spec import G0
from accelcal.sim.sensor.spec_file import load_spec
from accelcal.sim.sensor.thermal import hysteresis_branch
from accelcal.sim.sensor.unit import MICRO_FEATURES, SensorUnit, draw_unit, unit_for

#: only the deterministic terms under test: no bias, scale error, misalignment, noise, filter or register
BARE = {"bias.enabled": False, "misalignment.enabled": False, "noise.enabled": False,
        "flicker.enabled": False, "random_walk.enabled": False, "quantization.enabled": False,
        "scale.error_3sigma_ppm": [0.0, 0.0, 0.0], "scale.quadratic_3sigma_pct_fs": [0.0, 0.0, 0.0],
        "scale.cubic_3sigma_pct_fs": [0.0, 0.0, 0.0], "temperature.bias_3sigma_mg_per_k": [0.0, 0.0, 0.0],
        "temperature.scale_3sigma_ppm_per_k": [0.0, 0.0, 0.0], "filter.enabled": False}
MG = G0 * 1e-3


def _unit(**over):
    return unit_for(load_spec("consumer", {**BARE, **over}), 1, 0)


# -- thermal hysteresis -------------------------------------------------------------------------
def _play(temp, width):
    """An independent statement of the play operator: the branch is where T sits inside a window
    of half-width r dragged along by T (Krasnosel'skii & Pokrovskii 1989, sec. 2.2)."""
    r, lo = width / 2, temp[0] - width / 2
    out = []
    for t in temp:
        lo = min(max(lo, t - width), t)          # the window [lo, lo + width] must contain t
        out.append((t - (lo + r)) / r)
    return np.array(out)


def test_play_operator_closed_form():
    temp = np.concatenate([np.linspace(20, 40, 201), np.linspace(40, 20, 201)[1:], np.linspace(20, 30, 101)[1:]])
    b = hysteresis_branch(temp, 5.0)
    np.testing.assert_allclose(b, _play(temp, 5.0), atol=1e-12)
    # warming from rest: (T - 20) / 2.5 until T = 22.5, then +1; after the reversal -1 from T = 35 on
    np.testing.assert_allclose(b[:26], (temp[:26] - 20) / 2.5, atol=1e-12)
    np.testing.assert_allclose(b[26:201], 1.0, atol=1e-12)
    np.testing.assert_allclose(b[251:401], -1.0, atol=1e-12)
    assert b[0] == 0.0


def test_hysteresis_loop_height_on_the_output():
    h = [0.8, -0.5, 1.2]                         # mg
    unit = _unit(**{"temperature.hysteresis_mg": h, "temperature.hysteresis_width_k": 4.0})
    n = 4000                                      # 1 kHz input, 100 Hz out: 400 samples, 20 -> 45 -> 20 degC
    temp = np.concatenate([np.linspace(20, 45, n // 2), np.linspace(45, 20, n // 2)])
    f = np.zeros((n, 3)) + [0.0, 0.0, G0]
    out = chain.simulate(unit, f, temp, 1000.0, np.random.default_rng(0))
    t = out.temp
    up = np.flatnonzero((np.arange(len(t)) < len(t) // 2) & (np.abs(t - 32.5) < 0.07))[0]
    down = np.flatnonzero((np.arange(len(t)) >= len(t) // 2) & (np.abs(t - 32.5) < 0.07))[0]
    gap = (out.a_raw[up] - out.a_raw[down]) / MG
    np.testing.assert_allclose(gap, h, atol=1e-9)        # warming minus cooling branch = the loop height
    # and the oracle takes it out again
    f_hat = chain.oracle_correct(unit, out.a_raw, out.temp)
    np.testing.assert_allclose(f_hat, out.f_band, atol=1e-12)


# -- vibration rectification --------------------------------------------------------------------
def test_rectification_shift_is_vre_times_vibration_power():
    vre = [200.0, -100.0, 50.0]                   # ug/g^2
    unit = _unit(**{"rectification.vre_ug_per_g2": vre, "filter.enabled": True})
    n, fs = 20000, 1000.0
    t = np.arange(n) / fs
    amp = np.array([2.0, 1.0, 0.5]) * G0          # a 100 Hz sine: one period per 10-sample block,
    f = np.zeros((n, 3)) + [0.0, 0.0, G0]         # so the block average of the sine itself is 0
    f += amp * np.sin(2 * np.pi * 100.0 * t)[:, None]
    out = chain.simulate(unit, f, np.full(n, 25.0), fs, np.random.default_rng(0))
    shift = (out.a_raw[200:] - out.f_band[200:]).mean(axis=0)
    want = np.asarray(vre) * 1e-6 * G0 * (amp / G0) ** 2 / 2          # VRE * A^2/2 (g^2) in m/s^2
    np.testing.assert_allclose(shift, want, rtol=0.02)                 # the band-pass passes 100 Hz at ~1
    assert np.abs(want).max() > 1e-3
    rec = out.rectification
    np.testing.assert_allclose(rec["truth_g2"], (amp / G0) ** 2 / 2, rtol=0.02)
    assert rec["model_g2"] == [0.0, 0.0, 0.0]


def test_rectification_of_the_vibration_model_is_its_in_band_power():
    vre = [300.0, 300.0, 300.0]
    over = {"rectification.vre_ug_per_g2": vre, "vibration.enabled": True, "vibration.random_g2_hz": [0.0, 0.0, 0.0],
            "vibration.engine_rpm": 3000.0, "vibration.orders": [2.0, 8.0], "vibration.order_amp_mg": [[100.0, 0, 0],
                                                                                                      [0, 200.0, 0]],
            "rectification.band_hz": [5.0, 300.0]}
    unit = _unit(**over)
    n = 10000
    out = chain.simulate(unit, np.zeros((n, 3)) + [0, 0, G0], np.full(n, 25.0), 1000.0, np.random.default_rng(0))
    # 2nd order at 100 Hz (in band), 8th at 400 Hz (above the band): only the first rectifies
    np.testing.assert_allclose(out.rectification["model_g2"], [0.1 ** 2 / 2, 0.0, 0.0], rtol=1e-12)
    plain = chain.simulate(_unit(**{**over, "rectification.vre_ug_per_g2": [0, 0, 0]}), np.zeros((n, 3)) + [0, 0, G0],
                           np.full(n, 25.0), 1000.0, np.random.default_rng(0))
    np.testing.assert_allclose((out.a_raw - plain.a_raw).mean(axis=0)[0], 300e-6 * G0 * 0.1 ** 2 / 2, rtol=1e-9)


# -- g^2 cross-coupling and micro-nonlinearity --------------------------------------------------
def test_cross_coupling_closed_form_and_inverse():
    kip, kio = [50.0, -80.0, 120.0], [-30.0, 60.0, 90.0]      # ug/g^2
    plain = _unit()
    unit = _unit(**{"scale.cross_ip_ug_per_g2": kip, "scale.cross_io_ug_per_g2": kio})
    rng = np.random.default_rng(2)
    u = rng.normal(size=(3, 500)) * 8.0
    dT = np.zeros(500)
    diff = chain._forward(unit, u, dT) - chain._forward(plain, u, dT)
    k = 1e-6 / G0
    want = np.stack([(kip[i] * u[(i + 1) % 3] + kio[i] * u[(i + 2) % 3]) * k * u[i] for i in range(3)])
    np.testing.assert_allclose(diff, want, rtol=1e-9, atol=1e-13)
    assert np.abs(want).max() > 1e-4
    y = chain._forward(unit, u, dT).T
    np.testing.assert_allclose(chain.oracle_correct(unit, y, dT + 25.0), u.T, atol=1e-10)


def _rff(amp, w, p, u):
    return amp * math.sqrt(2.0 / len(w)) * np.cos(np.outer(u, w) + p).sum(axis=1)


def test_micro_nonlinearity_closed_form_and_inverse():
    unit = _unit(**{"scale.micro_rms_ug": [300.0, 200.0, 100.0], "scale.micro_length_g": 0.3})
    plain = _unit()
    assert unit.micro_freq.shape == (3, MICRO_FEATURES)
    u = np.linspace(-20, 20, 801)[None, :].repeat(3, axis=0)
    diff = chain._forward(unit, u, np.zeros(801)) - chain._forward(plain, u, np.zeros(801))
    for i in range(3):
        np.testing.assert_allclose(diff[i], _rff(unit.micro_amp[i], unit.micro_freq[i], unit.micro_phase[i], u[i]),
                                   rtol=1e-9, atol=1e-15)
    y = chain._forward(unit, u, np.zeros(801)).T
    np.testing.assert_allclose(chain.oracle_correct(unit, y, np.full(801, 25.0)), u.T, atol=1e-10)


def test_micro_nonlinearity_has_the_kernel_it_claims():
    """Over units, E[d(u) d(u')] = sigma^2 exp(-(u-u')^2 / (2 l^2)): the variance and the correlation
    at one correlation length (exp(-1/2) = 0.607) from 600 units."""
    spec = load_spec("consumer", {**BARE, "scale.micro_rms_ug": [100.0, 100.0, 100.0], "scale.micro_length_g": 0.5})
    ell = 0.5 * G0
    u = np.array([1.0, 1.0 + ell])
    vals = np.array([_rff(x.micro_amp[0], x.micro_freq[0], x.micro_phase[0], u)
                     for x in (draw_unit(spec, np.random.default_rng(s)) for s in range(600))])
    sig = 100e-6 * G0
    assert abs(vals[:, 0].var() / sig ** 2 - 1) < 0.15
    assert abs(np.corrcoef(vals.T)[0, 1] - math.exp(-0.5)) < 0.1


# -- compatibility, streams, bad input ----------------------------------------------------------
def test_new_terms_draw_from_their_own_streams_and_old_meta_reads_as_zero():
    spec = load_spec("consumer")
    a = unit_for(spec, 3, 5)
    b = unit_for(load_spec("consumer", {"temperature.hysteresis_3sigma_mg": 1.0, "rectification.vre_3sigma_ug_per_g2": 100.0,
                                        "scale.cross_ip_3sigma_ug_per_g2": 50.0, "scale.micro_rms_ug": 20.0}), 3, 5)
    for k in ("bias", "turn_on", "scale", "k2", "k3", "cross", "tc_bias", "tc_scale", "tc_bias2", "mounting_rad"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)
    assert b.hyst.any() and b.vre.any() and b.k_ip.any() and b.micro_amp.any()
    d = b.to_dict()
    for k in ("hyst", "vre", "k_ip", "k_io", "micro_amp", "micro_freq", "micro_phase"):
        del d["realized"][k]
    old = SensorUnit.from_dict(d)
    assert not old.hyst.any() and not old.vre.any() and not old.micro_amp.any()
    np.testing.assert_array_equal(SensorUnit.from_dict(b.to_dict()).micro_freq, b.micro_freq)


@pytest.mark.parametrize("key,value,needle", [
    ("temperature.hysteresis_width_k", "-1.0", "temperature.hysteresis_width_k"),
    ("output.range_g", "0", "output.range_g"),
    ("sigma_convention", '"2sigma"', "sigma_convention"),
    ("scale.micro_length_g", "0", "scale.micro_length_g"),
    ("rectification.vre_3sigma_ug_per_g2", "-5", "rectification.vre_3sigma_ug_per_g2"),
])
def test_bad_values_exit_2_naming_file_and_key(key, value, needle, capsys):
    assert main(["sensors", "--show", "consumer", "--set", f"{key}={value}"]) == 2
    err = capsys.readouterr()[1]
    lines = [x for x in err.strip().splitlines() if x]
    assert len(lines) == 1 and needle in lines[0] and "consumer.toml" in lines[0], err


def test_sensors_shows_the_new_keys_in_si_and_lists_the_new_presets(capsys):
    import json
    over = ["--set", "rectification.vre_ug_per_g2=100", "--set", "temperature.hysteresis_mg=2",
            "--set", "scale.cross_ip_ug_per_g2=50", "--set", "temperature.bias2_mg_per_k2=0.01"]
    assert main(["sensors", "--show", "adxl355", "--si", "--json", *over]) == 0
    si = json.loads(capsys.readouterr()[0])["si"]
    np.testing.assert_allclose(si["rectification"]["vre"]["value"], 100e-6 / G0, rtol=1e-9)
    assert si["rectification"]["vre"]["unit"] == "1/(m/s^2)"
    np.testing.assert_allclose(si["temperature"]["hysteresis"]["value"], 2e-3 * G0, rtol=1e-9)
    np.testing.assert_allclose(si["scale"]["cross_ip"]["value"], 50e-6 / G0, rtol=1e-9)
    np.testing.assert_allclose(si["temperature"]["bias2"]["value"], 1e-5 * G0, rtol=1e-9)
    assert si["temperature"]["hysteresis_width_k"]["unit"] == "K"
    assert main(["sensors", "--json"]) == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr()[0])["presets"]}
    assert {"adxl355", "iim42652"} <= set(rows)
    assert all(r["datasheet"] for n, r in rows.items() if n != "ideal")
    assert load_spec("adxl355").output.range_g == 2.048 and load_spec("iim42652").output.range_g == 4.0
