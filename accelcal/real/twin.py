"""The simulator's twin of a real drive: the recorded motion replayed through the simulator's own car.

``twin_drive(real, ...)`` takes a real drive file's fused pose (``pose_e/n/u`` m in a local ENU frame,
optionally ``pose_yaw`` rad; the drive-file contract of issue 36) and builds a
reference path from it (:func:`accelcal.sim.path.recorded.reference_from_track`: a C2 smoothing spline
of the plan, its speed, its tangent heading, the road's grade from the height along the path), then
runs the same chain a scenario drive runs (:func:`accelcal.sim.pipeline.generate_drive`): by default
the dynamic truth, the MuJoCo car following that path with its tracking controller on a road of that
grade, and the chosen sensor preset and mount (the imu site's lever arm). The result is an ordinary
simulated drive file (source ``sim``) whose rows start at the real drive's first instant and end
within one output period of its last; its ``meta["twin"]`` says of which real drive it is the twin
(file name, format, segment, duration), how its path was built, and which sensor, mount and
vibration it has. So the twin differs from a simulated drive only in where its path came from.

Only ``pose_e, pose_n, pose_u`` are needed: the grade comes from the height along the path, the speed
and heading from the plan (the smoothed positions' derivative is the path the car follows, by
construction); ``pose_yaw`` where present sets the heading below 1 m/s; ``pose_ve, pose_vn`` where
present are used for the reported speed check (:func:`twin_figures`), never to build the path. The
vertical velocity, pitch and roll are not read: road bank (from roll less the body's roll and the
mount's) is not taken, the twin's road is level across.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.signal import butter, sosfiltfilt

from accelcal.core.drive import Drive
from accelcal.core.errors import BadInput
from accelcal.core.vocab import TRUTH_MODES
from accelcal.sim import pipeline
from accelcal.sim.path import recorded
from accelcal.sim.sensor import spec_file
from accelcal.sim.vehicle import car as vehicle

#: The pose columns a twin needs (the drive-file contract of issue 36): the plan and the height. Read
#: when present: ``pose_yaw`` (the heading below 1 m/s), ``pose_ve, pose_vn`` (the speed check of
#: :func:`twin_figures`); ``pose_vu``, ``pose_pitch``, ``pose_roll`` are not used (module docstring).
POSE_REQUIRED = ("pose_e", "pose_n", "pose_u")
POSE_OPTIONAL = ("pose_ve", "pose_vn", "pose_yaw")
#: Named mounts (imu site from the chassis centre of mass, m, chassis frame x forward, y left, z up).
#: ``windshield``: a phone or dash camera behind the rear-view mirror of a mid-size car, about half a
#: metre ahead of the centre of mass and 0.6 m above it (a rough placement, from memory, not measured).
MOUNTS = {"console": (0.40, 0.20, 0.15), "windshield": (0.50, 0.0, 0.60)}
DEFAULT_MOUNT = "windshield"
#: Shortest real drive (s) a twin is made of: the encoder's 0.5 s differentiator and the spline need more.
MIN_DURATION_S = 2.0


@dataclass(frozen=True)
class TwinConfig:
    """What a twin is made with (validated once, here)."""

    sensor: str = "consumer"
    sensor_overrides: dict = field(default_factory=dict)
    mount: str | tuple = DEFAULT_MOUNT       # a name of MOUNTS or (x, y, z) m
    seed: int = 0
    unit_seed: int = 0
    truth: str = "dynamic"
    duration: float | None = None            # the first ``duration`` s of the real drive; None: all of it
    physics_hz: float = 1000.0
    tau_s: float | None = None               # plan smoothing (s); None: recorded.DEFAULT_TAU_S
    grade: bool = True

    def lever_arm(self) -> tuple[float, float, float]:
        if isinstance(self.mount, str):
            if self.mount not in MOUNTS:
                raise BadInput(f"unknown mount {self.mount!r} (named mounts: {', '.join(MOUNTS)}; or X,Y,Z in m)",
                               field="--mount")
            return MOUNTS[self.mount]
        return tuple(float(v) for v in self.mount)

    def __post_init__(self):
        if self.truth not in TRUTH_MODES:
            raise BadInput(f"truth mode {self.truth!r} is not one of {', '.join(TRUTH_MODES)}", field="--truth")
        for name in ("seed", "unit_seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise BadInput(f"must be a non-negative integer, got {v!r}", field=f"--{name.replace('_', '-')}")
        if self.duration is not None and not (isinstance(self.duration, (int, float)) and math.isfinite(self.duration)
                                              and self.duration >= MIN_DURATION_S):
            raise BadInput(f"must be at least {MIN_DURATION_S:g} s, got {self.duration!r}", field="--duration")
        self.lever_arm()


@dataclass(frozen=True)
class RealMotion:
    """A real drive's pose, checked: the rows the twin replays."""

    source: str
    t: np.ndarray
    e: np.ndarray
    n: np.ndarray
    u: np.ndarray
    yaw: np.ndarray | None
    meta: dict


