"""C2 spline fit of a ReferencePath and its resampling at the physics rate.

The truth stage needs position, velocity and acceleration of the vehicle reference
point and yaw, yaw rate and yaw acceleration, all continuous: a cubic spline is C2,
so its second derivative (the acceleration that enters the specific force) is
continuous and piecewise linear (de Boor, *A Practical Guide to Splines*, ch. IV).

Two fits, chosen by the sample spacing of the path or explicitly:

* ``interpolate`` -- not-a-knot cubic interpolation (``scipy.interpolate.CubicSpline``):
  exact for the analytic manoeuvres (sampled finely), error O(h^4) in position.
* ``smooth`` -- penalised cubic smoothing spline (``make_smoothing_spline``, Reinsch
  1967 / Wahba 1990) with the penalty chosen by generalized cross-validation unless
  ``lam`` is given: for coarse, step-wise recorded paths (highway-env at 15 Hz with
  discrete acceleration steps) whose raw second differences would be noise.

Default (``method="auto"``): interpolate when the median sample spacing is at most
``AUTO_MAX_DT`` (20 ms) or when the path says it is already C2-smoothed (a
``meta["smoothing"]`` entry, as :mod:`accelcal.sim.path.smoothing` writes for highway-env paths:
smoothing twice would only add lag), smooth otherwise. A path may force a choice
through ``meta["spline"] = {"method": "interpolate"|"smooth", "lam": float}``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline, make_smoothing_spline

from accelcal.core.errors import BadInput
from accelcal.sim.path.reference import ReferencePath

AUTO_MAX_DT = 0.02
METHODS = ("auto", "interpolate", "smooth")


@dataclass(frozen=True)
class PathSpline:
    """Splines x(t), y(t), heading(t) of a reference path on [0, duration]."""

    x: object
    y: object
    heading: object
    duration: float
    method: str
    lam: dict

    def sample(self, t: np.ndarray) -> "PathSamples":
        t = np.asarray(t, dtype=float)
        ev = lambda s, nu: np.asarray(s(t, nu), dtype=float)  # noqa: E731
        pos = np.stack([ev(self.x, 0), ev(self.y, 0)], axis=1)
        vel = np.stack([ev(self.x, 1), ev(self.y, 1)], axis=1)
        acc = np.stack([ev(self.x, 2), ev(self.y, 2)], axis=1)
        return PathSamples(t, pos, vel, acc, ev(self.heading, 0), ev(self.heading, 1), ev(self.heading, 2))


@dataclass(frozen=True)
class PathSamples:
    """The spline and its derivatives at times ``t`` (world frame, planar)."""

    t: np.ndarray
    pos: np.ndarray       # (N, 2) m
    vel: np.ndarray       # (N, 2) m/s
    acc: np.ndarray       # (N, 2) m/s^2
    yaw: np.ndarray       # (N,) rad
    yaw_rate: np.ndarray  # (N,) rad/s
    yaw_acc: np.ndarray   # (N,) rad/s^2

    @property
    def speed(self) -> np.ndarray:
        return np.hypot(self.vel[:, 0], self.vel[:, 1])

    def body_velocity(self) -> tuple[np.ndarray, np.ndarray]:
        """(u, w): forward and leftward velocity of the reference point in the body frame."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return c * self.vel[:, 0] + s * self.vel[:, 1], -s * self.vel[:, 0] + c * self.vel[:, 1]

    def body_acceleration(self) -> tuple[np.ndarray, np.ndarray]:
        """(a_x, a_y): acceleration of the reference point resolved in the body axes."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return c * self.acc[:, 0] + s * self.acc[:, 1], -s * self.acc[:, 0] + c * self.acc[:, 1]


def fit(ref: ReferencePath, method: str | None = None, lam: float | None = None) -> PathSpline:
    """Fit C2 cubic splines to a validated reference path (see the module docstring)."""
    opts = ref.meta.get("spline", {}) if isinstance(ref.meta, dict) else {}
    if not isinstance(opts, dict):
        raise BadInput(f"meta 'spline' must be a table, got {opts!r}", source="reference path", field="spline")
    method = method or opts.get("method", "auto")
    lam = lam if lam is not None else opts.get("lam")
    if method not in METHODS:
        raise BadInput(f"spline method {method!r} is not one of {', '.join(METHODS)}", field="spline.method")
    if lam is not None and not (isinstance(lam, (int, float)) and np.isfinite(lam) and lam >= 0):
        raise BadInput(f"spline lam {lam!r} must be a finite number >= 0", field="spline.lam")
    t = np.asarray(ref.t, dtype=float)
    if method == "auto":
        presmoothed = isinstance(ref.meta, dict) and "smoothing" in ref.meta
        fine = float(np.median(np.diff(t))) <= AUTO_MAX_DT
        method = "interpolate" if (fine or presmoothed) else "smooth"
    series = {"x": np.asarray(ref.x, float), "y": np.asarray(ref.y, float), "heading": np.asarray(ref.heading, float)}
    fitted, lams = {}, {}
    for name, v in series.items():
        if method == "interpolate" or np.ptp(v) == 0.0:
            fitted[name] = CubicSpline(t, v, bc_type="not-a-knot")
            lams[name] = 0.0
        else:
            spl = make_smoothing_spline(t, v, lam=lam)
            fitted[name] = spl
            lams[name] = float(lam) if lam is not None else float("nan")  # nan: chosen by GCV
    return PathSpline(fitted["x"], fitted["y"], fitted["heading"], float(t[-1] - t[0]), method,
                      {k: (None if np.isnan(v) else v) for k, v in lams.items()})


def physics_times(duration: float, hz: float) -> np.ndarray:
    """Sample instants ``k / hz`` for k = 0 .. floor(duration * hz) (integer-exact, no drift)."""
    if not (np.isfinite(hz) and hz > 0):
        raise BadInput(f"physics rate {hz!r} Hz must be a positive number", field="physics_hz")
    n = int(np.floor(duration * hz + 1e-9)) + 1
    return np.arange(n, dtype=float) / hz
