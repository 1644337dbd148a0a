"""The `paper` preset reproduces the paper's starting point: raw longitudinal RMSE near 0.8 m/s^2
on a highway-like drive, almost all of it deterministic, so a calibration can remove >= 96 %."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy import signal

from accelcal.sim.sensor import chain as sensor

from accelcal.sim.sensor import spec as sensor_spec

from accelcal.sim.sensor import spec_file

from accelcal.sim.sensor import unit as sensor_unit

from accelcal.sim.sensor import thermal

FS_IN = 1000.0


def highway_like(duration: float = 1200.0, seed: int = 0, ax_rms: float = 1.5, ay_rms: float = 0.5,
                 band_hz: float = 0.3):
    """Band-limited random longitudinal/lateral specific force, gravity on z, warm-up temperature.

    Second-order Butterworth-shaped white noise (300 s of filter warm-up discarded), scaled to the
    requested RMS; 1.5 m/s^2 longitudinal is a lively highway drive (lane changes, overtaking)."""
    rng = np.random.default_rng(seed)
    n, warm = int(duration * FS_IN), int(300 * FS_IN)
    sos = signal.butter(2, band_hz, fs=FS_IN, output="sos")
    b = signal.sosfilt(sos, rng.standard_normal((2, n + warm)), axis=1)[:, warm:]
    b /= b.std(axis=1, keepdims=True)
    f = np.empty((n, 3))
    f[:, 0], f[:, 1], f[:, 2] = ax_rms * b[0], ay_rms * b[1], sensor_spec.G0
    temp = thermal.warmup_profile(np.arange(n) / FS_IN, 15.0, 35.0, 600.0)
    return f, temp


def decompose(unit_seed: int, f: np.ndarray, temp: np.ndarray) -> dict:
    """Raw RMSE, its random part (noise + quantization) and the oracle floor, per axis."""
    spec = spec_file.load_spec("paper")
    unit = sensor_unit.draw_unit(spec, np.random.default_rng(unit_seed))
    out = sensor.simulate(unit, f, temp, FS_IN, np.random.default_rng(1000 + unit_seed))
    z = np.zeros(3)
    quiet = dataclasses.replace(unit, n2=z, gm_sigma=z, flicker_b=z, rw_k=z,
                                spec=spec_file.load_spec("paper", {"quantization.enabled": False}))
    det = sensor.simulate(quiet, f, temp, FS_IN, np.random.default_rng(1000 + unit_seed))
    truth = f[out.idx]
    rms = lambda e: np.sqrt(np.mean(e ** 2, axis=0))  # noqa: E731
    return {"raw": rms(out.a_raw - truth), "random": rms(out.a_raw - det.a_raw),
            "deterministic": rms(det.a_raw - truth),
            "oracle": rms(sensor.oracle_correct(unit, out.a_raw, out.temp) - truth)}


@pytest.mark.parametrize("unit_seed", [0, 1, 2])
def test_paper_preset_error_budget(unit_seed):
    f, temp = highway_like()
    d = decompose(unit_seed, f, temp)
    raw_x = d["raw"][0]
    assert 0.65 <= raw_x <= 0.95, d
    assert d["random"][0] <= 0.02, d                 # irreducible random part on x
    assert d["deterministic"][0] >= 0.95 * raw_x, d  # the bulk is deterministic
    # what a perfect calibration leaves (noise, filter lag, quantization) is <= 4 % of raw
    assert d["oracle"][0] <= 0.04 * raw_x, d


def test_other_units_stay_near_the_paper_level():
    """Different unit draws of the part land near the same raw RMSE (small datasheet spreads)."""
    f, temp = highway_like(duration=300.0, seed=4)
    raws = [decompose(s, f, temp)["raw"][0] for s in range(3, 9)]
    assert max(raws) - min(raws) < 0.25 and 0.65 <= np.mean(raws) <= 0.95
