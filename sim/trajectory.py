"""A user's own trajectory (CSV/Parquet of time and pose) as a reference path for the truth stage.

What imusim and gnss-ins-sim allow: a pose file in, the sensor data for that motion out. The file
holds time ``t`` (s) and the *sensor's* pose in the world frame (x east, y north, z up; the same
convention as a drive's ``x, y, z, qw, qx, qy, qz`` columns, so a drive's own pose columns are a
valid trajectory), with the orientation given one of three ways:

* a world-from-sensor quaternion ``qw, qx, qy, qz`` (MuJoCo's w, x, y, z order);
* ``roll, pitch, yaw`` in rad (z-y-x Tait-Bryan angles, Diebel 2006, "Representing Attitude", eq. 290);
* ``heading`` in rad (yaw alone).

Other file column names map onto these with ``mapping`` (``"t=time,heading=psi"``, like ``accelcal
import --map``). The truth stage drives a level car (:mod:`accelcal.sim.vehicle.truth`): only the planar
motion is used, z, roll and pitch are not (their largest magnitudes are recorded in the drive's
``meta["trajectory"]``). The sensor position is moved back to the vehicle reference point by the
vehicle's lever arm (the ``imu`` site's pose in the chassis frame) and the path goes through the
same :func:`accelcal.sim.pipeline.generate_drive` as a scenario: spline fit, kinematic (or dynamic)
truth, sensor model, encoder.

Timing: the drive's rows are at the ODR from the trajectory's first instant on
(``t0, t0 + 1/odr, ...``). The sensor closes its first output block ``(M - 1) / physics_hz`` after
the physics start (:mod:`accelcal.sim.sensor.chain`, ``M = physics_hz / odr``), so the path is extended
back by that lead with its own spline (one extrapolated sample: for a not-a-knot interpolating
spline, adding a point on its first piece leaves the spline unchanged), and the drive's time is
shifted to the trajectory's clock. A drive's pose columns exported and simulated again therefore
land on the drive's own instants (tests/test_trajectory.py: the round trip).
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from accelcal.core.drive import mapped_columns, read_table
from accelcal.core.errors import BadInput, did_you_mean
from accelcal.sim import pipeline as _pipeline
from accelcal.sim.sensor import spec_file
from accelcal.sim.path import spline as _spline
from accelcal.sim.vehicle import car as _vehicle
from accelcal.sim.vehicle.attitude import euler_zyx
from accelcal.sim.path.reference import ReferencePath

#: Columns a trajectory file may hold (after ``mapping``): name -> (unit, meaning).
COLUMNS = {
    "t": ("s", "time, strictly increasing"),
    "x": ("m", "sensor position, world frame, east"), "y": ("m", "sensor position, world frame, north"),
    "z": ("m", "sensor height (not used: the road is level)"),
    "qw": ("1", "world-from-sensor quaternion w"), "qx": ("1", "quaternion x"), "qy": ("1", "quaternion y"),
    "qz": ("1", "quaternion z"),
    "roll": ("rad", "roll (not used)"), "pitch": ("rad", "pitch (not used)"), "yaw": ("rad", "yaw"),
    "heading": ("rad", "yaw of the sensor (when no quaternion or roll/pitch/yaw is given)"),
}
ORIENTATIONS = (("quaternion", ("qw", "qx", "qy", "qz")), ("rpy", ("roll", "pitch", "yaw")), ("heading", ("heading",)))
#: Fewest samples and shortest duration accepted: the C2 spline needs 4 samples, the encoder's
#: differentiator a 0.5 s window (accelcal.sim.sensor.encoder.EncoderSpec.window_s) and more.
MIN_SAMPLES = 4
MIN_DURATION_S = 1.0
#: Fastest plausible road vehicle motion between two samples (faster = a jump in the file):
#: 100 m/s (360 km/h) and 5 rad/s of yaw rate (a spinning car; a skidpad turn is ~0.5 rad/s).
MAX_SPEED = 100.0
MAX_YAW_RATE = 5.0


@dataclass(frozen=True)
class Trajectory:
    """A trajectory file read and checked: time, sensor position (planar) and yaw of the sensor."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray  # unwrapped
    orientation: str  # which of ORIENTATIONS the file gave
    source: str
    mapping: dict
    tilt_max: dict  # largest |roll|, |pitch| in the file (rad), not simulated


