"""Reading a comma2k19 segment (Schafer, Santana, Haden, Biasini, "A Commute in Data: The comma2k19
Dataset", arXiv:1812.05752, 2018; layout in tests/data/comma2k19/DATA.md): every stream a folder with
two ``numpy.save`` arrays ``t`` and ``value`` (no extension), on the device's boot clock; the fused
pose under ``global_pose`` with ``frame_times`` beside its arrays.

Each array is loaded with ``allow_pickle=False`` and checked before anything uses it (:meth:`Stream.validate`:
t 1-D, finite, strictly increasing; values of the documented width and the same length): a segment
that fails is refused naming the stream (exit 2), never half imported.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from accelcal.core.errors import BadInput
from accelcal.real.streams import Stream

#: stream name -> (folder in the segment, value columns, kind, required)
LAYOUT = {
    "accel": ("processed_log/IMU/accelerometer", ("x", "y", "z"), "smooth", True),
    "gyro": ("processed_log/IMU/gyro_uncalibrated", ("x", "y", "z"), "smooth", True),
    "speed": ("processed_log/CAN/speed", ("v",), "smooth", True),
    "wheel_speed": ("processed_log/CAN/wheel_speed", ("fl", "fr", "rl", "rr"), "smooth", True),
    "steering": ("processed_log/CAN/steering_angle", ("deg",), "smooth", False),
    "gnss": ("processed_log/GNSS/live_gnss_ublox", ("lat", "lon", "speed", "utc", "alt", "bearing"), "causal", True),
}
POSE_DIR = "global_pose"
#: pose arrays (beside ``frame_times``) -> their columns
POSE_ARRAYS = {"frame_positions": ("x", "y", "z"), "frame_velocities": ("vx", "vy", "vz"),
               "frame_orientations": ("qw", "qx", "qy", "qz")}
POSE_COLUMNS = tuple(c for cols in POSE_ARRAYS.values() for c in cols)
#: the largest departure of a pose quaternion's norm from 1 accepted (the files hold unit quaternions
#: to about 1e-15; anything far off is not an orientation)
QUAT_NORM_TOL = 1e-3
GNSS_RECEIVER = "u-blox (processed_log/GNSS/live_gnss_ublox)"
#: the device's own axes: forward, right, down
DEVICE_FRAME = "frd"


def load_array(path: Path, stream: str) -> np.ndarray:
    """One ``numpy.save`` array, without pickle; BadInput naming the stream and the file otherwise."""
    where = f"{stream} ({path})"
    if path.is_dir():
        raise BadInput("is a directory where the array file should be", source=str(path), field=stream)
    if not path.exists():
        raise BadInput(f"missing: the segment has no {path.name} for stream {stream}", source=str(path), field=stream)
    try:
        a = np.load(path, allow_pickle=False)
    except ValueError as exc:
        raise BadInput(f"not a plain NumPy array ({str(exc).splitlines()[0]})", source=str(path),
                       field=stream) from None
    except (OSError, EOFError) as exc:
        raise BadInput(f"cannot be read as a NumPy array ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else 'truncated'})",
                       source=str(path), field=stream) from None
    if not isinstance(a, np.ndarray):
        raise BadInput("holds several arrays (an .npz), not one", source=str(path), field=stream)
    if not np.issubdtype(a.dtype, np.number) or np.issubdtype(a.dtype, np.complexfloating):
        raise BadInput(f"has dtype {a.dtype}, not real numbers", source=where, field=stream)
    return a.astype(np.float64, copy=False)


def _values(a: np.ndarray, k: int) -> np.ndarray:
    return a.reshape(-1, 1) if (a.ndim == 1 and k == 1) else a


def check_segment(seg: Path) -> Path:
    """The segment folder, or BadInput: missing, a file, or a folder without the comma2k19 layout."""
    if not seg.exists():
        raise BadInput("no such segment folder", source=str(seg), field="SEGMENT_DIR")
    if not seg.is_dir():
        raise BadInput("is a file, not a segment folder (a comma2k19 segment is a folder holding processed_log/ "
                       "and global_pose/)", source=str(seg), field="SEGMENT_DIR")
    lacking = [d for d in ("processed_log", POSE_DIR) if not (seg / d).is_dir()]
    if lacking:
        inner = sorted(p.name for p in seg.iterdir() if p.is_dir() and (p / "processed_log").is_dir())
        hint = f" (its subfolder {inner[0]} is one: pass that)" if inner else ""
        what = "a file" if (seg / lacking[0]).exists() else "missing"
        raise BadInput(f"not a comma2k19 segment: {lacking[0]}/ is {what}{hint}", source=str(seg),
                       field="SEGMENT_DIR")
    return seg


def read_segment(seg: str | Path) -> dict[str, Stream]:
    """Every stream of a segment, checked: name -> :class:`Stream` (``pose`` included, a smooth stream
    of :data:`POSE_COLUMNS`); an optional stream absent from the folder is left out."""
    seg = check_segment(Path(seg))
    out = {}
    for name, (folder, cols, kind, required) in LAYOUT.items():
        d = seg / folder
        if not d.exists() and not required:
            continue
        if not d.is_dir():
            what = "is a file, not a stream folder" if d.exists() else "is missing"
            raise BadInput(f"stream {folder} {what} (every stream is a folder holding t and value)",
                           source=str(d), field=folder)
        t = load_array(d / "t", folder)
        v = _values(load_array(d / "value", folder), len(cols))
        out[name] = Stream(name, t, v, cols, kind, source=f"{seg}/{folder}").validate()
    pose = seg / POSE_DIR
    t = load_array(pose / "frame_times", f"{POSE_DIR}/frame_times")
    parts = []
    for arr, cols in POSE_ARRAYS.items():
        a = load_array(pose / arr, f"{POSE_DIR}/{arr}")
        if a.ndim != 2 or a.shape[1] != len(cols) or len(a) != len(t):
            raise BadInput(f"has shape {a.shape}, expected ({len(t)}, {len(cols)}) beside frame_times",
                           source=str(pose / arr), field=f"{POSE_DIR}/{arr}")
        parts.append(a)
    s = Stream("pose", t, np.concatenate(parts, axis=1), POSE_COLUMNS, "smooth", source=str(pose),
               t_field="frame_times").validate()
    out["pose"] = s
    return out


def check_quaternions(s: Stream) -> None:
    """BadInput naming the pose when an orientation (finite) is not a unit quaternion."""
    q = s.values[:, [s.columns.index(c) for c in ("qw", "qx", "qy", "qz")]]
    norm = np.linalg.norm(q, axis=1)
    bad = np.isfinite(norm) & (np.abs(norm - 1.0) > QUAT_NORM_TOL)
    if bad.any():
        i = int(np.argmax(bad))
        raise BadInput(f"orientation {i} has norm {float(norm[i]):.6g}, not a unit quaternion (within "
                       f"{QUAT_NORM_TOL:g})", source=s.where, field="frame_orientations")


def segment_name(seg: str | Path) -> str:
    """``<route>/<segment number>`` as the folder names it (the dataset's ``|`` is ``_`` on disk)."""
    p = Path(seg).resolve()
    return f"{p.parent.name}/{p.name}"
