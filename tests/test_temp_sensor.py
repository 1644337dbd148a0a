"""The temperature sensor (issue 17): ``[temp_sensor]`` in the spec, the unit's offset on its own
seed stream, :func:`accelcal.sim.sensor.thermal.read_temperature` (lag, offset, noise, resolution), the
drive's ``temp`` (the reading) beside ``temp_true`` (the die), and the oracle on the truth."""
from __future__ import annotations

import math

import numpy as np
import pytest

from accelcal.calib.features import resolve
from accelcal.cli import main
from accelcal.core import resources
from accelcal.core.drive import COLUMNS, Drive
from accelcal.core.errors import BadInput
from accelcal.evaluate.oracle import oracle_estimate
from accelcal.sim import seeds
from accelcal.sim.sensor import chain as sensor
from accelcal.sim.sensor import thermal
from accelcal.sim.pipeline import generate_drive
from accelcal.sim.sensor.spec import TempSensorSpec
from accelcal.sim.sensor.spec_file import load_spec
from accelcal.sim.sensor.unit import (SensorUnit, draw_gyro, draw_temp_sensor, draw_unit, gyro_power_up, power_up,
                                      unit_for)

FS = 100.0
#: every [temp_sensor] magnitude at zero but the section on: still the truth, bit for bit
ZERO = {"temp_sensor.resolution_c": 0.0, "temp_sensor.noise_c": 0.0, "temp_sensor.offset_c": 0.0,
        "temp_sensor.offset_3sigma_c": 0.0, "temp_sensor.tau_s": 0.0}


def _stack(d, prefix):
    return np.ascontiguousarray(np.stack([d[f"{prefix}_{a}"] for a in "xyz"], axis=1))


def test_ideal_and_all_zero_read_the_truth_bit_for_bit():
    for sensor_name, ov in (("ideal", None), ("consumer", ZERO), ("consumer", {"temp_sensor.enabled": False})):
        d = generate_drive("static", sensor=sensor_name, duration=3, seed=1, sensor_overrides=ov)
        assert d["temp"].tobytes() == d["temp_true"].tobytes(), (sensor_name, ov)
    # the shipped consumer part does not: its reading is offset, noisy and on 1/256 degC codes
    d = generate_drive("static", sensor="consumer", duration=3, seed=1)
    assert not np.array_equal(d["temp"], d["temp_true"])
    assert np.array_equal(d["temp"] * 256, np.round(d["temp"] * 256))


def test_step_and_ramp_follow_the_first_order_closed_form():
    """A step x0 -> x1 at sample k0 is, for the hold, a ramp over the interval before it: after it
    the deficit decays as exp(-(t - t_k0)/tau) from (x1 - x0)(tau/dt)(1 - exp(-dt/tau)). A ramp
    r t from rest is exact: y(t) = r (t - tau (1 - exp(-t/tau)))."""
    tau, k0, x0, x1 = 2.0, 50, 20.0, 30.0
    spec = TempSensorSpec(tau_s=tau)
    x = np.where(np.arange(2000) < k0, x0, x1)
    y = thermal.read_temperature(spec, 0.0, x, FS, np.random.default_rng(0))
    t = (np.arange(2000) - k0) / FS
    dt = 1 / FS
    c = (tau / dt) * -math.expm1(-dt / tau)
    assert np.array_equal(y[:k0], x[:k0])                      # at rest before the step
    np.testing.assert_allclose(y[k0:], x1 - (x1 - x0) * c * np.exp(-t[k0:] / tau), rtol=0, atol=1e-10)
    # 63 % after one tau, the textbook read-off
    assert (y[k0 + int(tau * FS)] - x0) / (x1 - x0) == pytest.approx(1 - c * math.exp(-1.0), abs=1e-10)
    r = 0.05
    tt = np.arange(3000) / FS
    y = thermal.read_temperature(spec, 0.0, 25.0 + r * tt, FS, np.random.default_rng(0))
    np.testing.assert_allclose(y, 25.0 + r * (tt - tau * -np.expm1(-tt / tau)), rtol=0, atol=1e-10)


def test_drive_reading_is_the_lagged_truth_plus_the_units_offset():
    ov = {"temp_sensor.noise_c": 0.0, "temp_sensor.resolution_c": 0.0, "temp_sensor.tau_s": 20.0}
    d = generate_drive("static", sensor="consumer", duration=30, seed=5, sensor_overrides=ov)
    off = d.meta["sensor"]["temp_sensor"]["realized"]["offset_c"]
    assert off == d.meta["temperature"]["reading"]["offset_c"] != 0.0
    np.testing.assert_allclose(d["temp"], thermal.lag_first_order(d["temp_true"], FS, 20.0) + off, rtol=0, atol=1e-12)
    # the die warms, so a 20 s lag reads visibly behind it (25 K over 600 s: ~ 20 s x 0.04 K/s at the end)
    lag = (d["temp_true"] + off - d["temp"])[-1]
    assert 0.3 < lag < 1.0


