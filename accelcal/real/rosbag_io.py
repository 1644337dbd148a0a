"""ROS 2 bags (rosbag2, MCAP or sqlite3 storage) into drive files, through the ``rosbags`` package's public
API only (:class:`rosbags.rosbag2.Reader`, ``get_typestore(Stores.ROS2_HUMBLE).deserialize_cdr``); the way
back is :mod:`accelcal.real.rosbag_export`.

Topics are named by flags: an IMU (``sensor_msgs/msg/Imu``), a speed (``std_msgs/msg/Float64``,
``geometry_msgs/msg/TwistStamped``, ``geometry_msgs/msg/TwistWithCovarianceStamped`` or
``nav_msgs/msg/Odometry``: ``twist.linear.x``, forward), optionally GNSS fixes (``sensor_msgs/msg/NavSatFix``)
and their velocity (``geometry_msgs/msg/TwistStamped`` in ENU, x east and y north, as nmea_navsat_driver's
``vel``). Each becomes a :class:`~accelcal.real.streams.Stream` and the drive is built by the comma2k19
import's own code (:func:`accelcal.real.assemble.build`: alignment onto the IMU's rows, the wheel reference
``a_enc`` from the speed by the encoder differentiator, the latency estimate).

**Clocks.** A stream's clock is its messages' ``header.stamp`` (sec + nanosec), the instant the sensor
measured, not the bag's receive time (when the recorder got it, after the driver's and the middleware's
delays); ``std_msgs/Float64`` has no header, so its clock is the receive time (meta ``rosbag.clocks``
says which clock each stream had, and the median of receive time minus stamp per topic). Times are kept as
integer nanoseconds until they are made seconds relative to the first IMU stamp (a float64 of a Unix time
in seconds resolves only 0.24 us); the first kept row's stamp is meta ``t0_stamp_ns``.

**Frames.** REP 103: ``sensor_msgs/Imu`` gives ``linear_acceleration`` (specific force, m/s^2) and
``angular_velocity`` in the message's ``frame_id``, x forward, y left, z up for a body frame: the drive's
own forward-left-up, taken as it is (``--frame frd`` for a bag logged forward-right-down). An IMU whose
``angular_velocity_covariance[0]`` is -1 (the message's "no estimate") has no gyro: no ``w_raw`` columns.
The drive has no ``f_ref``: a bag without a pose topic has no reference but the wheels' (``a_enc``).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Reader, ReaderError
from rosbags.typesys import Stores, get_typestore

from accelcal.core.drive import Drive
from accelcal.core.errors import BadInput
from accelcal.real import assemble
from accelcal.real.streams import Stream, align

IMU = "sensor_msgs/msg/Imu"
NAVSATFIX = "sensor_msgs/msg/NavSatFix"
TWIST = "geometry_msgs/msg/TwistStamped"
#: speed message types -> how the forward speed (m/s) is read, and whether the type has a header
SPEED_TYPES = {
    "std_msgs/msg/Float64": (lambda m: m.data, False),
    TWIST: (lambda m: m.twist.linear.x, True),
    "geometry_msgs/msg/TwistWithCovarianceStamped": (lambda m: m.twist.twist.linear.x, True),
    "nav_msgs/msg/Odometry": (lambda m: m.twist.twist.linear.x, True),
}
#: the bag's custom_data keys accelcal writes (:mod:`accelcal.real.rosbag_export`) and reads back
META_KEY, COLUMNS_KEY, TOPICS_KEY = "accelcal.drive_meta", "accelcal.columns", "accelcal.topics"
#: NavSatStatus.STATUS_NO_FIX: such a message holds no position
NO_FIX = -1


def typestore():
    return get_typestore(Stores.ROS2_HUMBLE)


def _short(msgtype: str) -> str:
    return msgtype.replace("/msg/", "/")


def open_bag(path: str | Path):
    """An opened :class:`rosbags.rosbag2.Reader`, or BadInput naming the path (not a bag, unreadable)."""
    p = Path(path)
    if not p.exists():
        raise BadInput("no such bag (a ROS 2 bag is a folder holding metadata.yaml and its .mcap or .db3 files)",
                       source=str(p), field="BAG")
    if not p.is_dir() or not (p / "metadata.yaml").is_file():
        what = "is a file" if p.is_file() else "has no metadata.yaml"
        raise BadInput(f"not a ROS 2 bag: {what} (a bag is a folder holding metadata.yaml and its .mcap or .db3 "
                       "files; pass the folder)", source=str(p), field="BAG")
    try:
        reader = Reader(p)
        reader.open()
    except (ReaderError, OSError, ValueError, KeyError, TypeError) as exc:
        raise BadInput(f"not a readable ROS 2 bag ({type(exc).__name__}: {str(exc).splitlines()[0][:200]})",
                       source=str(p), field="BAG") from None
    except Exception as exc:       # the storage plugins' own errors (sqlite3, MCAP records) name no common base
        raise BadInput(f"not a readable ROS 2 bag ({type(exc).__name__}: {str(exc).splitlines()[0][:200] if str(exc) else ''})",
                       source=str(p), field="BAG") from None
    return reader


def topics_text(reader) -> str:
    return ", ".join(f"{c.topic} ({_short(c.msgtype)})" for c in reader.connections) or "none"


def read_topic(reader, topic: str, types, flag: str, store, where: str) -> tuple[str, np.ndarray, list]:
    """(msgtype, receive times ns, messages) of ``topic``; BadInput naming the topic when the bag lacks it
    (listing the topics it has), it is of none of ``types``, empty, or a message does not deserialize."""
    conns = [c for c in reader.connections if c.topic == topic]
    if not conns:
        raise BadInput(f"topic {topic} is not in the bag (it has: {topics_text(reader)})", source=where, field=flag)
    kinds = {c.msgtype for c in conns}
    if len(kinds) > 1 or next(iter(kinds)) not in types:
        raise BadInput(f"topic {topic} is {', '.join(sorted(map(_short, kinds)))}, expected "
                       f"{' or '.join(map(_short, types))}", source=where, field=flag)
    msgtype = next(iter(kinds))
    recv, msgs = [], []
    try:
        for _, ts, raw in reader.messages(connections=conns):
            recv.append(ts)
            msgs.append(store.deserialize_cdr(raw, msgtype))
    except Exception as exc:       # a truncated or foreign CDR buffer: any error of the deserializer
        raise BadInput(f"topic {topic}: message {len(msgs)} does not deserialize as {_short(msgtype)} "
                       f"({type(exc).__name__})", source=where, field=flag) from None
    if not msgs:
        raise BadInput(f"topic {topic} has no messages", source=where, field=flag)
    return msgtype, np.asarray(recv, dtype=np.int64), msgs


def _stamps(msgs) -> np.ndarray:
    return np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in msgs], dtype=np.int64)


def _seconds(ns: np.ndarray, ref: int) -> np.ndarray:
    # integer nanoseconds apart, then seconds: exact up to 2^53 ns (104 days) from the reference
    return (ns - ref).astype(np.float64) / 1e9


def read_bag(path: str | Path, *, imu_topic: str, speed_topic: str, gnss_topic: str | None = None,
             gnss_velocity_topic: str | None = None) -> tuple[dict[str, Stream], dict]:
    """The streams of a bag (``accel``, ``gyro`` where the IMU has one, ``speed``, ``gnss`` where a topic is
    named) on one clock (s after the first IMU stamp), and what the import records: (streams, info) with
    info ``ref_ns`` (that stamp), ``clocks``, ``topics``, ``custom_data`` and the reader's extras
    (``extra``: receive times and messages of accelcal's own column topic, when the bag has one)."""
    where = str(path)
    reader = open_bag(path)
    store = typestore()
    try:
        custom = dict(getattr(reader, "custom_data", None) or {})
        imu_type, imu_recv, imu = read_topic(reader, imu_topic, (IMU,), "--imu-topic", store, where)
        sp_type, sp_recv, sp = read_topic(reader, speed_topic, tuple(SPEED_TYPES), "--speed-topic", store, where)
        fix = vel = None
        if gnss_topic:
            fix = read_topic(reader, gnss_topic, (NAVSATFIX,), "--gnss-topic", store, where)
        if gnss_velocity_topic:
            vel = read_topic(reader, gnss_velocity_topic, (TWIST,), "--gnss-velocity-topic", store, where)
        extra = calibrated = None
        own = json.loads(custom[TOPICS_KEY]) if custom.get(TOPICS_KEY) else {}
        have = {c.topic for c in reader.connections}
        if own.get("columns") in have and COLUMNS_KEY in custom:
            extra = read_topic(reader, own["columns"], ("std_msgs/msg/Float64MultiArray",),
                               "accelcal columns topic", store, where)
        if own.get("calibrated") in have:
            _, _, cal = read_topic(reader, own["calibrated"], (IMU,), "accelcal calibrated topic", store, where)
            calibrated = (_stamps(cal),
                          np.array([(m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z)
                                    for m in cal]),
                          np.array([m.linear_acceleration_covariance[[0, 4, 8]] for m in cal]))
    finally:
        reader.close()
    imu_ns = _stamps(imu)
    ref = int(imu_ns[0])
    src = lambda topic: f"{where} topic {topic}"           # noqa: E731
    acc = np.array([(m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z) for m in imu])
    streams = {"accel": Stream("accel", _seconds(imu_ns, ref), acc, ("x", "y", "z"), "smooth", src(imu_topic),
                               "header.stamp").validate()}
    if not all(m.angular_velocity_covariance[0] == -1 for m in imu):
        w = np.array([(m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z) for m in imu])
        streams["gyro"] = Stream("gyro", streams["accel"].t, w, ("x", "y", "z"), "smooth", src(imu_topic),
                                 "header.stamp").validate()
    get, has_header = SPEED_TYPES[sp_type]
    sp_ns = _stamps(sp) if has_header else sp_recv
    streams["speed"] = Stream("speed", _seconds(sp_ns, ref), np.array([[get(m)] for m in sp], dtype=np.float64),
                              ("v",), "smooth", src(speed_topic),
                              "header.stamp" if has_header else "receive time").validate()
    clocks = {imu_topic: {"type": _short(imu_type), "clock": "header.stamp", **_lag(imu_recv, imu_ns)},
              speed_topic: {"type": _short(sp_type), "clock": "header.stamp" if has_header else "receive time "
                            "(std_msgs/Float64 has no header)", **(_lag(sp_recv, sp_ns) if has_header else {})}}
    dropped_no_fix = 0
    if fix is not None:
        _, fix_recv, fixes = fix
        fix_ns = _stamps(fixes)
        good = np.array([m.status.status != NO_FIX for m in fixes])
        dropped_no_fix = int((~good).sum())
        if good.sum() < 3:
            raise BadInput(f"topic {gnss_topic}: {int(good.sum())} of {len(fixes)} messages hold a fix (status "
                           "STATUS_NO_FIX on the rest): too few to hold", source=where, field="--gnss-topic")
        vals = np.array([(m.latitude, m.longitude, m.altitude) for m in fixes])[good]
        cols = ("lat", "lon", "alt")
        t_fix = _seconds(fix_ns, ref)[good]
        gnss = Stream("gnss", t_fix, vals, cols, "causal", src(gnss_topic), "header.stamp").validate()
        if vel is not None:
            _, _, vmsgs = vel
            e_n = np.array([(m.twist.linear.x, m.twist.linear.y) for m in vmsgs])
            # the velocity held at each fix (the last one at or before it: the same causal rule as the rows')
            vs = Stream("gnss_velocity", _seconds(_stamps(vmsgs), ref), e_n, ("east", "north"), "causal",
                        src(gnss_velocity_topic), "header.stamp").validate()
            a = align(vs, t_fix)
            speed = np.hypot(a.values[:, 0], a.values[:, 1])
            # bearing clockwise from north, [0, 360): atan2(east, north); undefined at standstill (reads 0)
            bearing = np.mod(np.degrees(np.arctan2(a.values[:, 0], a.values[:, 1])), 360.0)
            vals, cols = np.column_stack([vals, speed, bearing]), (*cols, "speed", "bearing")
            gnss = Stream("gnss", t_fix, vals, cols, "causal", src(gnss_topic), "header.stamp")
            clocks[gnss_velocity_topic] = {"type": _short(TWIST), "clock": "header.stamp",
                                           "held_at": f"the fixes of {gnss_topic}"}
        streams["gnss"] = gnss
        clocks[gnss_topic] = {"type": _short(NAVSATFIX), "clock": "header.stamp", **_lag(fix_recv, fix_ns),
                              "no_fix_messages_dropped": dropped_no_fix}
    info = {"ref_ns": ref, "clocks": clocks, "custom_data": custom, "extra": extra, "calibrated": calibrated,
            "topics": {"imu": imu_topic, "speed": speed_topic, "gnss": gnss_topic,
                       "gnss_velocity": gnss_velocity_topic}}
    return streams, info


def _lag(recv: np.ndarray, stamp: np.ndarray) -> dict:
    return {"receive_minus_stamp_median_s": float(np.median(recv - stamp)) / 1e9}


def extra_columns(info: dict, rows_ns: np.ndarray, where: str) -> dict[str, np.ndarray]:
    """accelcal's own column topic (:mod:`accelcal.real.rosbag_export`: every drive column no standard
    message carries, one ``std_msgs/Float64MultiArray`` per row, its receive time the row's stamp) on the
    rows ``rows_ns`` (their stamps, ns); BadInput naming the topic for a row without its message."""
    if info.get("extra") is None:
        return {}
    names = json.loads(info["custom_data"][COLUMNS_KEY])
    _, recv, msgs = info["extra"]
    j = _match(recv, rows_ns, "accelcal columns topic", where)
    data = [np.asarray(msgs[k].data, dtype=np.float64) for k in j]
    if any(len(d) != len(names) for d in data):
        raise BadInput(f"accelcal's column topic has a message of other than {len(names)} values (one per column)",
                       source=where, field="accelcal columns topic")
    data = np.array(data).reshape(len(rows_ns), len(names))
    return {n: data[:, k] for k, n in enumerate(names)}


def _match(stamps: np.ndarray, rows_ns: np.ndarray, what: str, where: str) -> np.ndarray:
    """Index of the message at each row's exact stamp; BadInput naming ``what`` for a row without one."""
    order = np.argsort(stamps, kind="stable")
    j = order[np.clip(np.searchsorted(stamps[order], rows_ns), 0, len(stamps) - 1)]
    miss = stamps[j] != rows_ns
    if miss.any():
        i = int(np.argmax(miss))
        raise BadInput(f"{what} has no message at the stamp of row {i} ({int(rows_ns[i])} ns)", source=where,
                       field=what)
    return j


def import_bag(path: str | Path, *, imu_topic: str | None = None, speed_topic: str | None = None,
               gnss_topic: str | None = None, gnss_velocity_topic: str | None = None, frame: str = "flu",
               can_latency=None, log=None):
    """(drive, report) of a bag: a foreign bag becomes a real drive (meta source "recording", format
    "rosbag"); a bag accelcal wrote (:func:`accelcal.real.rosbag_export.export_bag`) gives its drive back,
    columns and metadata, with what the import found under meta ``rosbag``. A topic left None is the one
    accelcal's bag names, else BadInput naming the flag and listing the bag's topics."""
    where = str(path)
    own = {}
    if imu_topic is None or speed_topic is None:
        reader = open_bag(path)
        try:
            custom = dict(getattr(reader, "custom_data", None) or {})
            have = topics_text(reader)
        finally:
            reader.close()
        own = json.loads(custom[TOPICS_KEY]) if custom.get(TOPICS_KEY) else {}
        for flag, val, key in (("--imu-topic", imu_topic, "imu"), ("--speed-topic", speed_topic, "speed")):
            if val is None and key not in own:
                raise BadInput(f"{flag} is required for a bag accelcal did not write (the bag has: {have})",
                               source=where, field=flag)
    streams, info = read_bag(path, imu_topic=imu_topic or own["imu"], speed_topic=speed_topic or own["speed"],
                             gnss_topic=gnss_topic or own.get("gnss"),
                             gnss_velocity_topic=gnss_velocity_topic or own.get("gnss_velocity"))
    meta = {"format": "rosbag", "segment": None, "imported_from": Path(path).name,
            "gnss": {"receiver": f"sensor_msgs/NavSatFix on {info['topics']['gnss']}" if info["topics"]["gnss"]
                     else None}}
    cols, meta, rep = assemble.build(streams, frame=frame, can_latency=can_latency, meta=meta, log=log,
                                     required=assemble.MINIMAL)
    rel = np.rint((meta["t0_boot_s"] + cols["t"]) * 1e9).astype(np.int64)     # the rows' stamps - ref, ns
    rows_ns = info["ref_ns"] + rel
    bag = {"path": where, "topics": info["topics"], "clocks": info["clocks"], "t0_stamp_ns": int(rows_ns[0]),
           "alignment": rep["alignment"], "time": "t = (stamp_ns - t0_stamp_ns) / 1e9 s, the first kept IMU row's "
           "header stamp"}
    custom = info["custom_data"]
    if META_KEY not in custom:
        meta.update(t0_boot_s=int(rows_ns[0]) / 1e9, t0_stamp_ns=int(rows_ns[0]), rosbag=bag)
        drive, findings = assemble.to_drive(cols, meta, where, log=log)
        return drive, {**rep, "restored": False, "findings": findings, "rosbag": bag}
    # accelcal's own bag: the drive it was written from, its columns in their order and its metadata
    original = json.loads(custom[META_KEY])
    order = json.loads(custom[COLUMNS_KEY + ".all"])
    out = {c: cols[c] for c in order if c in cols}
    # the drive's own t (a simulated drive's first row is not at 0): the stamps less the bag's epoch
    out["t"] = (rows_ns - int(custom.get("accelcal.epoch_ns", rows_ns[0]))).astype(np.float64) / 1e9
    out.update(extra_columns(info, rows_ns, where))
    if info["calibrated"] is not None:
        stamps, acc, var = info["calibrated"]
        j = _match(stamps, rows_ns, "accelcal calibrated topic", where)
        for k, a in enumerate("xyz"):
            out[f"a_cal_{a}"], out[f"a_cal_{a}_std"] = acc[j, k], np.sqrt(var[j, k])
    lacking = [c for c in order if c not in out]
    if lacking:
        raise BadInput(f"accelcal's bag lacks column {lacking[0]!r} of the drive it was written from",
                       source=where, field=lacking[0])
    drive = Drive({c: out[c] for c in order}, {**original, "rosbag": bag}).validate(where)
    return drive, {**rep, "restored": True, "findings": None, "rosbag": bag}