def parse_mapping(spec: str | None) -> dict[str, str]:
    """``"t=time,heading=psi"`` -> ``{"t": "time", "heading": "psi"}`` (trajectory column = file column)."""
    out: dict[str, str] = {}
    for part in filter(None, (p.strip() for p in (spec or "").split(","))):
        k, sep, v = (s.strip() for s in part.partition("="))
        if not sep or not k or not v:
            raise BadInput(f"mapping entry {part!r} is not NAME=FILE_COLUMN", field="--map")
        if k not in COLUMNS:
            raise BadInput(f"unknown trajectory column {k!r}{did_you_mean(k, COLUMNS)} (known: {', '.join(COLUMNS)})",
                           field="--map")
        out[k] = v
    return out


def read_trajectory(path: str | os.PathLike, mapping: str | dict | None = None) -> Trajectory:
    """Read and check a trajectory file (module docstring); :class:`BadInput` names file, column and value."""
    where = str(path)
    table = read_table(path)
    mapping = dict(mapping) if isinstance(mapping, dict) else parse_mapping(mapping)
    cols = mapped_columns(table, mapping, COLUMNS, where)

    def field(name):
        return f"column {mapping.get(name, name)}"

    for need in ("t", "x", "y"):
        if need not in cols:
            raise BadInput(f"required column {need!r} not found (has: {', '.join(table.column_names)}); map it with "
                           f"--map {need}=YOUR_COLUMN", source=where)
    orientation = next((kind for kind, group in ORIENTATIONS if all(c in cols for c in group)), None)
    if orientation is None:
        raise BadInput("no orientation: give qw,qx,qy,qz, or roll,pitch,yaw, or heading (rad) "
                       f"(has: {', '.join(table.column_names)})", source=where)
    used = ["t", "x", "y", *dict(ORIENTATIONS)[orientation]]
    for name in used:
        bad = ~np.isfinite(cols[name])
        if bad.any():
            i = int(np.argmax(bad))
            raise BadInput(f"non-finite value {cols[name][i]} at row {i}", source=where, field=field(name))
    t = cols["t"]
    if len(t) < MIN_SAMPLES:
        raise BadInput(f"{len(t)} rows; a trajectory needs at least {MIN_SAMPLES}", source=where, field=field("t"))
    dt = np.diff(t)
    if (dt <= 0).any():
        i = int(np.argmax(dt <= 0))
        raise BadInput(f"time is not strictly increasing at row {i + 1} ({float(t[i])!r} -> {float(t[i + 1])!r})",
                       source=where, field=field("t"))
    if t[-1] - t[0] < MIN_DURATION_S:
        raise BadInput(f"spans {t[-1] - t[0]:.3g} s; a trajectory needs at least {MIN_DURATION_S:g} s",
                       source=where, field=field("t"))
    tilt = {"roll": 0.0, "pitch": 0.0}
    if orientation == "quaternion":
        q = np.stack([cols[c] for c in ("qw", "qx", "qy", "qz")])
        norm = np.linalg.norm(q, axis=0)
        bad = np.abs(norm - 1.0) > 1e-3
        if bad.any():
            i = int(np.argmax(bad))
            raise BadInput(f"quaternion (qw, qx, qy, qz) at row {i} has norm {norm[i]:.6g}, expected 1",
                           source=where, field=field("qw"))
        roll, pitch, yaw = euler_zyx((q / norm).T)
        tilt = {"roll": float(np.abs(roll).max()), "pitch": float(np.abs(pitch).max())}
    elif orientation == "rpy":
        yaw = cols["yaw"]
        tilt = {"roll": float(np.abs(cols["roll"]).max()), "pitch": float(np.abs(cols["pitch"]).max())}
    else:
        yaw = cols["heading"]
    yaw = np.unwrap(yaw)
    x, y = cols["x"], cols["y"]
    speed = np.hypot(np.diff(x), np.diff(y)) / dt
    if (speed > MAX_SPEED).any():
        i = int(np.argmax(speed > MAX_SPEED))
        col = "x" if abs(x[i + 1] - x[i]) >= abs(y[i + 1] - y[i]) else "y"
        raise BadInput(f"position jumps {math.hypot(x[i + 1] - x[i], y[i + 1] - y[i]):.3g} m between rows {i} and "
                       f"{i + 1} in {dt[i]:.3g} s ({speed[i]:.3g} m/s, more than {MAX_SPEED:g} m/s; value "
                       f"{float(cols[col][i])!r} -> {float(cols[col][i + 1])!r})", source=where, field=field(col))
    rate = np.abs(np.diff(yaw)) / dt
    if (rate > MAX_YAW_RATE).any():
        i = int(np.argmax(rate > MAX_YAW_RATE))
        col = {"quaternion": "qz", "rpy": "yaw", "heading": "heading"}[orientation]
        raise BadInput(f"orientation turns {abs(yaw[i + 1] - yaw[i]):.3g} rad between rows {i} and {i + 1} in "
                       f"{dt[i]:.3g} s ({rate[i]:.3g} rad/s, more than {MAX_YAW_RATE:g} rad/s; are the angles in "
                       f"radians?)", source=where, field=field(col))
    return Trajectory(t=t, x=x, y=y, yaw=yaw, orientation=orientation, source=where, mapping=mapping,
                      tilt_max=tilt)


