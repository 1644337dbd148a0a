"""A user's own trajectory (CSV/Parquet of time and pose) as a reference path for the truth stage.

What imusim and gnss-ins-sim allow: a pose file in, the sensor data for that motion out. The file
holds time ``t`` (s) and the *sensor's* pose in the world frame (x east, y north, z up; the same
convention as a drive's ``x, y, z, qw, qx, qy, qz`` columns, so a drive's own pose columns are a
valid trajectory), with the orientation given one of three ways:

* a world-from-sensor quaternion ``qw, qx, qy, qz`` (MuJoCo's w, x, y, z order);
* ``roll, pitch, yaw`` in rad (z-y-x Tait-Bryan angles, Diebel 2006, "Representing Attitude", eq. 290);
* ``heading`` in rad (yaw alone).

Other file column names map onto these with ``mapping`` (``"t=time,heading=psi"``, like ``accelcal
import --map``). The sensor pose is moved back to the chassis by the vehicle's lever arm (the ``imu``
site's pose in the chassis frame: chassis = sensor composed with the inverse site rotation, chassis
origin = sensor position less the chassis-rotated site offset) and the path goes through the same
:func:`accelcal.sim.pipeline.generate_drive` as a scenario: spline fit, truth, sensor model, encoder.

The full pose is honoured or refused, never dropped:

* with a ``z`` column the kinematic truth prescribes the chassis's height, roll and pitch as given
  (:class:`accelcal.sim.vehicle.pose.BodyPose`), so ``f_true`` is the specific force of the given
  motion at the sensor site (position's second derivative less gravity, rotated by the given
  attitude, lever-arm terms from ``mj_inverse``);
* without ``z`` the pose must be level (roll and pitch within :data:`LEVEL_RAD`): the car rides
  level at its own height, as on a scenario's flat road; a tilted pose without ``z`` is refused
  (its vertical motion is unknown), naming the column, row and angle;
* the dynamic truth makes its own height, roll and pitch on a level road: a file whose pose is
  not level (or whose ``z`` moves) is refused with ``--truth dynamic``; its plan (x, y, heading) is
  what the dynamic car follows.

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
from accelcal.sim.vehicle.pose import BodyPose, quat_zyx
from accelcal.sim.path.reference import ReferencePath

#: Columns a trajectory file may hold (after ``mapping``): name -> (unit, meaning).
COLUMNS = {
    "t": ("s", "time, strictly increasing"),
    "x": ("m", "sensor position, world frame, east"), "y": ("m", "sensor position, world frame, north"),
    "z": ("m", "sensor height, world frame, up (needed with a tilted orientation)"),
    "qw": ("1", "world-from-sensor quaternion w"), "qx": ("1", "quaternion x"), "qy": ("1", "quaternion y"),
    "qz": ("1", "quaternion z"),
    "roll": ("rad", "roll"), "pitch": ("rad", "pitch"), "yaw": ("rad", "yaw"),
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
#: Largest |roll|, |pitch| (rad) of a level pose: a file without z must be level to this. Gravity
#: through 1e-6 rad of tilt is 1e-5 m/s^2, 1 % of the round trip's 1e-3 m/s^2 (tests/test_trajectory.py);
#: a drive's own pose on a flat road is level to rounding (1e-16).
LEVEL_RAD = 1e-6
#: Largest spread (m) of a z column that the dynamic truth's level road can still honour.
LEVEL_Z_M = 1e-6


@dataclass(frozen=True)
class Trajectory:
    """A trajectory file read and checked: time, sensor position and the sensor's attitude."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray  # unwrapped
    orientation: str  # which of ORIENTATIONS the file gave
    source: str
    mapping: dict
    tilt_max: dict  # largest |roll|, |pitch| in the file (rad)
    z: np.ndarray | None = None  # None: no z column (then the pose is level, read_trajectory)
    quat: np.ndarray | None = None  # (N, 4) world-from-sensor, unit, w x y z

    @property
    def level(self) -> bool:
        """Whether a level car on a flat road honours this pose (no tilt, no height change)."""
        flat = self.z is None or float(np.ptp(self.z)) <= LEVEL_Z_M
        return flat and max(self.tilt_max.values()) <= LEVEL_RAD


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
    used = ["t", "x", "y", *dict(ORIENTATIONS)[orientation], *(["z"] if "z" in cols else [])]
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
    if orientation == "quaternion":
        q = np.stack([cols[c] for c in ("qw", "qx", "qy", "qz")])
        norm = np.linalg.norm(q, axis=0)
        bad = np.abs(norm - 1.0) > 1e-3
        if bad.any():
            i = int(np.argmax(bad))
            raise BadInput(f"quaternion (qw, qx, qy, qz) at row {i} has norm {norm[i]:.6g}, expected 1",
                           source=where, field=field("qw"))
        quat = (q / norm).T
        roll, pitch, yaw = euler_zyx(quat)
    elif orientation == "rpy":
        roll, pitch, yaw = cols["roll"], cols["pitch"], cols["yaw"]
        quat = quat_zyx(yaw, pitch, roll)
    else:
        yaw = cols["heading"]
        roll = pitch = np.zeros_like(yaw)
        quat = quat_zyx(yaw, pitch, roll)
    tilt = {"roll": float(np.abs(roll).max()), "pitch": float(np.abs(pitch).max())}
    if "z" not in cols and max(tilt.values()) > LEVEL_RAD:
        # a tilted car is on a slope or rolling on its springs: without its height its vertical
        # motion (in f_z, and through the tilt in f_x, f_y) is unknown, so the pose cannot be honoured
        which, ang = ("roll", roll) if tilt["roll"] >= tilt["pitch"] else ("pitch", pitch)
        i = int(np.argmax(np.abs(ang)))
        col = (f"columns {', '.join(mapping.get(c, c) for c in ('qw', 'qx', 'qy', 'qz'))}"
               if orientation == "quaternion" else field(which))
        raise BadInput(f"the orientation has {which} {float(ang[i]):.3g} rad at row {i} but the file has no z: a "
                       f"tilted pose needs the sensor's height; add z (m, up; --map z=YOUR_COLUMN), or give a level "
                       f"orientation (heading)", source=where, field=col)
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
                      tilt_max=tilt, z=cols.get("z"), quat=quat)


