"""The timing convention and the band-limited truth (accelcal.sim.sensor.chain, module docstring):
output k is the register at the instant that closes its block; ``f_band`` is the input through the
sensor's own linear chain, so a perfect unit outputs exactly ``f_band`` and lags ``f_true`` by the
chain's group delay; with every stochastic term off the oracle inverse leaves only quantization."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from accelcal.core.errors import BadInput
from accelcal.sim import pipeline
from accelcal.sim.sensor import noise
from accelcal.sim.sensor import chain as sensor
from accelcal.sim.sensor import spec as sensor_spec
from accelcal.sim.sensor import spec_file
from accelcal.sim.sensor import unit as sensor_unit
from accelcal.sim.sensor.unit import SensorUnit

G = sensor_spec.G0
FS_IN = 1000.0
ERRORS = ("bias", "scale", "misalignment", "noise", "gauss_markov", "flicker", "random_walk", "temperature",
          "vibration", "quantization")
STOCHASTIC_OFF = {f"{s}.enabled": False for s in ("noise", "gauss_markov", "flicker", "random_walk", "vibration")}


def perfect(preset: str = "consumer") -> sensor_unit.SensorUnit:
    """A unit of ``preset`` with every error term off: only its filter chain (average + low-pass)."""
    spec = spec_file.load_spec(preset, {f"{s}.enabled": False for s in ERRORS})
    return sensor_unit.draw_unit(spec, np.random.default_rng(0))


def sine_input(freq: float, n: int = 40_000) -> np.ndarray:
    t = np.arange(n) / FS_IN
    f = np.zeros((n, 3))
    f[:, 0] = np.sin(2 * np.pi * freq * t)
    f[:, 1] = 0.5 * np.cos(2 * np.pi * 3 * freq * t)
    f[:, 2] = G
    return f


def test_ideal_preset_outputs_its_band_limited_truth_exactly():
    unit = sensor_unit.draw_unit(spec_file.load_spec("ideal"), np.random.default_rng(0))
    f = np.random.default_rng(1).normal(size=(5000, 3))
    out = sensor.simulate(unit, f, np.full(5000, 25.0), FS_IN, np.random.default_rng(0))
    # no filter in the ideal preset: the linear chain is plain sampling at the block ends
    assert np.array_equal(out.f_band, f[out.idx]) and np.array_equal(out.a_raw, out.f_band)


@pytest.mark.parametrize("preset", ["consumer", "automotive", "paper"])
def test_a_perfect_unit_outputs_the_band_limited_truth(preset):
    """Every error term off, the part's own filter on: a_raw == f_band to float precision, and
    f_band is what band_limit gives for the same input (one chain, not two implementations)."""
    unit = perfect(preset)
    f = sine_input(2.0) + np.random.default_rng(2).normal(scale=0.3, size=(40_000, 3))
    out = sensor.simulate(unit, f, np.full(len(f), 25.0), FS_IN, np.random.default_rng(0))
    np.testing.assert_allclose(out.a_raw, out.f_band, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(sensor.band_limit(unit.spec, f, FS_IN), out.f_band)
    # and it is not the instantaneous truth: the chain delays and smooths it
    assert np.abs(out.f_band[100:, 0] - f[out.idx[100:], 0]).max() > 1e-2


def _delay(t: np.ndarray, x: np.ndarray, freq: float) -> tuple[float, float]:
    """(amplitude, delay in s) of ``x(t) = A sin(2 pi f (t - delay))`` by least squares."""
    basis = np.stack([np.sin(2 * np.pi * freq * t), np.cos(2 * np.pi * freq * t)], axis=1)
    (c, s), *_ = np.linalg.lstsq(basis, x, rcond=None)
    return math.hypot(c, s), -math.atan2(s, c) / (2 * np.pi * freq)


def test_band_limited_truth_lags_by_the_predicted_group_delay():
    """consumer: boxcar of M = 10 input samples ((M - 1) / 2 = 4.5 ms) then a 2nd-order 25 Hz
    Butterworth at 100 Hz (7.1 ms at low frequency): f_band(t_k) = |H| sin(w (t_k - tau))."""
    unit = perfect("consumer")
    spec = unit.spec
    freq = 0.5
    f = sine_input(freq)
    out = sensor.simulate(unit, f, np.full(len(f), 25.0), FS_IN, np.random.default_rng(0))
    k = slice(100, None)  # past the low-pass transient of a DC steady-state start
    amp, tau = _delay(out.idx[k] / FS_IN, out.f_band[k, 0], freq)
    m = round(FS_IN / spec.output.odr_hz)
    b, a = signal.butter(spec.filter.order, spec.filter.bandwidth_hz, fs=spec.output.odr_hz)
    _, gd = signal.group_delay((b, a), w=[freq], fs=spec.output.odr_hz)
    predicted = (m - 1) / 2 / FS_IN + gd[0] / spec.output.odr_hz
    assert 0.011 < predicted < 0.012
    assert tau == pytest.approx(predicted, abs=2e-5)  # phase delay = group delay at 0.5 Hz to 2 us
    # exactly: the phase of the boxcar (linear phase, (M - 1) / 2 samples) times the low-pass's
    _, h = signal.freqz(b, a, worN=[freq], fs=spec.output.odr_hz)
    exact = (m - 1) / 2 / FS_IN - np.angle(h[0]) / (2 * np.pi * freq)
    assert tau == pytest.approx(exact, rel=1e-6)
    box = math.sqrt(noise.boxcar_gain2(np.array([freq]), m, FS_IN)[0])
    assert amp == pytest.approx(box * abs(h[0]), rel=1e-6)
    # the instantaneous truth at the same instants has no lag
    _, tau0 = _delay(out.idx[k] / FS_IN, f[out.idx[k], 0], freq)
    assert abs(tau0) < 1e-9


def test_band_limit_rejects_bad_signals():
    unit = perfect("consumer")
    with pytest.raises(BadInput, match="shape"):
        sensor.band_limit(unit.spec, np.zeros((100, 2)), FS_IN)
    bad = np.zeros((100, 3))
    bad[5, 0] = np.nan
    with pytest.raises(BadInput, match="non-finite"):
        sensor.band_limit(unit.spec, bad, FS_IN)


@pytest.fixture(scope="module")
def quiet_slalom():
    """consumer, every stochastic term off (noise, Gauss-Markov, flicker, random walk, vibration),
    quantization on with its own LSB: what is left after the oracle inverse is deterministic."""
    return pipeline.generate_drive("slalom", sensor="consumer", seed=3, sensor_overrides=STOCHASTIC_OFF)


def test_floor_static_against_band_truth_is_quantization_only(quiet_slalom):
    """Issue 15: floor_static <= 1 % of the truth RMS per axis against f_band. Measured (seed 3):
    x 0.82 %, y 0.030 %, z 0.015 %; what is left is the LSB's rounding, 0.488 mg / sqrt(12).
    Against the instantaneous f_true the same estimate is off by the chain's lag (x 3.5 %, y 3.1 %)."""
    d = quiet_slalom
    unit = SensorUnit.from_dict(d.meta["sensor"])
    est = sensor.oracle_correct(unit, d.stack("a_raw"), d["temp_true"])
    rms = lambda e: np.sqrt(np.mean(e ** 2, axis=0))  # noqa: E731
    band = d.stack("f_band")
    ratio = rms(est - band) / rms(band)
    assert np.all(ratio <= 0.01), ratio
    lsb = unit.spec.quantization.lsb_mg * G * 1e-3
    np.testing.assert_allclose(rms(est - band), lsb / math.sqrt(12), rtol=0.15)
    # the instantaneous truth is the wrong yardstick: it leads the output by ~12 ms
    inst = rms(est - d.stack("f_true")) / rms(d.stack("f_true"))
    assert inst[1] > 10 * ratio[1]