def _sensor_in_body(veh: _vehicle.Vehicle) -> tuple[np.ndarray, float]:
    """The imu site's planar offset (m) and yaw (rad) in the chassis frame."""
    m = veh.model
    site = m.site("imu").id
    w, _, _, z = (float(v) for v in m.site_quat[site])
    return np.asarray(m.site_pos[site][:2], dtype=float), 2.0 * math.atan2(z, w)


def reference_path(traj: Trajectory, vehicle: _vehicle.Vehicle, lead_s: float) -> tuple[ReferencePath, float]:
    """The vehicle reference path of ``traj``, extended back by ``lead_s``; returns it and its time origin
    on the trajectory's clock (``traj.t[0] - lead_s``)."""
    offset, site_yaw = _sensor_in_body(vehicle)
    yaw = traj.yaw - site_yaw
    c, s = np.cos(yaw), np.sin(yaw)
    # sensor = body origin + R(yaw) offset (planar), so the body origin is the sensor minus it
    x = traj.x - (c * offset[0] - s * offset[1])
    y = traj.y - (s * offset[0] + c * offset[1])
    name = f"trajectory {Path(traj.source).name}"
    t = traj.t - traj.t[0]
    steps = np.hypot(np.diff(x), np.diff(y)) / np.diff(t)
    rough = ReferencePath(t, x, y, yaw, np.append(steps, steps[-1]), {"scenario": name})
    spl = _spline.fit(rough)
    if lead_s > 0:
        t_pad = np.array([-lead_s])
        t, x, y, yaw = (np.concatenate([t_pad, t]), np.concatenate([spl.x(t_pad), x]),
                        np.concatenate([spl.y(t_pad), y]), np.concatenate([spl.heading(t_pad), yaw]))
        t = t + lead_s
    fit_speed = np.hypot(spl.x(t - lead_s, 1), spl.y(t - lead_s, 1))
    meta = {"scenario": name, "spline": {"method": spl.method},
            "trajectory": {"file": Path(traj.source).name, "rows": int(len(traj.t)), "orientation": traj.orientation,
                           "mapping": traj.mapping, "t0": float(traj.t[0]), "lead_s": float(lead_s),
                           "not_simulated_max_abs_rad": traj.tilt_max}}
    ref = ReferencePath(t, x, y, yaw, fit_speed, meta).validate(traj.source)
    return ref, float(traj.t[0] - lead_s)


def generate_drive(path: str | os.PathLike, mapping: str | dict | None = None, *, sensor: str = "automotive",
                   sensor_overrides: dict | None = None, vehicle: _vehicle.VehicleConfig | None = None,
                   physics_hz: float = 1000.0, **kwargs):
    """The drive of a trajectory file: :func:`accelcal.sim.pipeline.generate_drive` on its reference path,
    rows on the trajectory's clock (module docstring). ``kwargs`` go to the pipeline (truth, seed, ...)."""
    traj = read_trajectory(path, mapping)
    veh = _vehicle.load(vehicle)
    spec = spec_file.load_spec(sensor, sensor_overrides)
    m = physics_hz / spec.output.odr_hz
    if abs(m - round(m)) > 1e-9 or round(m) < 1:
        raise BadInput(f"physics rate {physics_hz:g} Hz is not a multiple of the ODR {spec.output.odr_hz:g} Hz",
                       field="--physics-hz")
    ref, origin = reference_path(traj, veh, (round(m) - 1) / physics_hz)
    drive = _pipeline.generate_drive(ref, sensor=sensor, sensor_overrides=sensor_overrides, vehicle=vehicle,
                                     physics_hz=physics_hz, **kwargs)
    # back on the trajectory's clock; integer nanoseconds so the file's instants equal the input's
    drive.columns["t"] = np.round((drive.t + origin) * 1e9) / 1e9
    return drive.validate(str(path))
