"""Issue 27: attitude-aided levelling of the encoder reference (``--level gyro``): the pitch from the
part's gyro puts gravity back into the encoder's acceleration, so a calibration against it no longer
absorbs the car's pitch as a sensor scale."""
from __future__ import annotations

import math

import numpy as np
import pytest
from accelcal.calib.api import calibrate
from accelcal.calib.levelling import TAU_S, gyro_pitch, level
from accelcal.sim.pipeline import generate_drive

from accelcal.cli import main
from accelcal.core.drive import Drive


def test_the_pitch_integrator_has_its_closed_form_response():
    fs, f = 100.0, 0.3
    t = np.arange(0, 120.0, 1 / fs)
    rate = 0.02 * np.sin(2 * np.pi * f * t)
    theta = gyro_pitch(t, rate)
    # theta_k = a theta_(k-1) + dt w_k: gain dt / |1 - a e^(-j w dt)| on a sine, after the transient
    dt, a = 1 / fs, math.exp(-1 / fs / TAU_S)
    gain = dt / abs(1 - a * np.exp(-1j * 2 * np.pi * f * dt))
    steady = t > 10 * TAU_S
    amp = np.sqrt(2) * np.std(theta[steady])
    assert amp == pytest.approx(0.02 * gain, rel=2e-3)
    # a constant rate (a gyro's turn-on bias) is removed: nothing ramps
    assert np.abs(gyro_pitch(t, rate + 0.01)).max() == pytest.approx(np.abs(theta).max(), rel=1e-9)


@pytest.fixture(scope="module")
def braking_drives():
    """Dynamic accel-brake drives of a perfect part with a gyro: the encoder and the pitch are all there is."""
    return [generate_drive("accel-brake", seed=s, sensor="ideal", truth="dynamic", duration=40.0, unit_seed=0)
            for s in (0, 1)]


def _gain(ref, f):
    return float(np.polyfit(f, ref, 1)[0])


def test_levelling_puts_the_pitch_back(braking_drives):
    d = braking_drives[0]
    ld, info = level(d, d.meta["vehicle"]["gravity"], "d")
    core = (d["t"] > 1.0) & (d["t"] < d["t"][-1] - 1.0)
    f = d["f_band_x"][core]
    # the encoder reads the car's acceleration: against f it is short by the pitch's gravity (about 4 %)
    assert _gain(d["a_enc"][core], f) < 0.97
    assert abs(_gain(ld["a_enc_level"][core], f) - 1.0) < 0.005          # measured 0.9995 on iim42652
    assert info["pitch_rms_deg"] > 0.3 and info["correction_rms"] > 0.05


def test_calibrate_level_gyro_fits_the_sensor_not_the_car(braking_drives):
    train, test = braking_drives[:1], braking_drives[1:]
    plain = calibrate(train, trainers=("linear",), reference="encoder", test=test)
    lev = calibrate(train, trainers=("linear",), reference="encoder", test=test, level="gyro")
    assert plain.models["linear"].coef[0, 0] < 0.97                     # the car's pitch as a "scale"
    assert abs(lev.models["linear"].coef[0, 0] - 1.0) < 0.01            # a perfect part's gain
    assert lev.rows[0]["scored_against"] == "f_band" and plain.rows[0]["scored_against"] == "a_band"
    assert lev.info["level"]["method"] == "gyro" and len(lev.info["level"]["train"]) == 1
    assert "LEVELLED" in lev.table() and "LEVELLED" not in plain.table()


def test_level_needs_the_encoder_reference(braking_drives, tmp_path, capsys):
    p = tmp_path / "a.parquet"
    braking_drives[0].save(p)
    rc = main(["calibrate", str(p), "--reference", "truth", "--level", "gyro", "--trainer", "linear",
               "--quiet"])
    err = [x for x in capsys.readouterr()[1].strip().splitlines() if x]
    assert rc == 2 and len(err) == 1 and "--level" in err[0], err


def test_level_needs_a_gyro(braking_drives, tmp_path, capsys):
    d = braking_drives[0]
    p = tmp_path / "nogyro.parquet"
    Drive({k: v for k, v in d.columns.items() if not k.startswith("w_raw_")}, dict(d.meta)).save(p)
    rc = main(["calibrate", str(p), "--reference", "encoder", "--level", "gyro", "--trainer", "linear",
               "--quiet"])
    err = [x for x in capsys.readouterr()[1].strip().splitlines() if x]
    assert rc == 2 and len(err) == 1 and "nogyro.parquet" in err[0] and "w_raw_y" in err[0], err