def read_motion(real: Drive, where: str, duration: float | None = None) -> RealMotion:
    """The pose columns of a real drive (``duration``: its first that many seconds), or BadInput naming
    the file and the first missing column."""
    cols = real.columns
    missing = [c for c in POSE_REQUIRED if c not in cols]
    if missing:
        what = "a simulated drive" if real.meta.get("source") == "sim" else f"source {real.meta.get('source')!r}"
        raise BadInput(f"has no pose column {missing[0]!r} ({what}; a twin needs a real drive's fused pose: "
                       f"{', '.join(POSE_REQUIRED)})", source=where, field=f"column {missing[0]}")
    t = np.asarray(real.t, dtype=float)
    keep = np.ones(len(t), dtype=bool) if duration is None else t <= t[0] + duration + 1e-9
    if duration is not None and t[-1] - t[0] < duration - 1e-9:
        raise BadInput(f"--duration {duration:g} s is longer than the drive ({t[-1] - t[0]:.3f} s)",
                       source=where, field="--duration")
    t = t[keep]
    if t[-1] - t[0] < MIN_DURATION_S:
        raise BadInput(f"spans {t[-1] - t[0]:.3g} s; a twin needs at least {MIN_DURATION_S:g} s", source=where,
                       field="column t")
    get = {c: np.asarray(cols[c], dtype=float)[keep] for c in (*POSE_REQUIRED, *POSE_OPTIONAL) if c in cols}
    return RealMotion(where, t, get["pose_e"], get["pose_n"], get["pose_u"], get.get("pose_yaw"), dict(real.meta))


def check_real(path: str | os.PathLike, duration: float | None = None) -> RealMotion:
    """Every check of a twin's input that needs no simulation (for the CLI before its banner)."""
    where = str(path)
    return read_motion(Drive.load(path), where, duration)