def _sensor_in_body(veh: _vehicle.Vehicle) -> tuple[np.ndarray, np.ndarray]:
    """The imu site's offset (m, 3) and quaternion (w, x, y, z) in the chassis frame."""
    m = veh.model
    site = m.site("imu").id
    return np.asarray(m.site_pos[site], dtype=float), np.asarray(m.site_quat[site], dtype=float)


def _quat_mul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton products p q of (N, 4) and (4,) quaternions, w x y z (Diebel 2006, eq. 101)."""
    pw, px, py, pz = p.T
    qw, qx, qy, qz = q
    return np.stack([pw * qw - px * qx - py * qy - pz * qz, pw * qx + px * qw + py * qz - pz * qy,
                     pw * qy - px * qz + py * qw + pz * qx, pw * qz + px * qy - py * qx + pz * qw], axis=1)


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R(q) v for (N, 4) unit quaternions and one vector (3,): v + 2 w (u x v) + 2 u x (u x v)."""
    u = q[:, 1:]
    c = np.cross(u, v)
    return v + 2.0 * q[:, :1] * c + 2.0 * np.cross(u, c)


def reference_path(traj: Trajectory, vehicle: _vehicle.Vehicle,
                   lead_s: float) -> tuple[ReferencePath, float, BodyPose | None]:
    """The vehicle reference path of ``traj``, extended back by ``lead_s``; returns it, its time origin
    on the trajectory's clock (``traj.t[0] - lead_s``) and the chassis's height and tilt at its instants
    (None without a z column: a level car, module docstring)."""
    offset, site_q = _sensor_in_body(vehicle)
    site_yaw = 2.0 * math.atan2(float(site_q[3]), float(site_q[0]))  # models/car.xml: the imu site is not rotated
    yaw = traj.yaw - site_yaw
    if traj.z is None:  # level (read_trajectory): sensor = chassis origin + R(yaw) offset, in the plane
        c, s = np.cos(yaw), np.sin(yaw)
        arm = np.stack([c * offset[0] - s * offset[1], s * offset[0] + c * offset[1], 0.0 * yaw], axis=1)
    else:  # world-from-chassis = world-from-sensor (chassis-from-sensor)^-1; the offset turned with the chassis
        body_q = _quat_mul(traj.quat, site_q * np.array([1.0, -1.0, -1.0, -1.0]))
        roll, pitch, body_yaw = euler_zyx(body_q)
        yaw = yaw + (np.mod(body_yaw - yaw + np.pi, 2.0 * np.pi) - np.pi)  # the chassis's yaw, unwrapped as the file's
        arm = _rotate(body_q, offset)
    # the chassis origin is the sensor less the turned offset
    x = traj.x - arm[:, 0]
    y = traj.y - arm[:, 1]
    name = f"trajectory {Path(traj.source).name}"
    t = traj.t - traj.t[0]
    steps = np.hypot(np.diff(x), np.diff(y)) / np.diff(t)
    rough = ReferencePath(t, x, y, yaw, np.append(steps, steps[-1]), {"scenario": name})
    spl = _spline.fit(rough)
    pose = None if traj.z is None else BodyPose(t, traj.z - arm[:, 2], roll, pitch).validate(traj.source)
    if lead_s > 0:
        t_pad = np.array([-lead_s])
        t, x, y, yaw = (np.concatenate([t_pad, t]), np.concatenate([spl.x(t_pad), x]),
                        np.concatenate([spl.y(t_pad), y]), np.concatenate([spl.heading(t_pad), yaw]))
        if pose is not None:  # extrapolated by the pose's own fit, as the plan is by the path's
            ps = pose.sample(t_pad)
            pose = BodyPose(t, *(np.concatenate([getattr(ps, k)[0], getattr(pose, k)]) for k in ("z", "roll", "pitch")))
        t = t + lead_s
    if pose is not None:  # on the extended path's clock, as the plan
        pose = BodyPose(t, pose.z, pose.roll, pose.pitch)
    fit_speed = np.hypot(spl.x(t - lead_s, 1), spl.y(t - lead_s, 1))
    meta = {"scenario": name, "spline": {"method": spl.method},
            "trajectory": {"file": Path(traj.source).name, "rows": int(len(traj.t)), "orientation": traj.orientation,
                           "mapping": traj.mapping, "t0": float(traj.t[0]), "lead_s": float(lead_s),
                           "pose": "level car (no z column)" if pose is None else "height, roll and pitch as given",
                           "tilt_max_abs_rad": traj.tilt_max}}
    ref = ReferencePath(t, x, y, yaw, fit_speed, meta).validate(traj.source)
    return ref, float(traj.t[0] - lead_s), pose