def test_noise_rms_and_resolution():
    n = 40_000
    x = np.full(n, 25.0)
    y = thermal.read_temperature(TempSensorSpec(noise_c=0.3), 0.0, x, FS, np.random.default_rng(1))
    assert np.std(y) == pytest.approx(0.3, rel=0.03) and abs(np.mean(y) - 25.0) < 0.01
    # resolution alone: every value on a code, within half an LSB of the input
    ramp = np.linspace(20.0, 40.0, n)
    y = thermal.read_temperature(TempSensorSpec(resolution_c=0.5), 0.0, ramp, FS, np.random.default_rng(1))
    assert np.array_equal(y / 0.5, np.round(y / 0.5)) and np.abs(y - ramp).max() <= 0.25 + 1e-12
    assert len(np.unique(y)) == 41
    # both: codes of 1/256 degC, RMS sqrt(sigma^2 + lsb^2/12) (lsb << sigma: ~sigma)
    y = thermal.read_temperature(TempSensorSpec(noise_c=0.02, resolution_c=1 / 256), 0.0, x, FS,
                                 np.random.default_rng(2))
    assert np.array_equal(y * 256, np.round(y * 256))
    assert np.std(y) == pytest.approx(math.hypot(0.02, 1 / 256 / math.sqrt(12)), rel=0.03)
    # the noise is the rng's: same generator state, same bytes
    a = thermal.read_temperature(TempSensorSpec(noise_c=0.3), 0.0, x, FS, np.random.default_rng(7))
    b = thermal.read_temperature(TempSensorSpec(noise_c=0.3), 0.0, x, FS, np.random.default_rng(7))
    assert a.tobytes() == b.tobytes()


def test_offset_is_drawn_per_unit_with_the_configured_spread():
    spec = load_spec("consumer", {"temp_sensor.offset_c": 1.5, "temp_sensor.offset_3sigma_c": 6.0})
    offs = np.array([draw_temp_sensor(spec, seeds.temp_sensor_unit_rng(u)) for u in range(4000)])
    assert np.mean(offs) == pytest.approx(1.5, abs=4 * 2.0 / math.sqrt(4000))
    assert np.std(offs) == pytest.approx(2.0, rel=0.05)                  # 3 sigma = 6 degC
    # unit_for uses that stream, and the offset is fixed per unit across power cycles
    assert unit_for(spec, 7, 0).temp_offset_c == unit_for(spec, 7, 99).temp_offset_c == offs[7]
    assert draw_temp_sensor(load_spec("consumer", {"temp_sensor.enabled": False}), seeds.temp_sensor_unit_rng(7)) == 0.0


def test_temp_sensor_leaves_every_accelerometer_and_gyro_byte():
    """The reading is on its own streams: the brake drive of the issue's check (automotive, seed 3)
    has the same a_raw, w_raw and die temperature whatever the temperature sensor does."""
    base = generate_drive("brake", sensor="automotive", seed=3)
    for ov in ({"temp_sensor.enabled": False},
               {"temp_sensor.noise_c": 1.0, "temp_sensor.offset_3sigma_c": 10.0, "temp_sensor.tau_s": 60.0}):
        d = generate_drive("brake", sensor="automotive", seed=3, sensor_overrides=ov)
        for prefix in ("a_raw", "w_raw"):
            assert _stack(d, prefix).tobytes() == _stack(base, prefix).tobytes(), (prefix, ov)
        assert d["temp_true"].tobytes() == base["temp_true"].tobytes()
        assert not np.array_equal(d["temp"], base["temp"])
    u_base, u = (SensorUnit.from_dict(x.meta["sensor"]) for x in (base, d))
    for k in ("bias", "turn_on", "scale", "tc_bias", "tc_scale"):
        assert np.array_equal(getattr(u_base, k), getattr(u, k)), k
    # and the unit is what the accelerometer's and the gyro's own streams drew before [temp_sensor]
    spec, p = load_spec("automotive"), base.meta["power_up"]
    before = power_up(draw_unit(spec, seeds.unit_rng(3)), seeds.power_up_rng(3, p))
    gyro = gyro_power_up(draw_gyro(spec, seeds.gyro_unit_rng(3)), spec, seeds.gyro_power_up_rng(3, p))
    assert before.to_dict()["realized"] == u_base.to_dict()["realized"]
    assert gyro.to_dict() == u_base.gyro.to_dict()


