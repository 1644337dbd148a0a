"""Attitude-aided levelling of the encoder reference (``calibrate --reference encoder --level gyro``).

The encoder measures the car's acceleration along the road; the accelerometer reads the specific
force, which in the body frame is that plus gravity through the body's pitch theta (z-y-x Euler
angles, nose down positive; :mod:`accelcal.sim.vehicle.attitude`)::

    f_x = a_x - g sin(theta)

A calibration trained on ``a_enc`` therefore absorbs the car's pitch under braking and acceleration
as a "scale error" of the sensor (4.7 % on this car's 2.7 deg/g of pitch). Where the part has a gyro,
the pitch's changes are the integral of its y rate (theta' = w_y for small roll; Titterton & Weston,
*Strapdown Inertial Navigation Technology*, 2nd ed., 2004, eq. 3.52 with phi = 0), and the reference
becomes an estimate of the specific force the sensor should read::

    f_ref = a_enc - g sin(theta_hat),   theta_hat = HP[ integral of (w_y - mean w_y) dt ]

``mean w_y`` removes the gyro's turn-on bias (a car's pitch comes back: its mean rate over a drive
is the grade change over the drive's length, 1e-4 rad/s on a 5 % hill over 60 s), and the leaky
integrator HP (first-order, time constant :data:`TAU_S`: theta_k = a theta_(k-1) + dt w_k,
a = exp(-dt / tau)) stops the remaining bias from ramping, at the price of forgetting an attitude held
longer than tau: a steady grade stays in the reference, as it stays in the encoder. The drive's
calibration is then trained on ``f_ref`` and scored against the specific force (``f_band_x``): with
levelling the reference is a specific force, not a kinematic acceleration.
"""
from __future__ import annotations

import math

import numpy as np
from scipy import signal

from accelcal.core.drive import Drive
from accelcal.core.errors import BadInput

from accelcal.calib.protocol import LEVEL_COLUMN

LEVELS = ("none", "gyro")
#: seconds: the pitch integrator's memory; a braking or an acceleration lasts 2-6 s, a 1 deg/s turn-on bias
#: left after the mean is removed holds it at 1 deg x (tau / 1 s) at worst
TAU_S = 10.0
#: the levelled reference's column (``a_enc`` with gravity through the gyro's pitch added)
COLUMN = LEVEL_COLUMN


def check_level(level) -> str:
    if level not in LEVELS:
        raise BadInput(f"level {level!r} is not one of {', '.join(LEVELS)}", field="--level")
    return level


def gyro_pitch(t: np.ndarray, w_y: np.ndarray, tau_s: float = TAU_S) -> np.ndarray:
    """The pitch change (rad) from the y rate ``w_y`` (rad/s) sampled at ``t`` (uniform), its mean removed
    and integrated by the leaky integrator of the module docstring; 0 at the first sample."""
    t = np.asarray(t, dtype=float)
    rate = np.asarray(w_y, dtype=float)
    dt = float(np.median(np.diff(t)))
    a = math.exp(-dt / tau_s)
    rate = rate - rate.mean()
    out = signal.lfilter([dt], [1.0, -a], np.concatenate([[0.0], rate[1:]]))
    return out


def level(drive: Drive, gravity: float, where: str, tau_s: float = TAU_S) -> tuple[Drive, dict]:
    """``drive`` with the column :data:`COLUMN` = a_enc - g sin(theta_hat) added (module docstring), and what
    the levelling did: the RMS of theta_hat (deg) and of the correction (m/s^2). BadInput naming ``where``
    when the drive has no gyro (``w_raw_y``) or no encoder acceleration."""
    if "a_enc" not in drive:
        raise BadInput("column 'a_enc' is missing: --level gyro needs an encoder reference", source=where)
    if "w_raw_y" not in drive:
        # the gyro's output only: the drive's true rate w_true_y is the simulator's truth (issue 37)
        sensor = drive.record.sensor
        part = f"the {sensor.name} preset" if sensor is not None and sensor.name else "its part"
        raise BadInput(f"'gyro' levels the encoder by the gyro's pitch rate (w_raw_y), and this drive has none "
                       f"({part} has no gyro): use --level none, or a part with a gyro (a preset with [gyro] enabled)",
                       source=where, field="--level")
    theta = gyro_pitch(drive["t"], drive["w_raw_y"], tau_s)
    corr = gravity * np.sin(theta)
    cols = dict(drive.columns)
    cols[COLUMN] = np.asarray(drive["a_enc"], dtype=np.float64) - corr
    return (Drive(cols, dict(drive.meta), drive.path),
            {"pitch_rms_deg": float(np.degrees(np.sqrt(np.mean(theta ** 2)))),
             "correction_rms": float(np.sqrt(np.mean(corr ** 2)))})