def test_drive_band_columns_are_the_sensor_chain_on_the_truth(quiet_slalom):
    """f_band_* is the chain on f (SensorOutput.f_band), a_band_* the same chain on a_kin: the
    chain is linear, so their difference is the band-limited gravity part f - a."""
    d = quiet_slalom
    f_band, a_band = d.stack("f_band"), d.stack("a_band")
    assert np.abs(f_band - d.stack("f_true")).max() > 0.05 and np.abs(a_band - d.stack("a_kin")).max() > 0.05
    g_inst = d.stack("f_true") - d.stack("a_kin")   # gravity in the sensor frame: constant on a flat road
    assert np.ptp(g_inst, axis=0).max() < 1e-9
    np.testing.assert_allclose(f_band - a_band, g_inst, rtol=0, atol=1e-9)
    spec = SensorUnit.from_dict(d.meta["sensor"]).spec
    const = np.tile([0.0, 0.0, G], (10_000, 1))
    np.testing.assert_allclose(sensor.band_limit(spec, const, FS_IN), const[:1000], rtol=0, atol=1e-12)


def test_ideal_drive_band_columns_are_the_instantaneous_truth():
    d = pipeline.generate_drive("slalom", sensor="ideal", duration=8.0, seed=0)
    assert np.array_equal(d.stack("f_band"), d.stack("f_true"))
    assert np.array_equal(d.stack("a_band"), d.stack("a_kin"))
