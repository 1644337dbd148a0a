"""A recorded track (a real drive's fused pose) as a reference path: plan, speed and road grade.

What ``accelcal twin`` (:mod:`accelcal.real.twin`) hands to the same truth stage a scenario uses: the
sensor's track in a local east-north-up frame (``e, n, u`` m at the recording's instants, e.g. comma2k19's
global pose taken into the ENU frame of its first fix) becomes

* the plan: ``e(t), n(t)`` each fitted by a cubic smoothing spline (Reinsch 1967; scipy
  ``make_smoothing_spline``) with the penalty ``lam = tau^4 / dt`` of time scale ``tau = tau_s``, as
  :func:`accelcal.sim.path.smoothing.smooth_path` smooths a highway-env run (a zero-phase low-pass of
  gain ``1 / (1 + (w tau)^4)``, Wahba 1990, ch. 1): C2, so its second derivative, the acceleration in the
  specific force, is continuous. The sensor's track is moved back to the chassis origin by the lever arm
  turned with the heading (the vehicle's ``imu`` site, as :func:`accelcal.sim.trajectory.reference_path`
  does), so the simulated sensor site rides the recorded track;
* the speed: ``|d(e, n)/dt|`` of that spline, and the heading its tangent ``atan2(dn, de)``; below
  ``LOW_SPEED`` (m/s) the tangent is ill-defined and the heading blends (smoothstep) into the nearest
  moving instant's tangent, or a given yaw, as the highway-env paths blend into the body heading;
* the road's grade (rise/run along the horizontal arc length s): ``u`` against s, corrected for the
  tangent plane's drop below the ellipsoid, ``h = u + d^2 / (2 R)`` (a sphere of radius R = 6371 km,
  d the horizontal distance from the frame's origin: the sagitta, from memory; 0.18 m over 1.5 km), fitted
  by a cubic smoothing spline of spatial scale ``grade_scale_m`` and written as the scenario road's grade
  table (:class:`accelcal.sim.path.road.RoadSpec`, rows every ``grade_step_m`` m, smootherstep between
  rows), so the truth stage climbs the recorded hills as it climbs a scenario's ``[road]`` grade.

The path is sampled on a uniform grid of ``SAMPLE_DT`` and marked C2-smoothed already (``meta
["smoothing"]``), so :func:`accelcal.sim.path.spline.fit` interpolates it rather than smoothing twice.
``lead_s`` extends it back before the track's first instant with the plan's own spline (the sensor
closes its first output block that long after the physics start, :mod:`accelcal.sim.trajectory`), so
a drive shifted back by ``lead_s`` has its first row at the track's first instant.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import make_smoothing_spline

from accelcal.core.errors import BadInput
from accelcal.sim.path.reference import ReferencePath
from accelcal.sim.path.road import RoadSpec

#: Grid step of the path handed to the truth (s): the plan spline is smooth on tau_s >> this.
SAMPLE_DT = 0.02
#: m/s: the heading blends from the held/given heading to the path tangent across this band.
LOW_SPEED = (0.3, 1.0)
#: Mean Earth radius (m), for the tangent plane's drop below the surface (IUGG mean radius, from memory).
EARTH_RADIUS_M = 6371000.0
#: Defaults (see PathOptions).
#: Chosen on the comma2k19 example minute (tests/test_twin.py): tau 0.05/0.1/0.15/0.25/0.5 s gave the
#: twin's 1 Hz f_x against the pose's f_ref a correlation of 0.993/0.988/0.978/0.952/0.882 and a path RMS of
#: 0.027/0.022/0.03/0.095/0.40 m; the height scale 40/15/5/3/2 m gave f_z 0.56/0.75/0.88/0.94/0.95 (tau 0.1 s).
#: The pose is already an INS/GNSS fusion (smooth), so little smoothing is needed; 3 m is about three
#: 20 Hz pose samples at the minute's 17 m/s.
DEFAULT_TAU_S = 0.1
DEFAULT_GRADE_SCALE_M = 3.0
DEFAULT_GRADE_STEP_M = 2.0


@dataclass(frozen=True)
class PathOptions:
    """How a recorded track becomes a path: ``tau_s`` the plan's smoothing time scale (s; its -6 dB
    point is ``1 / (2 pi tau_s)``: 1.6 Hz at the default 0.1 s, above the 1 Hz band a car's manoeuvres
    and a 1 Hz comparison need, below the 20 Hz pose's steps); ``grade_scale_m`` the
    height profile's smoothing length (m, the same form in distance); ``grade_step_m`` the grade
    table's row spacing (m); ``grade`` False for a level road (the plan alone)."""

    tau_s: float = DEFAULT_TAU_S
    grade_scale_m: float = DEFAULT_GRADE_SCALE_M
    grade_step_m: float = DEFAULT_GRADE_STEP_M
    grade: bool = True

    def __post_init__(self):
        for name in ("tau_s", "grade_scale_m", "grade_step_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise BadInput(f"must be a positive number, got {v!r}", source="PathOptions", field=name)


def _smooth(x: np.ndarray, y: np.ndarray, scale: float):
    """Cubic smoothing spline of y(x) with penalty ``scale^4 / dx`` (module docstring); x strictly increasing."""
    dx = float(np.median(np.diff(x)))
    return make_smoothing_spline(x, y, lam=scale ** 4 / dx)


def _blend_heading(tangent: np.ndarray, speed: np.ndarray, yaw: np.ndarray | None) -> np.ndarray:
    """The tangent where moving; where slow, the nearest moving instant's tangent (or ``yaw``), smoothstep blended."""
    moving = speed >= LOW_SPEED[1]
    if yaw is not None:
        held = np.asarray(yaw, dtype=float)
    elif moving.any():
        idx = np.flatnonzero(moving)
        near = idx[np.clip(np.searchsorted(idx, np.arange(len(speed))), 0, len(idx) - 1)]
        prev = idx[np.clip(np.searchsorted(idx, np.arange(len(speed)), side="right") - 1, 0, len(idx) - 1)]
        pick = np.where(np.abs(prev - np.arange(len(speed))) <= np.abs(near - np.arange(len(speed))), prev, near)
        held = tangent[pick]
    else:
        held = np.zeros_like(tangent)  # never moving and no yaw given: the heading is arbitrary
    tangent = held + (tangent - held + np.pi) % (2 * np.pi) - np.pi
    w = np.clip((speed - LOW_SPEED[0]) / (LOW_SPEED[1] - LOW_SPEED[0]), 0.0, 1.0)
    w = w * w * (3 - 2 * w)
    return np.unwrap(w * tangent + (1 - w) * held)


def grade_table(s: np.ndarray, h: np.ndarray, opts: PathOptions) -> tuple[tuple[float, float], ...]:
    """``(distance m, grade)`` rows of the height profile ``h(s)`` (s non-decreasing; repeated s at a stop)."""
    s_u, first = np.unique(s, return_index=True)
    if len(s_u) < 4 or s_u[-1] - s_u[0] < 2 * opts.grade_step_m:
        return ()   # the car hardly moved: no grade to take (a level road)
    grid = np.arange(s_u[0], s_u[-1] + 1e-9, 1.0)
    hg = np.interp(grid, s_u, np.asarray(h, dtype=float)[first])
    spl = _smooth(grid, hg, opts.grade_scale_m)
    rows = np.arange(s_u[0], s_u[-1] + 1e-9, opts.grade_step_m)
    g = spl.derivative(1)(rows)
    return tuple((float(a), float(b)) for a, b in zip(rows, g))


def reference_from_track(t: np.ndarray, e: np.ndarray, n: np.ndarray, u: np.ndarray, *,
                         lever_arm: tuple[float, float, float], lead_s: float = 0.0, yaw: np.ndarray | None = None,
                         opts: PathOptions = PathOptions(), name: str = "recorded track",
                         meta: dict | None = None) -> tuple[ReferencePath, float]:
    """The reference path of a recorded sensor track (module docstring) and its time origin on the
    track's clock (``t[0] - lead_s``). ``t`` strictly increasing (s), ``e, n, u`` (m) the sensor's ENU
    position, ``yaw`` (rad, optional) its heading for the slow parts, ``lever_arm`` the vehicle's imu site
    from the chassis origin (m, chassis frame)."""
    t = np.asarray(t, dtype=float)
    t0, t1 = float(t[0]), float(t[-1])
    se, sn = _smooth(t, np.asarray(e, float), opts.tau_s), _smooth(t, np.asarray(n, float), opts.tau_s)
    k = int(math.ceil((t1 - t0 + lead_s) / SAMPLE_DT - 1e-9))
    grid = np.linspace(t0 - lead_s, t1, k + 1)
    ve, vn = se.derivative(1)(grid), sn.derivative(1)(grid)
    speed = np.hypot(ve, vn)
    yaw_g = None if yaw is None else np.interp(grid, t, np.unwrap(np.asarray(yaw, float)))
    heading = _blend_heading(np.arctan2(vn, ve), speed, yaw_g)
    # chassis origin = sensor less the lever arm turned by the heading (level: the plan's part)
    c, s = np.cos(heading), np.sin(heading)
    lx, ly = float(lever_arm[0]), float(lever_arm[1])
    x = se(grid) - (c * lx - s * ly)
    y = sn(grid) - (s * lx + c * ly)
    info = {"method": "cubic smoothing spline of the sensor's e(t), n(t) (scipy make_smoothing_spline)",
            "tau_s": float(opts.tau_s), "lam": float(opts.tau_s ** 4 / float(np.median(np.diff(t)))),
            "heading": f"path tangent; below {LOW_SPEED[1]:g} m/s blends into "
                       + ("the recorded yaw" if yaw is not None else "the nearest moving instant's tangent"),
            "lever_arm": "sensor track moved to the chassis origin by the imu site's offset turned with the heading",
            "max_deviation_m": float(np.max(np.hypot(se(t) - e, sn(t) - n)))}
    surface = {}
    if opts.grade:
        # the road's distance is the chassis's arc length from the path's start (the truth stage's s,
        # accelcal.sim.vehicle.truth); the sensor rides lever_arm[0] ahead of the chassis along it
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))]) + lx
        ug = np.interp(grid, t, np.asarray(u, float))
        d2 = (se(grid) - float(e[0])) ** 2 + (sn(grid) - float(n[0])) ** 2
        h = ug + d2 / (2.0 * EARTH_RADIUS_M)
        rows = grade_table(arc, h, opts)
        spec = RoadSpec(grade=rows)
        surface = {} if spec.is_flat else {"surface": spec.to_dict()}
        info["grade"] = {"source": "height u along the horizontal arc length, tangent-plane drop corrected",
                         "scale_m": float(opts.grade_scale_m), "step_m": float(opts.grade_step_m),
                         "rows": len(rows), "min": min((g for _, g in rows), default=0.0),
                         "max": max((g for _, g in rows), default=0.0)}
    else:
        info["grade"] = {"source": "none: a level road"}
    full = {"scenario": name, **(meta or {}), "smoothing": info, "spline": {"method": "interpolate"}, **surface}
    ref = ReferencePath(grid - grid[0], x, y, heading, speed, full).validate(name)
    return ref, t0 - lead_s