def twin_drive(real: Drive | str | os.PathLike, cfg: TwinConfig = TwinConfig(), *, cache=None) -> Drive:
    """The twin of a real drive (module docstring); BadInput on a drive without a pose."""
    if not isinstance(real, Drive):
        where = str(real)
        real = Drive.load(real)
    else:
        where = str(real.path or "real drive")
    mo = read_motion(real, where, cfg.duration)
    spec = spec_file.load_spec(cfg.sensor, cfg.sensor_overrides)
    veh_cfg = vehicle.VehicleConfig(vehicle.DEFAULT_MODEL, cfg.lever_arm())
    veh = vehicle.load(veh_cfg)
    m = cfg.physics_hz / spec.output.odr_hz
    if abs(m - round(m)) > 1e-9 or round(m) < 1:
        raise BadInput(f"physics rate {cfg.physics_hz:g} Hz is not a multiple of the ODR {spec.output.odr_hz:g} Hz",
                       field="--physics-hz")
    lead = (round(m) - 1) / cfg.physics_hz
    opts = recorded.PathOptions(grade=cfg.grade, **({} if cfg.tau_s is None else {"tau_s": cfg.tau_s}))
    name = f"twin {Path(where).name}"
    ref, origin = recorded.reference_from_track(mo.t, mo.e, mo.n, mo.u, lever_arm=veh_cfg.lever_arm, lead_s=lead,
                                                yaw=mo.yaw, opts=opts, name=name)
    drive = pipeline.generate_drive(ref, sensor=cfg.sensor, sensor_overrides=cfg.sensor_overrides, truth=cfg.truth,
                                    seed=int(cfg.seed), unit_seed=int(cfg.unit_seed), vehicle=veh_cfg,
                                    physics_hz=cfg.physics_hz, cache=cache)
    # back on the real drive's clock: the first row at its first instant (recorded.reference_from_track)
    drive.columns["t"] = np.round((drive.t + origin) * 1e9) / 1e9
    rm = mo.meta
    drive.meta["twin"] = {
        "of": {"file": Path(where).name, "format": rm.get("format"), "segment": rm.get("segment"),
               "source": rm.get("source"), "duration_s": float(mo.t[-1] - mo.t[0]),
               "duration_cut_s": None if cfg.duration is None else float(cfg.duration),
               "rows": int(len(mo.t))},
        "path": {"from": "pose_e, pose_n (plan), pose_u (grade)" + (", pose_yaw (heading when slow)"
                                                                   if mo.yaw is not None else ""),
                 **ref.meta["smoothing"]},
        "sensor": {"preset": cfg.sensor, "overrides": dict(cfg.sensor_overrides)},
        "mount": {"name": cfg.mount if isinstance(cfg.mount, str) else None, "lever_arm_m": list(veh_cfg.lever_arm)},
        "vibration": _vibration_record(spec),
        "truth": cfg.truth,
    }
    return drive.validate(name)


def _vibration_record(spec) -> dict:
    """What the twin's sensor adds as mount vibration: the preset's ``[vibration]`` block as loaded."""
    d = spec.to_dict().get("vibration", {})
    return {"enabled": bool(d.get("enabled", False)), "profile": d.get("profile"), "spec": d}


def lowpass(x: np.ndarray, fs: float, hz: float = 1.0) -> np.ndarray:
    """Zero-phase 2nd-order Butterworth low-pass (scipy ``butter`` + ``sosfiltfilt``)."""
    return sosfiltfilt(butter(2, hz, fs=fs, output="sos"), np.asarray(x, dtype=float))


def twin_figures(twin: Drive, real: Drive) -> dict:
    """How closely the twin follows the real drive, on the twin's rows (the real drive interpolated there):
    the sensor site's plan distance to the pose track (RMS, m, after aligning the start), its speed
    against the CAN and pose speeds (RMS, m/s), and its band-limited specific force against the real
    ``f_ref`` and ``a_raw``, each low-passed at 1 Hz (correlation per axis)."""
    t = twin.t
    ri = lambda c: np.interp(t, real.t, np.asarray(real[c], dtype=float))  # noqa: E731
    de, dn = ri("pose_e") - ri("pose_e")[0], ri("pose_n") - ri("pose_n")[0]
    x, y = twin["x"] - twin["x"][0], twin["y"] - twin["y"][0]
    out = {"path_rms_m": float(np.sqrt(np.mean((x - de) ** 2 + (y - dn) ** 2)))}
    if "pose_ve" in real.columns and "pose_vn" in real.columns:
        out["speed_rms_vs_pose"] = float(np.sqrt(np.mean((twin["v"] - np.hypot(ri("pose_ve"), ri("pose_vn"))) ** 2)))
    if "v" in real.columns:
        out["speed_rms_vs_can"] = float(np.sqrt(np.mean((twin["v"] - ri("v")) ** 2)))
    fs = float(1.0 / np.median(np.diff(t)))
    for ref in ("f_ref", "a_raw"):
        if all(f"{ref}_{a}" in real.columns for a in "xyz"):
            out[f"corr_1hz_vs_{ref}"] = {a: float(np.corrcoef(lowpass(twin[f"f_band_{a}"], fs),
                                                              lowpass(ri(f"{ref}_{a}"), fs))[0, 1]) for a in "xyz"}
    return out
