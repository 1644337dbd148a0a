"""The generic form of a real drive's import: one CSV or Parquet file per stream, its columns mapped by
flags, every stream on one clock (seconds), aligned like a comma2k19 segment (:mod:`accelcal.real.assemble`).

``--stream NAME=FILE[:KEY=COLUMN,KEY=COLUMN,...]``, once per stream. NAME is one of :data:`STREAMS`;
each KEY (``t`` and the stream's value columns) is read from the file column COLUMN, or from a column
of its own name where the mapping leaves it out. Example::

    --stream accel=imu.csv:t=time,x=ax,y=ay,z=az --stream speed=can.csv:t=time,v=speed_mps
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from accelcal.core.drive import mapped_columns, read_table
from accelcal.core.errors import BadInput, did_you_mean
from accelcal.real.comma2k19 import POSE_COLUMNS
from accelcal.real.streams import Stream

#: stream name -> (value keys, kind, what the keys are)
STREAMS = {
    "accel": (("x", "y", "z"), "smooth", "specific force, m/s^2, device frame (--frame)"),
    "gyro": (("x", "y", "z"), "smooth", "angular rate, rad/s, device frame"),
    "speed": (("v",), "smooth", "the car's speed, m/s"),
    "wheel_speed": (("fl", "fr", "rl", "rr"), "smooth", "wheel speeds, m/s"),
    "steering": (("deg",), "smooth", "steering wheel angle, deg (optional stream)"),
    "gnss": (("lat", "lon", "speed", "alt", "bearing"), "causal",
             "fix: deg, deg, m/s, m, deg (held, never interpolated)"),
    "pose": (POSE_COLUMNS, "smooth", "fused pose: ECEF position m, ECEF velocity m/s, quaternion w,x,y,z taking "
                                     "ECEF vectors into the device frame (applied as q* v q, as comma2k19's)"),
}


def syntax_help() -> str:
    """The --stream syntax and every stream's keys, for --help."""
    keys = "; ".join(f"{n}: t,{','.join(k)} ({what})" for n, (k, _, what) in STREAMS.items())
    return ("NAME=FILE[:KEY=COLUMN,...], once per stream (CSV or Parquet; a KEY the mapping leaves out is read "
            f"from the file column of its own name; t in seconds, one clock for all). Streams and keys: {keys}")


def parse_stream_flag(text: str) -> tuple[str, Path, dict[str, str]]:
    """``"accel=imu.csv:t=time,x=ax"`` -> ``("accel", Path("imu.csv"), {"t": "time", "x": "ax"})``."""
    name, sep, rest = text.partition("=")
    name = name.strip()
    if not sep or not rest:
        raise BadInput(f"{text!r} is not NAME=FILE[:KEY=COLUMN,...]", field="--stream")
    if name not in STREAMS:
        raise BadInput(f"{text!r}: unknown stream {name!r}{did_you_mean(name, STREAMS)} (one of "
                       f"{', '.join(STREAMS)})", field="--stream")
    file, colon, spec = rest.rpartition(":")
    if not colon or "=" not in spec:              # no mapping (a ':' inside the path is no mapping)
        file, spec = rest, ""
    keys = ("t", *STREAMS[name][0])
    mapping = {}
    for part in filter(None, (p.strip() for p in spec.split(","))):
        k, eq, v = (s.strip() for s in part.partition("="))
        if not eq or not v:
            raise BadInput(f"{name}: entry {part!r} is not KEY=COLUMN", field="--stream")
        if k not in keys:
            raise BadInput(f"{name}: unknown key {k!r}{did_you_mean(k, keys)} (keys: {', '.join(keys)})",
                           field="--stream")
        if k in mapping:
            raise BadInput(f"{name}: key {k!r} is mapped twice", field="--stream")
        mapping[k] = v
    return name, Path(file), mapping


def read_stream(name: str, path: Path, mapping: dict[str, str]) -> Stream:
    """One stream from its file, checked (:meth:`Stream.validate`), BadInput naming the file and the key."""
    keys, kind, _ = STREAMS[name]
    where = str(path)
    table = read_table(path)
    cols = mapped_columns(table, mapping, ("t", *keys), where)
    missing = [k for k in ("t", *keys) if k not in cols]
    if missing:
        raise BadInput(f"stream {name}: no column for {missing[0]!r}; map it with --stream "
                       f"{name}={path.name}:{missing[0]}=YOUR_COLUMN (has: {', '.join(table.column_names)})",
                       source=where, field=f"{name}.{missing[0]}")
    values = np.stack([cols[k] for k in keys], axis=1)
    return Stream(name, cols["t"], values, keys, kind, source=f"{where} ({name})").validate()


def read_streams(flags: list[str]) -> dict[str, Stream]:
    """Every ``--stream`` flag read: name -> :class:`Stream` (each stream named once)."""
    out = {}
    for text in flags or []:
        name, path, mapping = parse_stream_flag(text)
        if name in out:
            raise BadInput(f"stream {name!r} is given twice", field="--stream")
        out[name] = read_stream(name, path, mapping)
    return out
