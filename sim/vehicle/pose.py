"""The chassis's attitude from z-y-x Euler angles, and a prescribed height and tilt for the kinematic truth.

The angle algebra (:func:`quat_zyx`, :func:`body_rates`) serves both prescriptions of the kinematic
truth (:mod:`accelcal.sim.vehicle.truth`): the rigid car on the road's surface (grade and banking)
and a pose given from outside, :class:`BodyPose`: a trajectory file's height, roll and pitch
(:mod:`accelcal.sim.trajectory`), moved to the chassis origin, that the chassis follows instead of
riding level at its centre-of-mass height. Its samples are interpolated by not-a-knot cubic
splines, C2 as the plan's (:mod:`accelcal.sim.path.spline`), whatever the sample spacing: the
plan's smoothing spline for coarse paths (penalty by generalized cross-validation) is for
step-wise recorded positions, and on a smooth tilt it can remove the tilt itself (a dynamic
slalom's roll, 0.043 rad RMS, sampled at 10 Hz: the GCV fit was 0.042 rad RMS off at its own
knots; the interpolant 6e-6 off between them), which would drop the pose again.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from accelcal.core.errors import BadInput


def quat_zyx(yaw, pitch, roll) -> np.ndarray:
    """World-from-body quaternions (w, x, y, z) of z-y-x Euler angles (Diebel 2006, eq. 297)."""
    cy, sy = np.cos(0.5 * yaw), np.sin(0.5 * yaw)
    cp, sp = np.cos(0.5 * pitch), np.sin(0.5 * pitch)
    cr, sr = np.cos(0.5 * roll), np.sin(0.5 * roll)
    return np.stack([cy * cp * cr + sy * sp * sr, cy * cp * sr - sy * sp * cr,
                     cy * sp * cr + sy * cp * sr, sy * cp * cr - cy * sp * sr], axis=1)


def body_rates(roll, pitch, d_roll, d_pitch, d_yaw, dd_roll, dd_pitch, dd_yaw):
    """Body angular velocity and acceleration of z-y-x Euler angles and their derivatives.

    omega = (phi' - psi' s_theta, theta' c_phi + psi' c_theta s_phi, -theta' s_phi + psi' c_theta c_phi)
    (Diebel 2006, eq. 301 transposed to body rates); alpha is its time derivative term by term (the
    body-frame derivative of omega equals its inertial derivative, since omega x omega = 0)."""
    sf, cf, st, ct = np.sin(roll), np.cos(roll), np.sin(pitch), np.cos(pitch)
    w = np.stack([d_roll - d_yaw * st, d_pitch * cf + d_yaw * ct * sf, -d_pitch * sf + d_yaw * ct * cf], axis=1)
    a = np.stack([
        dd_roll - dd_yaw * st - d_yaw * d_pitch * ct,
        dd_pitch * cf - d_pitch * d_roll * sf + dd_yaw * ct * sf - d_yaw * d_pitch * st * sf + d_yaw * d_roll * ct * cf,
        -dd_pitch * sf - d_pitch * d_roll * cf + dd_yaw * ct * cf - d_yaw * d_pitch * st * cf - d_yaw * d_roll * ct * sf,
    ], axis=1)
    return w, a


@dataclass(frozen=True)
class PoseSamples:
    """A :class:`BodyPose` and its first two time derivatives at times ``t``: each a (value, d/dt, d2/dt2)."""

    z: tuple
    roll: tuple
    pitch: tuple


@dataclass(frozen=True)
class BodyPose:
    """The chassis origin's height ``z`` (m, world, up) and the chassis's ``roll``, ``pitch`` (rad, z-y-x)
    at the reference path's instants ``t`` (s, the path's clock): what the kinematic truth prescribes
    in place of a level car at its centre-of-mass height."""

    t: np.ndarray
    z: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray

    def validate(self, source: str = "pose") -> "BodyPose":
        n = len(self.t)
        for name in ("t", "z", "roll", "pitch"):
            a = np.asarray(getattr(self, name))
            if a.shape != (n,) or not np.isfinite(a).all():
                raise BadInput(f"{name!r} must be {n} finite numbers", source=source)
        return self

    def sha256(self) -> str:
        """A hash of the arrays (float64 bytes): the truth cache's key holds it."""
        h = hashlib.sha256()
        for k in ("t", "z", "roll", "pitch"):
            h.update(k.encode())
            h.update(np.ascontiguousarray(getattr(self, k), dtype=np.float64).tobytes())
        return h.hexdigest()

    def sample(self, t: np.ndarray) -> PoseSamples:
        """The interpolating splines (module docstring) and their derivatives at ``t``."""
        t = np.asarray(t, dtype=float)
        out = {}
        for name in ("z", "roll", "pitch"):
            s = CubicSpline(self.t, np.asarray(getattr(self, name), dtype=float), bc_type="not-a-knot")
            out[name] = tuple(np.asarray(s(t, nu), dtype=float) for nu in (0, 1, 2))
        return PoseSamples(**out)
