"""Canonical test manoeuvres as reference paths (usable wherever a scenario name is).

Kinds (``build(kind, duration, params, seed)``; defaults in :data:`DEFAULTS`):

* ``static`` -- the car at rest (Allan-variance recordings).
* ``skidpad`` -- steady-state circular driving at constant radius and speed, the
  constant-radius method of ISO 4138 (default R = 40 m, v = 12 m/s: 3.6 m/s^2).
* ``brake`` -- straight cruise at ``v0`` (25 m/s), then constant deceleration
  ``decel`` to rest, then standstill. The deceleration is entered and left with a
  jerk-limited ramp (``jerk``), as a real brake pressure build-up does.
* ``accel-brake`` -- repeated 0 -> 100 -> 0 km/h cycles (accelerate, hold, brake, stand).
* ``stop-and-go`` -- seeded drive cycles: each phase drives from the current speed to a new target
  speed (uniform in ``v_min`` .. ``v_max``, or a stop with probability ``stop_prob``) at an
  acceleration or braking level drawn uniformly in ``accel_min`` .. ``accel_max`` /
  ``decel_min`` .. ``decel_max`` (jerk-limited at ``jerk``), then cruises
  (``cruise_min`` .. ``cruise_max`` s) or stands (``stand_min`` .. ``stand_max`` s). Every level is
  drawn per phase from the drive's ``seed``, so two seeds are two different drives, and the last
  part of a drive is not a repeat of its first. Defaults: 20-110 km/h, accelerating at
  0.8-3.5 m/s^2, braking at 0.8-7 m/s^2 (7.5 m/s^2 is the hardest stop the dynamic car makes
  without locking a wheel, scenarios/brake.toml), 40 % of the phases a stop.
* ``slalom`` -- constant speed along a sinusoid through cones spaced ``spacing`` m
  (ISO 3888-style spacing 18 m), lateral amplitude ``amplitude``.
* ``lane-change`` -- straight highway driving with smooth (raised-cosine) lane changes
  of ``lane_width`` every ``period`` s; a synthetic stand-in for highway-env lane changes.

Paths are sampled at ``rate`` (100 Hz); the heading is the path tangent (no
sideslip at the reference point). The manoeuvres are deterministic; ``stop-and-go`` draws its
phases from ``seed`` (its own stream, :data:`_CYCLES_TAG`), the others accept it for a uniform
scenario interface; all record it in the metadata.
"""
from __future__ import annotations

import math

import numpy as np

from accelcal.core.errors import BadInput
from accelcal.sim.path.reference import ReferencePath

KINDS = ("static", "skidpad", "brake", "accel-brake", "stop-and-go", "slalom", "lane-change")
DEFAULTS: dict[str, dict] = {
    "static": {"duration": 60.0, "heading": 0.0},
    "skidpad": {"duration": 60.0, "radius": 40.0, "speed": 12.0, "direction": 1.0},
    "brake": {"v0": 25.0, "decel": 6.0, "jerk": 30.0, "cruise": 3.0, "stand": 2.0},
    "accel-brake": {"duration": 60.0, "vmax": 100.0 / 3.6, "accel": 2.5, "decel": 4.0, "jerk": 10.0,
                    "hold": 2.0, "stand": 2.0},
    "stop-and-go": {"duration": 180.0, "v_min": 20.0 / 3.6, "v_max": 110.0 / 3.6, "accel_min": 0.8,
                    "accel_max": 3.5, "decel_min": 0.8, "decel_max": 7.0, "jerk": 10.0, "cruise_min": 1.0,
                    "cruise_max": 6.0, "stand_min": 1.0, "stand_max": 4.0, "stop_prob": 0.4},
    "slalom": {"duration": 40.0, "speed": 15.0, "spacing": 18.0, "amplitude": 1.0, "lead_in": 30.0},
    "lane-change": {"duration": 60.0, "speed": 25.0, "lane_width": 4.0, "period": 10.0, "change_s": 4.0},
}
RATE_HZ = 100.0
#: The stop-and-go phase draws: SeedSequence([_CYCLES_TAG, seed]), a stream of its own (an arbitrary
#: 32-bit constant like the tags of accelcal.sim.seeds, distinct from all of them).
_CYCLES_TAG = 0x43594C45
#: Smallest speed change of a stop-and-go phase (m/s): a target closer to the current speed is
#: drawn again, so that every phase accelerates or brakes measurably.
_MIN_DV = 2.0


