"""The reference path: what a scenario hands to the vehicle/truth stage.

A scenario (highway-env, or a canonical manoeuvre) produces the planar path of
the ego vehicle's reference point (rear-axle-free "vehicle origin", at road
level) sampled at the recording rate. The truth stage fits it with C2 splines
and resamples it at the physics rate, so the samples here may be coarse
(15 Hz from highway-env) but must be physically plausible: no NaN, no jumps.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from accelcal.core.errors import BadInput


@dataclass(frozen=True)
class ReferencePath:
    """Planar ego path in the world frame (x east, y north, z up).

    Attributes
    ----------
    t : (n,) s, strictly increasing, starting at 0.
    x, y : (n,) m, vehicle reference point.
    heading : (n,) rad, yaw of the vehicle body, unwrapped (continuous).
    speed : (n,) m/s, forward speed (>= 0).
    meta : JSON-serializable extras: scenario name, env id, seed, lane changes,
        other traffic trajectories, road polylines, ... (carried into the drive file).
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    meta: dict = field(default_factory=dict)

    def validate(self, source: str = "reference path") -> "ReferencePath":
        n = len(self.t)
        for name in ("t", "x", "y", "heading", "speed"):
            a = np.asarray(getattr(self, name))
            if a.ndim != 1 or len(a) != n:
                raise BadInput(f"{name!r} has shape {a.shape}, expected ({n},)", source=source)
            if not np.isfinite(a).all():
                i = int(np.argmax(~np.isfinite(a)))
                raise BadInput(f"{name!r} has a non-finite value at sample {i}", source=source)
        if n < 4:
            raise BadInput(f"has {n} samples; at least 4 are needed for a C2 spline", source=source)
        dt = np.diff(self.t)
        if (dt <= 0).any():
            i = int(np.argmax(dt <= 0))
            raise BadInput(f"time is not strictly increasing at sample {i + 1} "
                           f"({self.t[i]!r} -> {self.t[i + 1]!r})", source=source)
        if (np.asarray(self.speed) < -1e-9).any():
            i = int(np.argmax(np.asarray(self.speed) < -1e-9))
            raise BadInput(f"'speed' is negative ({self.speed[i]!r}) at sample {i}", source=source)
        # A jump: displacement far beyond what the recorded speed allows in one step.
        step = np.hypot(np.diff(self.x), np.diff(self.y))
        allowed = (np.maximum(self.speed[:-1], self.speed[1:]) + 5.0) * dt * 2.0 + 0.05
        if (step > allowed).any():
            i = int(np.argmax(step > allowed))
            raise BadInput(f"position jumps {step[i]:.2f} m between samples {i} and {i + 1} "
                           f"(speed {self.speed[i]:.2f} m/s, dt {dt[i]:.3f} s)", source=source)
        dh = np.abs(np.diff(self.heading))
        if (dh > np.pi / 2).any():
            i = int(np.argmax(dh > np.pi / 2))
            raise BadInput(f"'heading' jumps {dh[i]:.2f} rad between samples {i} and {i + 1}; "
                           "heading must be unwrapped", source=source)
        return self

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])
