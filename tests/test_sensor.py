"""The MEMS accelerometer model: spec loading/validation, per-unit draws, closed forms of every
deterministic term, noise statistics, determinism and the oracle inverse."""
from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from scipy import signal

from accelcal.cli import main
from accelcal.core.errors import BadInput
from accelcal.core import resources
from accelcal.sim.sensor import noise
from accelcal.sim.sensor import chain as sensor
from accelcal.sim.sensor import spec as sensor_spec
from accelcal.sim.sensor import spec_file
from accelcal.sim.sensor import unit as sensor_unit
from accelcal.sim.sensor import thermal

G = sensor_spec.G0
FS_IN = 1000.0
ALL_OFF = {f"{s}.enabled": False for s in ("bias", "scale", "misalignment", "noise", "gauss_markov", "flicker",
                                           "random_walk", "temperature", "vibration", "quantization", "filter")}


def ideal(**overrides) -> sensor_spec.SensorSpec:
    """The ideal preset (everything off) with some terms switched on."""
    return spec_file.load_spec("ideal", {**ALL_OFF, **overrides})


def run(spec, f, temp=None, seed=0, unit_seed=1, fs_in=FS_IN):
    unit = sensor_unit.draw_unit(spec, np.random.default_rng(unit_seed))
    temp = np.full(len(f), 25.0) if temp is None else temp
    return unit, sensor.simulate(unit, f, temp, fs_in, np.random.default_rng(seed))


def static(n=2000, g=(0.0, 0.0, G)):
    return np.tile(np.asarray(g, dtype=float), (n, 1))


# -- presets & specs -----------------------------------------------------------------------------
def test_presets_listed_and_loadable():
    names = [p["name"] for p in spec_file.list_presets()]
    assert {"ideal", "consumer", "automotive", "tactical", "paper"} <= set(names)
    for name in names:
        spec = spec_file.load_spec(name)
        assert spec.name == name and spec.description
        # to_dict is load-able again and yields the same spec
        again = spec_file.build_spec(spec.to_dict(), "roundtrip")
        assert dataclasses.replace(again, source=spec.source) == spec


def test_override_and_unit_string_conversion():
    spec = spec_file.load_spec("consumer", {"noise.density_ug": 300.0, "output.range_g": "39.2266 m/s^2"})
    assert spec.noise.density_ug == (300.0, 300.0, 300.0)
    assert spec.output.range_g == pytest.approx(4.0)
    spec = spec_file.load_spec("consumer", {"noise.density_ug": "0.001 m/s^2/rtHz"})
    assert spec.noise.density_ug[0] == pytest.approx(1e-3 / (G * 1e-6))


BAD = [
    ({"noise.density_ug": -1.0}, "noise.density_ug"),
    ({"noise.density_ug": float("nan")}, "noise.density_ug"),
    ({"bias.offset_mg": [1.0, float("inf"), 0.0]}, "bias.offset_mg"),
    ({"misalignment.matrix": [[1, 0, 0], [0, 1, 0], [1, 0, 0]]}, "misalignment.matrix"),
    ({"noise.density_uq": 3.0}, "noise.density_uq"),
    ({"noize.density_ug": 3.0}, "noize"),
    ({"noise.density_ug": "110 ug/rtHzz"}, "noise.density_ug"),
    ({"noise.convention": "single"}, "noise.convention"),
    ({"filter.bandwidth_hz": 60.0}, "filter.bandwidth_hz"),
    ({"filter.order": 0}, "filter.order"),
    ({"flicker.tau_max_s": 0.1}, "flicker.tau_max_s"),
    ({"scale.error_ppm": [1.0, 2.0]}, "scale.error_ppm"),
    ({"vibration.orders": [2.0]}, "vibration.order_amp_mg"),
    ({"bias.enabled": "yes"}, "bias.enabled"),
]


@pytest.mark.parametrize("override,key", BAD)
def test_bad_spec_names_the_key(override, key):
    with pytest.raises(BadInput) as exc:
        spec_file.load_spec("consumer", override)
    assert key in str(exc.value)