def build(kind: str, duration: float | None = None, params: dict | None = None, seed: int = 0) -> ReferencePath:
    """Build the reference path of a canonical manoeuvre; BadInput on unknown kind or parameter."""
    if kind not in KINDS:
        raise BadInput(f"unknown manoeuvre {kind!r} (known: {', '.join(KINDS)})", field="scenario")
    p = dict(DEFAULTS[kind])
    for k, v in (params or {}).items():
        if k not in p:
            raise BadInput(f"unknown parameter {k!r} for manoeuvre {kind!r} (known: {', '.join(sorted(p))})",
                           field=f"params.{k}")
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
            raise BadInput(f"parameter {k!r} of {kind!r} must be a finite number, got {v!r}", field=f"params.{k}")
        p[k] = float(v)
    if duration is not None:
        if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
            raise BadInput(f"duration {duration!r} must be a positive number of seconds", field="duration")
    for k, v in p.items():
        if k not in ("direction", "heading") and v < 0:
            raise BadInput(f"parameter {k!r} of {kind!r} must be >= 0, got {v!r}", field=f"params.{k}")
    builder = _BUILDERS[kind]
    # only stop-and-go draws from the seed; the others are the same path for every seed
    t, x, y, heading, speed, events = builder(p, duration, seed) if kind in _SEEDED else builder(p, duration)
    meta = {"scenario": kind, "source": "manoeuvre", "manoeuvre": {"kind": kind, "params": p},
            "seed": int(seed), "events": events, "rate_hz": RATE_HZ}
    return ReferencePath(t, x, y, heading, speed, meta).validate(f"manoeuvre {kind!r}")


# -- builders ------------------------------------------------------------------

def _times(duration: float) -> np.ndarray:
    n = int(round(duration * RATE_HZ)) + 1
    return np.arange(n) / RATE_HZ


def _static(p, duration):
    t = _times(duration or p["duration"])
    z = np.zeros_like(t)
    return t, z, z.copy(), np.full_like(t, p["heading"]), z.copy(), []


def _skidpad(p, duration):
    R, v, sgn = p["radius"], p["speed"], 1.0 if p["direction"] >= 0 else -1.0
    if R <= 0 or v <= 0:
        raise BadInput(f"skidpad needs radius > 0 and speed > 0, got {R}, {v}", field="params")
    t = _times(duration or p["duration"])
    ang = sgn * v / R * t
    # Start at the origin heading east; the centre is R to the left (sgn > 0) or right.
    x = R * np.sin(np.abs(ang))
    y = sgn * R * (1.0 - np.cos(ang))
    return t, x, y, ang, np.full_like(t, v), [{"t": 0.0, "kind": "skidpad", "radius": R, "speed": v}]


def _profile(accel_fn_pieces, duration):
    """Integrate a piecewise-linear acceleration (list of (t, a) knots) to v(t), s(t) exactly."""
    kt = np.array([k[0] for k in accel_fn_pieces])
    ka = np.array([k[1] for k in accel_fn_pieces])
    t = _times(duration)
    a = np.interp(t, kt, ka)
    # exact integration of a piecewise-linear a on a grid that contains every knot
    grid = np.union1d(t, kt[(kt > 0) & (kt < t[-1])])
    ag = np.interp(grid, kt, ka)
    dg = np.diff(grid)
    vg = np.concatenate([[0.0], np.cumsum(0.5 * (ag[1:] + ag[:-1]) * dg)])
    sg = np.concatenate([[0.0], np.cumsum(vg[:-1] * dg + dg ** 2 * (2 * ag[:-1] + ag[1:]) / 6.0)])
    return t, a, np.interp(t, grid, vg), np.interp(t, grid, sg)


def _straight_line(knots, total: float, events: list) -> tuple:
    """A straight-line drive along the acceleration profile ``knots`` (never reversing): (t, s, y, z, v,
    the events inside the drive)."""
    t, a, v, s = _profile(knots, total)
    v = np.maximum(v, 0.0)
    s = np.maximum.accumulate(s)
    z = np.zeros_like(t)
    return t, s, z, z.copy(), v, [e for e in events if e["t"] <= total]


def _ramp_knots(t0, a_from, a_to, jerk):
    dt = abs(a_to - a_from) / jerk if jerk > 0 else 0.0
    return [(t0, a_from), (t0 + dt, a_to)], dt