def test_same_seed_same_bytes_other_drive_other_noise():
    a, b = (generate_drive("static", sensor="consumer", duration=5, seed=2) for _ in range(2))
    assert a["temp"].tobytes() == b["temp"].tobytes()
    # noise alone (no lag, no codes): reading - truth = the unit's offset + this drive's noise
    ov = {"temp_sensor.resolution_c": 0.0, "temp_sensor.tau_s": 0.0}
    a = generate_drive("static", sensor="consumer", duration=5, seed=2, sensor_overrides=ov)
    c = generate_drive("static", sensor="consumer", duration=5, seed=2, power_up=123, sensor_overrides=ov)
    e = generate_drive("skidpad", sensor="consumer", duration=5, seed=2, power_up=a.meta["power_up"],
                       sensor_overrides=ov)
    off = a.meta["sensor"]["temp_sensor"]["realized"]["offset_c"]
    n_a, n_c, n_e = (d["temp"] - d["temp_true"] - off for d in (a, c, e))
    for other in (n_c, n_e):                  # same unit, another power cycle / scenario: new noise
        assert c.meta["sensor"]["temp_sensor"] == a.meta["sensor"]["temp_sensor"]
        assert np.std(other) == pytest.approx(0.02, rel=0.1) and abs(np.corrcoef(n_a, other)[0, 1]) < 0.1


def test_unit_round_trip_drive_file_and_old_records(tmp_path):
    d = generate_drive("static", sensor="consumer", duration=2, seed=4)
    unit = SensorUnit.from_dict(d.meta["sensor"])
    assert unit.temp_offset_c == d.meta["sensor"]["temp_sensor"]["realized"]["offset_c"]
    assert unit.to_dict()["temp_sensor"] == d.meta["sensor"]["temp_sensor"]
    assert unit.spec.temp_sensor == load_spec("consumer").temp_sensor
    old = {k: v for k, v in d.meta["sensor"].items() if k != "temp_sensor"}   # a drive from before
    old["spec"] = {k: v for k, v in old["spec"].items() if k != "temp_sensor"}
    assert SensorUnit.from_dict(old).temp_offset_c == 0.0
    bad = dict(d.meta["sensor"], temp_sensor={"realized": {"offset_c": "hot"}})
    with pytest.raises(BadInput, match="offset_c"):
        SensorUnit.from_dict(bad)
    back = Drive.load(d.save(tmp_path / "d.parquet"))
    assert back["temp_true"].tobytes() == d["temp_true"].tobytes()
    assert back.meta["units"]["temp_true"] == COLUMNS["temp_true"][0] == "degC"


def test_calibrator_reads_temp_and_the_oracle_temp_true():
    d = generate_drive("static", sensor="consumer", duration=3, seed=6)
    x = resolve("full", ("x",)).matrix(d)
    assert np.array_equal(x[:, -1], d["temp"])                   # the reading, as a recording has it
    unit = SensorUnit.from_dict(d.meta["sensor"])
    est = oracle_estimate(d)
    assert np.array_equal(est, sensor.oracle_correct(unit, _stack(d, "a_raw"), d["temp_true"]))
    assert not np.allclose(est, sensor.oracle_correct(unit, _stack(d, "a_raw"), d["temp"]), rtol=0, atol=1e-6)
    # a drive written before temp_true existed: its temp is the die temperature
    legacy = Drive({k: v for k, v in d.columns.items() if k != "temp_true"} | {"temp": d["temp_true"]}, d.meta)
    assert np.array_equal(oracle_estimate(legacy), est)


BAD = [
    ({"temp_sensor.noise_c": -0.1}, "temp_sensor.noise_c"),
    ({"temp_sensor.tau_s": -1.0}, "temp_sensor.tau_s"),
    ({"temp_sensor.resolution_c": "0.1 K"}, "temp_sensor.resolution_c"),     # not a degC spelling
    ({"temp_sensor.offset_3sigma_c": float("nan")}, "temp_sensor.offset_3sigma_c"),
    ({"temp_sensor.enabled": "yes"}, "temp_sensor.enabled"),
    ({"temp_sensor.tau": 1.0}, "temp_sensor.tau"),
]


@pytest.mark.parametrize("override,key", BAD)
def test_bad_temp_sensor_value_names_the_key(override, key):
    with pytest.raises(BadInput) as exc:
        load_spec("consumer", override)
    assert key in str(exc.value)


def test_units_and_bad_file_exit_2(tmp_path, capsys):
    assert load_spec("consumer", {"temp_sensor.tau_s": "0.5 min"}).temp_sensor.tau_s == 30.0
    src = resources.data_dir("sensor").joinpath("consumer.toml").read_text()
    bad = tmp_path / "bad.toml"
    assert "tau_s = 0.5\n" in src
    bad.write_text(src.replace("tau_s = 0.5\n", "tau_s = -0.5\n"))
    assert main(["sensors", "--show", str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "temp_sensor.tau_s" in err and "-0.5" in err and "Traceback" not in err
    bad.write_text(src.replace("noise_c = 0.02", "noise_degc = 0.02"))
    assert main(["drive", "--sensor", str(bad), "--scenario", "static", "--duration", "1",
                 "--out", str(tmp_path / "x.parquet")]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "temp_sensor.noise_degc" in err and "Traceback" not in err