def check_trajectory(path: str | os.PathLike, mapping: str | dict | None = None,
                     truth: str = "kinematic") -> Trajectory:
    """:func:`read_trajectory` and whether ``truth`` can honour its pose (module docstring): every check
    of a trajectory drive that needs no simulation, for the CLI to run before its banner."""
    traj = read_trajectory(path, mapping)
    if truth != "kinematic" and not traj.level:
        dz = 0.0 if traj.z is None else float(np.ptp(traj.z))
        raise BadInput(f"the dynamic car makes its own height, roll and pitch on a level road, so this file's pose "
                       f"(roll up to {traj.tilt_max['roll']:.3g} rad, pitch up to {traj.tilt_max['pitch']:.3g} rad, "
                       f"z over {dz:.3g} m) cannot be honoured: use --truth kinematic, or give t, x, y and heading "
                       f"alone for the dynamic car to follow", source=traj.source, field="--truth")
    return traj


def generate_drive(path: str | os.PathLike, mapping: str | dict | None = None, *, sensor: str = "automotive",
                   sensor_overrides: dict | None = None, vehicle: _vehicle.VehicleConfig | None = None,
                   physics_hz: float = 1000.0, **kwargs):
    """The drive of a trajectory file: :func:`accelcal.sim.pipeline.generate_drive` on its reference path,
    rows on the trajectory's clock (module docstring). ``kwargs`` go to the pipeline (truth, seed, ...)."""
    traj = check_trajectory(path, mapping, kwargs.get("truth", "kinematic"))
    veh = _vehicle.load(vehicle)
    spec = spec_file.load_spec(sensor, sensor_overrides)
    m = physics_hz / spec.output.odr_hz
    if abs(m - round(m)) > 1e-9 or round(m) < 1:
        raise BadInput(f"physics rate {physics_hz:g} Hz is not a multiple of the ODR {spec.output.odr_hz:g} Hz",
                       field="--physics-hz")
    ref, origin, pose = reference_path(traj, veh, (round(m) - 1) / physics_hz)
    if kwargs.get("truth", "kinematic") != "kinematic":
        pose = None  # level (checked above): the dynamic car rides at its own height
    drive = _pipeline.generate_drive(ref, sensor=sensor, sensor_overrides=sensor_overrides, vehicle=vehicle,
                                     physics_hz=physics_hz, pose=pose, **kwargs)
    # back on the trajectory's clock; integer nanoseconds so the file's instants equal the input's
    drive.columns["t"] = np.round((drive.t + origin) * 1e9) / 1e9
    return drive.validate(str(path))