def _brake(p, duration):
    v0, dec, jerk = p["v0"], p["decel"], p["jerk"]
    if v0 <= 0 or dec <= 0 or jerk <= 0:
        raise BadInput("brake needs v0 > 0, decel > 0 and jerk > 0", field="params")
    tr = dec / jerk
    # speed lost in the two ramps is dec*tr (half each), the constant phase loses the rest
    t_const = (v0 - dec * tr) / dec
    if t_const < 0:
        raise BadInput(f"brake: decel {dec} with jerk {jerk} cannot stop from {v0} m/s", field="params")
    t1 = p["cruise"]
    t_stop = t1 + 2 * tr + t_const
    natural = t_stop + p["stand"]
    if duration is not None and duration < t_stop:
        raise BadInput(f"brake from {v0} m/s at {dec} m/s^2 needs at least {t_stop:.2f} s, got {duration}",
                       field="duration")
    total = duration or natural
    knots = [(0.0, 0.0), (t1, 0.0), (t1 + tr, -dec), (t1 + tr + t_const, -dec), (t_stop, 0.0), (total + 1, 0.0)]
    t, a, v, s = _profile(knots, total)
    v = v + v0
    s = s + v0 * t
    v = np.maximum(v, 0.0)
    s = np.maximum.accumulate(s)
    z = np.zeros_like(t)
    events = [{"t": t1, "kind": "brake_start", "decel": dec}, {"t": t1 + tr, "kind": "brake_steady"},
              {"t": t1 + tr + t_const, "kind": "brake_release"}, {"t": t_stop, "kind": "stop"}]
    return t, s, z, z.copy(), v, events


def _accel_brake(p, duration):
    vmax, acc, dec, jerk = p["vmax"], p["accel"], p["decel"], p["jerk"]
    if min(vmax, acc, dec, jerk) <= 0:
        raise BadInput("accel-brake needs vmax, accel, decel, jerk > 0", field="params")
    total = duration or p["duration"]
    knots, events, t0 = [(0.0, 0.0)], [], p["stand"]
    knots.append((t0, 0.0))
    while t0 < total + 1:
        for a_lvl, kind in ((acc, "accelerate"), (-dec, "brake")):
            tr = abs(a_lvl) / jerk
            tc = (vmax - abs(a_lvl) * tr) / abs(a_lvl)
            if tc < 0:
                raise BadInput(f"accel-brake: level {a_lvl} with jerk {jerk} cannot reach {vmax} m/s",
                               field="params")
            events.append({"t": t0, "kind": kind})
            knots += [(t0 + tr, a_lvl), (t0 + tr + tc, a_lvl), (t0 + 2 * tr + tc, 0.0)]
            t0 = t0 + 2 * tr + tc + (p["hold"] if a_lvl > 0 else p["stand"])
            knots.append((t0, 0.0))
    return _straight_line(knots, total, events)


def _speed_change(t0, v0, v1, level, jerk):
    """Knots of a jerk-limited speed change v0 -> v1 at |a| <= level, starting at t0 with a = 0;
    a change too small to reach ``level`` within its ramps peaks at sqrt(|dv| jerk) (triangle)."""
    dv = abs(v1 - v0)
    a = min(level, math.sqrt(dv * jerk))
    tr = a / jerk
    tc = max(dv - a * tr, 0.0) / a
    sgn = 1.0 if v1 > v0 else -1.0
    return [(t0 + tr, sgn * a), (t0 + tr + tc, sgn * a), (t0 + 2 * tr + tc, 0.0)], t0 + 2 * tr + tc, a


def _stop_and_go(p, duration, seed):
    for lo, hi in (("v_min", "v_max"), ("accel_min", "accel_max"), ("decel_min", "decel_max"),
                   ("cruise_min", "cruise_max"), ("stand_min", "stand_max")):
        if p[lo] > p[hi]:
            raise BadInput(f"stop-and-go needs {lo} <= {hi}, got {p[lo]} > {p[hi]}", field=f"params.{lo}")
    if min(p["v_min"], p["accel_min"], p["decel_min"], p["jerk"]) <= 0:
        raise BadInput("stop-and-go needs v_min, accel_min, decel_min and jerk > 0", field="params")
    if p["stop_prob"] > 1:
        raise BadInput(f"stop_prob must be in 0..1, got {p['stop_prob']}", field="params.stop_prob")
    total = duration or p["duration"]
    rng = np.random.default_rng(np.random.SeedSequence([_CYCLES_TAG, int(seed)]))
    t0, v = rng.uniform(p["stand_min"], p["stand_max"]), 0.0
    knots, events = [(0.0, 0.0), (t0, 0.0)], []
    while t0 < total + 1:
        # a stop only from a moving car; otherwise a cruise speed, and one at least _MIN_DV from the
        # current speed (else the farther end of the range) so that every phase changes speed
        stop = v > 0 and rng.uniform() < p["stop_prob"]
        target = 0.0 if stop else rng.uniform(p["v_min"], p["v_max"])
        if not stop and abs(target - v) < _MIN_DV:
            target = p["v_min"] if v - p["v_min"] > p["v_max"] - v else p["v_max"]
        faster = target > v
        level = rng.uniform(*((p["accel_min"], p["accel_max"]) if faster else (p["decel_min"], p["decel_max"])))
        hold = rng.uniform(*((p["stand_min"], p["stand_max"]) if stop else (p["cruise_min"], p["cruise_max"])))
        t_end = t0
        if target != v:
            ks, t_end, a = _speed_change(t0, v, target, level, p["jerk"])
            knots += ks
            events.append({"t": t0, "kind": "accelerate" if faster else "brake", "from": v, "to": target,
                           "level": a})
        if stop:
            events.append({"t": t_end, "kind": "stop"})
        t0, v = t_end + hold, target
        knots.append((t0, 0.0))
    return _straight_line(knots, total, events)