def test_bad_toml_file_unknown_key_and_exit_2(tmp_path, capsys):
    src = resources.data_dir("sensor").joinpath("consumer.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(src.replace("density_ug = [110.0, 110.0, 110.0]", "density_ugg = [110.0, 110.0, 110.0]"))
    with pytest.raises(BadInput, match="noise.density_ugg"):
        spec_file.load_spec(str(bad))
    assert main(["sensors", "--show", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "noise.density_ugg" in err and "density_ug" in err and "Traceback" not in err
    bad.write_text(src.replace("density_ug = [110.0, 110.0, 110.0]", "density_ug = [-110.0, 110.0, 110.0]"))
    assert main(["allan", "--sensor", str(bad), "--hours", "0.01"]) == 2
    assert "noise.density_ug" in capsys.readouterr().err
    bad.write_text("name = 'x'\n[noise\n")
    assert main(["sensors", "--show", str(bad)]) == 2


def test_odr_above_input_rate_is_bad_input(capsys):
    spec = spec_file.load_spec("consumer")
    unit = sensor_unit.draw_unit(spec, np.random.default_rng(0))
    with pytest.raises(BadInput, match="output.odr_hz"):
        sensor.simulate(unit, static(100), np.full(100, 25.0), 50.0, np.random.default_rng(0))
    with pytest.raises(BadInput, match="output.odr_hz"):  # non-integer ratio
        sensor.simulate(unit, static(100), np.full(100, 25.0), 250.0, np.random.default_rng(0))
    assert main(["allan", "--sensor", "consumer", "--set", "output.odr_hz=2000", "--set",
                 "filter.bandwidth_hz=400", "--input-hz", "1000", "--hours", "0.01"]) == 2
    assert "output.odr_hz" in capsys.readouterr().err
    assert main(["sensors", "--show", "consumer", "--set", "filter.bandwidth_hz=80"]) == 2
    err = capsys.readouterr().err
    assert "filter.bandwidth_hz" in err and "override" in err


def test_cli_sensors_list_and_show(capsys):
    assert main(["sensors", "--json"]) == 0
    names = {p["name"] for p in json.loads(capsys.readouterr().out)["presets"]}
    assert {"ideal", "consumer", "automotive", "tactical", "paper"} <= names
    assert main(["sensors", "--show", "automotive", "--json"]) == 0
    shown = json.loads(capsys.readouterr().out)
    assert shown["spec"]["noise"]["density_ug"] == [80.0, 80.0, 80.0]
    assert shown["spec"] == spec_file.load_spec("automotive").to_dict()
    assert main(["sensors", "--show", "nonexistent"]) == 2


# -- interface, determinism ----------------------------------------------------------------------
def test_output_shapes_and_instants():
    spec = spec_file.load_spec("automotive")
    temp = np.linspace(20, 30, 10_005)
    unit, out = run(spec, static(10_005), temp)
    assert out.fs_out == 100.0 and out.a_raw.shape == (1000, 3) and out.idx.shape == (1000,)
    assert np.array_equal(out.idx, np.arange(1000) * 10 + 9)
    assert np.array_equal(out.temp, temp[out.idx])


def test_same_seed_bit_identical_different_seed_differs():
    spec = spec_file.load_spec("consumer", {"vibration.enabled": True})
    f = static(20_000)
    u1, o1 = run(spec, f, seed=3, unit_seed=7)
    u2, o2 = run(spec, f, seed=3, unit_seed=7)
    assert o1.a_raw.tobytes() == o2.a_raw.tobytes()
    assert json.dumps(u1.to_dict()) == json.dumps(u2.to_dict())
    u3 = sensor_unit.draw_unit(spec, np.random.default_rng(8))
    assert not np.allclose(u3.bias, u1.bias) and not np.allclose(u3.scale, u1.scale)
    assert not np.allclose(u3.C, u1.C)
    _, o4 = run(spec, f, seed=4, unit_seed=7)
    assert not np.allclose(o4.a_raw, o1.a_raw)


def test_unit_dict_roundtrip_reproduces_output():
    spec = spec_file.load_spec("paper")
    unit = sensor_unit.draw_unit(spec, np.random.default_rng(5))
    d = json.loads(json.dumps(unit.to_dict()))
    back = sensor_unit.SensorUnit.from_dict(d)
    f, temp = static(5000), np.full(5000, 30.0)
    a = sensor.simulate(unit, f, temp, FS_IN, np.random.default_rng(1)).a_raw
    b = sensor.simulate(back, f, temp, FS_IN, np.random.default_rng(1)).a_raw
    assert a.tobytes() == b.tobytes()
    with pytest.raises(BadInput):
        sensor_unit.SensorUnit.from_dict({"spec": d["spec"], "realized": {**d["realized"], "bias": [1.0]}})


def test_terms_use_independent_streams():
    """Noise terms add linearly and each has its own stream: white-only + GM-only = both."""
    base = dict(**{"noise.enabled": True, "noise.density_ug": 100.0,
                   "gauss_markov.sigma_ug": 300.0, "gauss_markov.tau_s": 2.0})
    f = static(20_000)
    _, both = run(ideal(**base, **{"gauss_markov.enabled": True}), f)
    _, white = run(ideal(**base), f)
    _, gm = run(ideal(**{**base, "noise.enabled": False, "gauss_markov.enabled": True}), f)
    np.testing.assert_allclose(both.a_raw, white.a_raw + gm.a_raw - f[both.idx], atol=1e-12)


def test_draws_follow_spreads():
    spec = spec_file.load_spec("consumer", {"bias.offset_mg": [5.0, 0.0, 0.0], "bias.offset_3sigma_mg": 30.0})
    b = np.array([sensor_unit.draw_unit(spec, np.random.default_rng(s)).bias for s in range(400)]) / (G * 1e-3)
    assert abs(b[:, 0].mean() - 5.0) < 3 * 10 / math.sqrt(400)
    assert 8.5 < b[:, 1].std() < 11.5  # 3 sigma = 30 mg


# -- closed forms of the deterministic terms ------------------------------------------------------
def test_ideal_preset_is_identity():
    rng = np.random.default_rng(0)
    f = rng.normal(size=(5000, 3))
    _, out = run(spec_file.load_spec("ideal"), f)
    assert np.array_equal(out.a_raw, f[out.idx])


def test_bias_and_turn_on():
    spec = ideal(**{"bias.enabled": True, "bias.offset_mg": [10.0, -5.0, 2.0], "bias.turn_on_mg": [1.0, 0, 0]})
    unit, out = run(spec, static())
    assert unit.turn_on[1] == 0 and unit.turn_on[0] != 0
    expect = np.array([10.0, -5.0, 2.0]) * G * 1e-3 + unit.turn_on
    np.testing.assert_allclose(out.a_raw - static()[out.idx], np.tile(expect, (len(out.idx), 1)), atol=1e-12)
    again = sensor_unit.power_up(unit, np.random.default_rng(9))
    assert again.turn_on[0] != unit.turn_on[0] and np.array_equal(again.bias, unit.bias)


def test_known_tilt_gives_expected_misaligned_output():
    pitch, roll = 2.0, -1.0
    spec = ideal(**{"misalignment.enabled": True, "misalignment.mounting_deg": [roll, pitch, 0.0]})
    _, out = run(spec, static())
    p, r = math.radians(pitch), math.radians(roll)
    # gravity (0, 0, g) seen by axes rotated by R = Ry(p) Rx(r): R^T g
    expect = G * np.array([-math.sin(p), math.cos(p) * math.sin(r), math.cos(p) * math.cos(r)])
    np.testing.assert_allclose(out.a_raw[0], expect, atol=1e-12)
    cross = [[1.0, 0.02, -0.01], [0.0, 1.0, 0.0], [0.03, 0.0, 1.0]]
    spec = ideal(**{"misalignment.enabled": True, "misalignment.matrix": cross})
    f = np.random.default_rng(1).normal(size=(1000, 3))
    _, out = run(spec, f)
    np.testing.assert_allclose(out.a_raw, f[out.idx] @ np.array(cross).T, atol=1e-12)


def test_scale_and_nonlinearity_on_a_ramp():
    fs_g = 4.0
    spec = ideal(**{"scale.enabled": True, "output.range_g": fs_g, "scale.error_ppm": [2000.0, 0, 0],
                    "scale.quadratic_pct_fs": [0.5, 0, 0], "scale.cubic_pct_fs": [0, 0.3, 0]})
    fs = fs_g * G
    ramp = np.linspace(-fs, fs, 4001)
    f = np.stack([ramp, ramp, ramp], axis=1)
    _, out = run(spec, f, fs_in=FS_IN)
    x = f[out.idx, 0]
    np.testing.assert_allclose(out.a_raw[:, 0], 1.002 * x + 0.005 / fs * x ** 2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out.a_raw[:, 1], x + 0.003 / fs ** 2 * x ** 3, rtol=0, atol=1e-12)
    # at full scale the quadratic term is 0.5 % of FS (the spec's definition)
    k2 = 0.005 / fs
    assert k2 * fs ** 2 == pytest.approx(0.005 * fs)


def test_temperature_coefficients():
    spec = ideal(**{"temperature.enabled": True, "temperature.reference_c": 25.0,
                    "temperature.bias_mg_per_k": [0.2, 0, 0], "temperature.scale_ppm_per_k": [0, 0, 100.0]})
    temp = np.linspace(-5.0, 55.0, 3000)
    _, out = run(spec, static(3000), temp)
    dT = out.temp - 25.0
    np.testing.assert_allclose(out.a_raw[:, 0], 0.2e-3 * G * dT, atol=1e-12)
    np.testing.assert_allclose(out.a_raw[:, 2], G * (1 + 100e-6 * dT), atol=1e-12)


def test_warmup_profile_closed_form():
    t = np.array([0.0, 300.0, 600.0, 1e6])
    T = thermal.warmup_profile(t, 10.0, 40.0, 300.0)
    np.testing.assert_allclose(T, [10.0, 40 - 30 * math.exp(-1), 40 - 30 * math.exp(-2), 40.0])
    with pytest.raises(BadInput, match="tau_s"):
        thermal.warmup_profile(t, 10.0, 40.0, 0.0)


def test_saturation_clips_at_range():
    spec = ideal(**{"output.saturation": True, "output.range_g": 2.0})
    f = np.linspace(-40, 40, 5000)[:, None] * np.ones(3)
    _, out = run(spec, f)
    x = f[out.idx, 0]
    np.testing.assert_allclose(out.a_raw[:, 0], np.clip(x, -2 * G, 2 * G), atol=0)
    assert out.a_raw.max() == 2 * G and out.a_raw.min() == -2 * G


def test_quantization_bounded_and_carries_residual():
    lsb_mg = 1.0
    lsb = lsb_mg * G * 1e-3
    rng = np.random.default_rng(3)
    f = np.cumsum(rng.normal(scale=0.01, size=(20_000, 3)), axis=0)
    _, plain = run(ideal(**{"quantization.enabled": True, "quantization.lsb_mg": lsb_mg,
                            "quantization.mode": "round"}), f)
    x = f[plain.idx]
    err = plain.a_raw - x
    assert np.abs(err).max() <= lsb / 2 + 1e-12
    assert np.allclose(np.round(plain.a_raw / lsb), plain.a_raw / lsb, atol=1e-9)
    _, carry = run(ideal(**{"quantization.enabled": True, "quantization.lsb_mg": lsb_mg,
                            "quantization.mode": "error-feedback"}), f)
    e = carry.a_raw - x
    # the running sum of the output tracks the running sum of the input within half an LSB
    assert np.abs(np.cumsum(e, axis=0)).max() <= lsb / 2 + 1e-9
    assert np.abs(e).max() <= lsb + 1e-12
    assert abs(e.mean()) <= lsb / 2 / len(e) * 2 + 1e-12
    # a constant 0.3 LSB input: without carry always 0, with carry 0.3 LSB on average
    c = np.full((10_000, 3), 0.3 * lsb)
    _, p0 = run(ideal(**{"quantization.enabled": True, "quantization.lsb_mg": lsb_mg, "quantization.mode": "round"}), c)
    _, p1 = run(ideal(**{"quantization.enabled": True, "quantization.lsb_mg": lsb_mg,
                         "quantization.mode": "error-feedback"}), c)
    assert np.all(p0.a_raw == 0.0)
    assert p1.a_raw[:, 0].mean() == pytest.approx(0.3 * lsb, abs=lsb / len(p1.idx) * 1.01)
    # the loop form of error feedback gives the same codes as the closed form
    xs = x[:500, 0] / lsb
    q, res = np.empty(500), 0.0
    for k in range(500):
        q[k] = np.round(xs[k] + res)
        res = xs[k] + res - q[k]
    np.testing.assert_allclose(carry.a_raw[:500, 0] / lsb, q, atol=1e-9)


def test_rounding_is_the_default_and_unbiased_on_a_slow_ramp():
    """Issue 15: plain rounding gives a per-sample error uniform in +-LSB/2: RMS 1/sqrt(12) = 0.289
    LSB and no bias on a slow ramp (the residual-carrying quantizer gives 0.41 LSB RMS there); the
    error-feedback mode instead keeps the running sum of the output on that of the input."""
    lsb_mg = 1.0
    lsb = lsb_mg * G * 1e-3
    n = 200_000
    ramp = np.linspace(0.0, 1000.3 * lsb, n)[:, None] * np.array([1.0, -0.7, 0.3])
    spec = ideal(**{"quantization.enabled": True, "quantization.lsb_mg": lsb_mg})
    assert spec.quantization.mode == "round"
    _, out = run(spec, ramp)
    e = (out.a_raw - ramp[out.idx]) / lsb
    np.testing.assert_allclose(np.sqrt(np.mean(e ** 2, axis=0)), 1 / math.sqrt(12), rtol=0.01)
    assert np.abs(e.mean(axis=0)).max() < 0.01
    _, fb = run(ideal(**{"quantization.enabled": True, "quantization.lsb_mg": lsb_mg,
                         "quantization.mode": "error-feedback"}), ramp)
    efb = (fb.a_raw - ramp[fb.idx]) / lsb
    assert np.abs(np.cumsum(efb, axis=0)).max() <= 0.5 + 1e-6
    np.testing.assert_allclose(np.sqrt(np.mean(efb ** 2, axis=0)), 1 / math.sqrt(6), rtol=0.03)
    # the function itself, and its mode check
    y = np.random.default_rng(0).normal(size=(3, 500)) * 20
    np.testing.assert_array_equal(sensor.quantize(y, 0.5), np.round(y / 0.5) * 0.5)
    with pytest.raises(BadInput, match="mode"):
        sensor.quantize(y, 0.5, "carry")
    with pytest.raises(BadInput, match="quantization.mode"):
        spec_file.load_spec("consumer", {"quantization.mode": "dither"})


def test_shipped_presets_round_and_old_drives_keep_their_carry():
    """No shipped part documents error feedback; a unit stored by a drive written before
    quantization.mode (boolean quantization.carry) rebuilds with the quantizer it was simulated with."""
    for p in spec_file.list_presets():
        assert spec_file.load_spec(p["name"]).quantization.mode == "round", p["name"]
    assert sensor_spec.SensorSpec.schema()["quantization"]["mode"]["choices"] == ["round", "error-feedback"]
    d = sensor_unit.draw_unit(spec_file.load_spec("consumer"), np.random.default_rng(0)).to_dict()
    for carry, mode in ((True, "error-feedback"), (False, "round")):
        q = {k: v for k, v in d["spec"]["quantization"].items() if k != "mode"}
        old = {**d, "spec": {**d["spec"], "quantization": {**q, "carry": carry}}}
        assert sensor_unit.SensorUnit.from_dict(old).spec.quantization.mode == mode
    q = {k: v for k, v in d["spec"]["quantization"].items() if k != "mode"}
    with pytest.raises(BadInput, match="carry"):
        sensor_unit.SensorUnit.from_dict({**d, "spec": {**d["spec"], "quantization": {**q, "carry": "yes"}}})


def test_filter_dc_gain_and_sine_attenuation():
    spec = ideal(**{"filter.enabled": True, "filter.bandwidth_hz": 20.0, "filter.order": 2})
    _, out = run(spec, static(5000, (1.0, -2.0, G)))
    np.testing.assert_allclose(out.a_raw, np.tile([1.0, -2.0, G], (len(out.idx), 1)), atol=1e-9)
    fsig = 13.0
    n = 40_000
    t = np.arange(n) / FS_IN
    f = np.zeros((n, 3))
    f[:, 0] = np.sin(2 * np.pi * fsig * t)
    _, out = run(spec, f)
    k = slice(200, None)  # past the transient
    tt = out.idx[k] / FS_IN
    basis = np.stack([np.sin(2 * np.pi * fsig * tt), np.cos(2 * np.pi * fsig * tt)], axis=1)
    coef, *_ = np.linalg.lstsq(basis, out.a_raw[k, 0], rcond=None)
    amp = math.hypot(*coef)
    box = math.sqrt(noise.boxcar_gain2(np.array([fsig]), 10, FS_IN)[0])
    _, h = signal.sosfreqz(signal.butter(2, 20.0, fs=100.0, output="sos"), worN=[fsig], fs=100.0)
    assert amp == pytest.approx(box * abs(h[0]), rel=1e-6)


def test_oracle_correct_inverts_all_deterministic_terms():
    spec = spec_file.load_spec("paper", {"noise.enabled": False, "gauss_markov.enabled": False,
                                      "flicker.enabled": False, "random_walk.enabled": False,
                                      "quantization.enabled": False, "filter.enabled": False})
    rng = np.random.default_rng(2)
    f = rng.normal(scale=3.0, size=(20_000, 3)) + [0, 0, G]
    temp = np.linspace(0.0, 50.0, 20_000)
    unit, out = run(spec, f, temp)
    assert np.abs(out.a_raw - f[out.idx]).max() > 0.3  # the terms are really on
    np.testing.assert_allclose(sensor.oracle_correct(unit, out.a_raw, out.temp), f[out.idx], atol=1e-9)


def test_sine_vibration_closed_form():
    spec = ideal(**{"vibration.enabled": True, "vibration.engine_rpm": 1500.0, "vibration.orders": [2.0],
                    "vibration.order_amp_mg": [[100.0, 0.0, 50.0]]})
    _, out = run(spec, static(100_000))
    d = out.a_raw - static(100_000)[out.idx]
    # no filter: 2nd order at 1500 rpm = 50 Hz sampled at 100 Hz: every sample is A sin(pi k + c) = +-A sin(c)
    assert np.allclose(np.abs(d[:, 0]), np.abs(d[0, 0])) and np.abs(d[:, 0]).max() <= 100e-3 * G + 1e-12
    spec = ideal(**{"vibration.enabled": True, "vibration.engine_rpm": 1830.0, "vibration.orders": [1.0],
                    "vibration.order_amp_mg": [[100.0, 0.0, 0.0]], "filter.enabled": True,
                    "filter.bandwidth_hz": 45.0, "filter.order": 1})
    # 30.5 Hz through the decimating average: amplitude = A * Dirichlet(30.5 Hz) * |H_lp|
    _, out = run(spec, static(200_000))
    x = out.a_raw[500:, 0]
    tt = out.idx[500:] / FS_IN
    basis = np.stack([np.sin(2 * np.pi * 30.5 * tt), np.cos(2 * np.pi * 30.5 * tt), np.ones_like(tt)], axis=1)
    coef, *_ = np.linalg.lstsq(basis, x, rcond=None)
    box = math.sqrt(noise.boxcar_gain2(np.array([30.5]), 10, FS_IN)[0])
    _, h = signal.sosfreqz(signal.butter(1, 45.0, fs=100.0, output="sos"), worN=[30.5], fs=100.0)
    assert math.hypot(coef[0], coef[1]) == pytest.approx(0.1 * G * box * abs(h[0]), rel=1e-6)
    assert abs(coef[2]) < 1e-9  # x sees no gravity: no DC


def test_random_vibration_variance():
    g2 = 1e-3
    spec = ideal(**{"vibration.enabled": True, "vibration.random_g2_hz": [g2, 0, 0], "vibration.band_hz": [5.0, 45.0]})
    _, out = run(spec, static(2_000_000))
    d = out.a_raw[:, 0]
    expect = g2 * G ** 2 * 40.0  # one-sided PSD x bandwidth, no filter: sampled, all of it
    assert d.var() == pytest.approx(expect, rel=0.05)
    spec = ideal(**{"vibration.enabled": True, "vibration.random_g2_hz": [g2, 0, 0],
                    "vibration.band_hz": [5.0, 200.0], "filter.enabled": True, "filter.bandwidth_hz": 49.0,
                    "filter.order": 1})
    _, out = run(spec, static(2_000_000))
    ff = np.linspace(5.0, 200.0, 200_001)
    _, h = signal.sosfreqz(signal.butter(1, 49.0, fs=100.0, output="sos"), worN=np.mod(ff, 100.0), fs=100.0)
    expect = g2 * G ** 2 * np.trapezoid(noise.boxcar_gain2(ff, 10, FS_IN) * np.abs(h) ** 2, ff)
    assert out.a_raw[:, 0].var() == pytest.approx(expect, rel=0.06)


# -- noise statistics ------------------------------------------------------------------------------
def test_white_noise_conventions():
    n = 400_000
    one = ideal(**{"noise.enabled": True, "noise.density_ug": 200.0, "noise.convention": "one-sided"})
    two = ideal(**{"noise.enabled": True, "noise.density_ug": 200.0, "noise.convention": "two-sided"})
    _, o1 = run(one, static(n))
    _, o2 = run(two, static(n))
    d = 200e-6 * G
    # no averaging: samples of the input-rate noise, sigma = N sqrt(fs_in) (two-sided N)
    assert (o2.a_raw[:, 0]).std() == pytest.approx(d * math.sqrt(FS_IN), rel=0.01)
    assert (o1.a_raw[:, 0]).std() == pytest.approx(d / math.sqrt(2) * math.sqrt(FS_IN), rel=0.01)
    # with the filter: averaged to the ODR (same density), then the low-pass's noise gain
    filt = dataclasses.replace(two, filter=dataclasses.replace(two.filter, enabled=True, bandwidth_hz=30.0,
                                                                order=2))
    _, o3 = run(filt, static(n))
    imp = np.zeros(2000)
    imp[0] = 1.0
    h = signal.sosfilt(signal.butter(2, 30.0, fs=100.0, output="sos"), imp)
    expect = d * math.sqrt(100.0) * math.sqrt(np.sum(h ** 2))
    assert o3.a_raw[:, 0].std() == pytest.approx(expect, rel=0.02)


def test_gauss_markov_and_random_walk_statistics():
    n = 1_000_000
    spec = ideal(**{"gauss_markov.enabled": True, "gauss_markov.sigma_ug": 500.0, "gauss_markov.tau_s": 0.5})
    _, out = run(spec, static(n * 10 // 10, (0, 0, 0)), fs_in=100.0)
    x = out.a_raw[:, 0]
    assert x.std() == pytest.approx(500e-6 * G, rel=0.05)
    rho = np.corrcoef(x[:-10], x[10:])[0, 1]  # lag 0.1 s
    assert rho == pytest.approx(math.exp(-0.1 / 0.5), abs=0.02)
    spec = ideal(**{"random_walk.enabled": True, "random_walk.k_ug_rts": 10.0})
    _, out = run(spec, static(n, (0, 0, 0)), fs_in=100.0)
    inc = np.diff(out.a_raw[::100, 1])  # 1 s increments
    assert inc.std() == pytest.approx(10e-6 * G, rel=0.05)


def test_flicker_design_psd_is_one_over_f():
    fl = noise.FlickerDesign(0.5, 5000.0, 2, 100.0)
    f = np.geomspace(1 / (2 * np.pi * 2000), 1 / (2 * np.pi * 2.0), 50)
    ratio = fl.psd(f, 1.0) / (1.0 / (2 * np.pi * f))
    assert np.all(np.abs(np.log(ratio)) < 0.1)  # within ~10 % of B^2/(2 pi f) across 3 decades


def test_cli_human_output_and_schema(capsys):
    assert main(["sensors"]) == 0
    assert "paper" in capsys.readouterr().out
    assert main(["sensors", "--show", "paper"]) == 0
    out = capsys.readouterr().out
    assert "[noise]" in out and "density_ug" in out
    assert main(["sensors", "--schema", "--json"]) == 0
    schema = json.loads(capsys.readouterr().out)["schema"]
    assert schema["noise"]["density_ug"]["unit"] == "ug/rtHz"
    assert set(schema) == set(sensor_spec.SECTIONS)


@pytest.mark.parametrize("preset", ["ideal", "consumer"])
def test_non_finite_input_is_bad_input(preset):
    spec = spec_file.load_spec(preset)
    unit = sensor_unit.draw_unit(spec, np.random.default_rng(0))
    for row in (5, 1003):  # inside a block, in the trailing partial block
        f = static(1005)
        f[row, 1] = np.nan
        with pytest.raises(BadInput, match="f_true"):
            sensor.simulate(unit, f, np.full(1005, 25.0), FS_IN, np.random.default_rng(0))
    temp = np.full(1005, 25.0)
    temp[7] = np.inf
    with pytest.raises(BadInput, match="temp"):
        sensor.simulate(unit, static(1005), temp, FS_IN, np.random.default_rng(0))


TERM_FIELDS = {"bias": ("bias", "turn_on"), "scale": ("scale", "k2", "k3"), "temperature": ("tc_bias", "tc_scale"),
               "noise": ("n2",), "gauss_markov": ("gm_sigma",), "flicker": ("flicker_b",),
               "random_walk": ("rw_k",), "vibration": ("vib_psd", "order_amp")}


@pytest.mark.parametrize("section", sorted(TERM_FIELDS))
def test_each_term_switches_off(section):
    on = {"vibration.enabled": True, "gauss_markov.sigma_ug": 100.0}
    unit_on = sensor_unit.draw_unit(spec_file.load_spec("paper", on), np.random.default_rng(0))
    unit_off = sensor_unit.draw_unit(spec_file.load_spec("paper", {**on, f"{section}.enabled": False}),
                                np.random.default_rng(0))
    for name in TERM_FIELDS[section]:
        assert np.any(getattr(unit_on, name) != 0) and np.all(getattr(unit_off, name) == 0), name
    # the other terms' draws are untouched (independent child streams)
    for other, names in TERM_FIELDS.items():
        if other != section:
            for name in names:
                assert np.array_equal(getattr(unit_on, name), getattr(unit_off, name)), (other, name)
    off = sensor_unit.draw_unit(spec_file.load_spec("paper", {"misalignment.enabled": False}), np.random.default_rng(0))
    assert np.array_equal(off.C, np.eye(3))