def _along(x_of_s_fn, speed, duration, lead_in=0.0):
    """Constant speed along a curve y(x): invert arc length numerically (fine grid)."""
    t = _times(duration)
    s_target = speed * t
    xs = np.linspace(0.0, s_target[-1] * 1.01 + 10.0, 200001)
    y, dy = x_of_s_fn(xs)
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(xs), np.diff(y)))])
    x = np.interp(s_target, arc, xs)
    yy, dyy = x_of_s_fn(x)
    return t, x, yy, np.arctan(dyy), np.full_like(t, speed)


def _slalom(p, duration):
    v, lam, A, lead = p["speed"], 2.0 * p["spacing"], p["amplitude"], p["lead_in"]
    if v <= 0 or lam <= 0:
        raise BadInput("slalom needs speed > 0 and spacing > 0", field="params")
    k = 2 * np.pi / lam

    # The sinusoid starts with a non-zero slope; a smoothstep envelope over the first wavelength
    # after the straight lead-in keeps heading and curvature continuous.
    def smooth_curve(x):
        xi = x - lead
        w = np.clip(xi / lam, 0.0, 1.0)
        env = w * w * (3 - 2 * w)
        denv = np.where((xi > 0) & (xi < lam), 6 * w * (1 - w) / lam, 0.0)
        y = A * env * np.sin(k * np.maximum(xi, 0))
        dy = A * (denv * np.sin(k * np.maximum(xi, 0)) + env * k * np.cos(k * np.maximum(xi, 0)))
        return np.where(xi > 0, y, 0.0), np.where(xi > 0, dy, 0.0)

    t, x, y, h, s = _along(smooth_curve, v, duration or p["duration"])
    return t, x, y, h, s, [{"t": lead / v, "kind": "slalom_start", "spacing": p["spacing"]}]


def _lane_change(p, duration):
    v, W, T, Tc = p["speed"], p["lane_width"], p["period"], p["change_s"]
    if v <= 0 or T <= 0 or not (0 < Tc < T):
        raise BadInput("lane-change needs speed > 0 and 0 < change_s < period", field="params")
    total = duration or p["duration"]
    L = v * Tc                                   # longitudinal length of one change
    P = v * T

    def lateral(x):
        # lane index alternates 0 -> 1 -> 0 ...; each change is a raised cosine over L metres,
        # starting half a period in (so the drive starts and ends straight).
        y = np.zeros_like(x)
        dy = np.zeros_like(x)
        n = int(x.max() // P) + 2
        for i in range(n):
            x0 = (i + 0.5) * P
            sgn = 1.0 if i % 2 == 0 else -1.0
            u = np.clip((x - x0) / L, 0.0, 1.0)
            y += sgn * W * 0.5 * (1 - np.cos(np.pi * u))
            inside = (x > x0) & (x < x0 + L)
            dy += np.where(inside, sgn * W * 0.5 * np.pi / L * np.sin(np.pi * u), 0.0)
        return y, dy

    t, x, y, h, s = _along(lateral, v, total)
    events = [{"t": (i + 0.5) * T, "kind": "lane_change"} for i in range(int(total // T) + 1)
              if (i + 0.5) * T < total]
    return t, x, y, h, s, events


_BUILDERS = {"static": _static, "skidpad": _skidpad, "brake": _brake, "accel-brake": _accel_brake,
             "stop-and-go": _stop_and_go, "slalom": _slalom, "lane-change": _lane_change}
_SEEDED = ("stop-and-go",)
