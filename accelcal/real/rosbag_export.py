"""A drive file as a ROS 2 bag (rosbag2, MCAP storage by default, sqlite3 on request), through the
``rosbags`` package's public API only (:class:`rosbags.rosbag2.Writer`,
``get_typestore(Stores.ROS2_HUMBLE).serialize_cdr``). :func:`accelcal.real.rosbag_io.import_bag` reads it back.

Topics (:data:`TOPICS`, each renamable):

* ``/imu`` ``sensor_msgs/msg/Imu``: ``linear_acceleration`` = ``a_raw_x/y/z``, ``angular_velocity`` =
  ``w_raw_x/y/z`` (a drive without a gyro: zeros and ``angular_velocity_covariance[0] = -1``),
  ``orientation_covariance[0] = -1`` (no orientation estimate), ``frame_id`` the IMU's (REP 103: the drive's
  forward-left-up). ``linear_acceleration_covariance``: :func:`accel_covariance`.
* ``/vehicle/speed`` ``geometry_msgs/msg/TwistStamped``: ``twist.linear.x`` = ``v`` (forward, m/s).
* ``/fix`` ``sensor_msgs/msg/NavSatFix`` once per fix (the rows where ``gnss_fix`` is 1, and the fix the first
  row holds), stamped at the fix's own time (row time - ``gnss_age``), ``position_covariance_type`` UNKNOWN;
  ``/fix_velocity`` ``geometry_msgs/msg/TwistStamped`` at the same stamps, ENU (x east = speed sin(bearing),
  y north = speed cos(bearing)), as nmea_navsat_driver's ``vel``.
* ``/imu/calibrated`` ``sensor_msgs/msg/Imu`` for a drive `accelcal apply` wrote (its ``a_cal_*`` columns):
  ``linear_acceleration`` = ``a_cal`` (an axis the model does not calibrate carries ``a_raw``), its
  covariance diagonal ``a_cal_*_std``^2 where the model gives a band (0 elsewhere: unknown).
* ``/accelcal/columns`` ``std_msgs/msg/Float64MultiArray``, one message per row received at the row's
  stamp: every other column (``a_enc``, wheel speeds, ``f_ref``, the pose, a simulated drive's truth), in the
  order of the bag's ``custom_data`` ``accelcal.columns``; ``accelcal.drive_meta`` holds the drive's
  metadata. With them the bag is the drive, and importing it gives the drive back.

**Time.** A row at ``t`` (s) is stamped ``epoch_ns + round(t * 1e9)`` ns: the bag's resolution is 1 ns, so
``t`` comes back within 0.5 ns. ``epoch_ns``: the argument, else the drive's ``t0_stamp_ns`` (a drive
imported from a bag), else ``t0_boot_s`` (a recording's clock at row 0) in ns, else 0 (a simulated drive).
Every message's bag (receive) time is its header stamp.
"""
from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer

from accelcal.core.drive import Drive, json_default
from accelcal.core.errors import BadInput
from accelcal.core.units import G0
from accelcal.real import rosbag_io as rio

TOPICS = {"imu": "/imu", "speed": "/vehicle/speed", "gnss": "/fix", "gnss_velocity": "/fix_velocity",
          "calibrated": "/imu/calibrated", "columns": "/accelcal/columns"}
FRAMES = {"imu": "imu_link", "speed": "base_link", "gnss": "gnss"}
STORAGES = ("mcap", "sqlite3")
#: the columns the standard messages carry (the rest ride on the column topic)
CARRIED = ("t", "a_raw_x", "a_raw_y", "a_raw_z", "w_raw_x", "w_raw_y", "w_raw_z", "v", "gnss_lat", "gnss_lon",
           "gnss_alt", "gnss_speed", "gnss_bearing", "gnss_age", "gnss_fix",
           *(f"a_cal_{a}{s}" for a in "xyz" for s in ("", "_std")))


def butterworth_enbw(cutoff_hz: float, order: int) -> float:
    """Equivalent noise bandwidth (Hz) of an ``order``-th order Butterworth low-pass with -3 dB corner
    ``cutoff_hz``: the integral over 0..inf of |H(f)|^2 = 1 / (1 + (f/fc)^(2n)), which is
    fc (pi / 2n) / sin(pi / 2n) (the standard integral of 1/(1+x^(2n)); e.g. Gradshteyn and Ryzhik 3.241.2;
    1.571 fc for n = 1, 1.111 fc for n = 2)."""
    a = math.pi / (2 * order)
    return cutoff_hz * a / math.sin(a)


def accel_covariance(meta: dict) -> tuple[np.ndarray, str]:
    """(``linear_acceleration_covariance``, how it was made). A drive whose metadata has the sensor's spec
    (a simulated drive): the diagonal variance per axis is the white noise in the output band, D^2 x ENBW
    (D the one-sided density, a two-sided one times sqrt 2; ENBW the output low-pass's equivalent noise
    bandwidth, :func:`butterworth_enbw`, or ODR/2 without the filter), plus the quantization's LSB^2 / 12
    (uniform rounding error; Widrow and Kollar, "Quantization Noise", 2008, ch. 4). Offsets, scale errors and
    the slow noises are left out: they are what a calibration removes, not per-sample noise. A drive
    without a spec (a recording): all zeros, which sensor_msgs/Imu defines as "covariance unknown"
    (element 0 = -1 there means "no estimate of this quantity", for a quantity the message does not carry)."""
    spec = ((meta or {}).get("sensor") or {}).get("spec") if isinstance((meta or {}).get("sensor"), dict) else None
    if not isinstance(spec, dict) or not isinstance(spec.get("noise"), dict):
        return np.zeros(9), "unknown (no sensor spec in the drive's metadata): all zeros, sensor_msgs/Imu's 'unknown'"
    noise, filt = spec["noise"], spec.get("filter") or {}
    odr = float((spec.get("output") or {}).get("odr_hz") or meta.get("odr_hz"))
    d = np.asarray(noise.get("density_ug", (0.0, 0.0, 0.0)), dtype=float) * 1e-6 * G0 if noise.get("enabled", True) \
        else np.zeros(3)
    if noise.get("convention", "one-sided") == "two-sided":
        d = d * math.sqrt(2.0)
    if filt.get("enabled", True) and filt.get("bandwidth_hz"):
        bw, how = butterworth_enbw(float(filt["bandwidth_hz"]), int(filt.get("order", 2))), \
            f"Butterworth order {int(filt.get('order', 2))} at {float(filt['bandwidth_hz']):g} Hz"
    else:
        bw, how = odr / 2.0, "ODR/2 (no output filter)"
    var = d * d * bw
    q = spec.get("quantization") or {}
    if q.get("enabled", False) and q.get("lsb_mg"):
        var = var + (float(q["lsb_mg"]) * 1e-3 * G0) ** 2 / 12.0
    cov = np.zeros(9)
    cov[[0, 4, 8]] = var
    return cov, (f"white noise in the output band (one-sided density x equivalent noise bandwidth, {how}: "
                 f"{bw:.4g} Hz) + LSB^2/12, from the sensor spec {spec.get('name', '')!r}; diagonal")


def epoch_of(meta: dict, epoch_ns: int | None) -> int:
    """The stamp (ns) of t = 0: module docstring."""
    if epoch_ns is not None:
        return int(epoch_ns)
    if isinstance(meta.get("t0_stamp_ns"), int):
        return int(meta["t0_stamp_ns"])
    if isinstance(meta.get("t0_boot_s"), (int, float)) and not isinstance(meta.get("t0_boot_s"), bool):
        return int(round(float(meta["t0_boot_s"]) * 1e9))
    return 0


def _header(store, ns: int, frame: str):
    T = store.types
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=int(ns // 1_000_000_000),
                                                                          nanosec=int(ns % 1_000_000_000)),
                                    frame_id=frame)


def _vec(store, x, y, z):
    return store.types["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))


def _imu(store, ns, frame, acc, acc_cov, gyro, gyro_cov):
    T = store.types
    no = np.zeros(9)
    no[0] = -1.0
    return T[rio.IMU](header=_header(store, ns, frame),
                      orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                      orientation_covariance=no, angular_velocity=_vec(store, *gyro),
                      angular_velocity_covariance=gyro_cov, linear_acceleration=_vec(store, *acc),
                      linear_acceleration_covariance=acc_cov)


def _twist(store, ns, frame, x, y=0.0):
    T = store.types
    return T[rio.TWIST](header=_header(store, ns, frame),
                        twist=T["geometry_msgs/msg/Twist"](linear=_vec(store, x, y, 0.0), angular=_vec(store, 0, 0, 0)))


def bag_messages(drive: Drive, store, epoch: int, topics: dict, where: str):
    """(topic -> msgtype, [(stamp ns, message)], custom_data) of ``drive``: module docstring."""
    c, meta, n = drive.columns, drive.meta, drive.n
    t = np.asarray(c["t"], dtype=np.float64)
    ns = epoch + np.rint(t * 1e9).astype(np.int64)
    acc = drive.stack("a_raw")
    acc_cov, cov_how = accel_covariance(meta)
    has_gyro = all(f"w_raw_{a}" in c for a in "xyz")
    gyro = drive.stack("w_raw") if has_gyro else np.zeros((n, 3))
    gyro_cov = np.zeros(9)
    if not has_gyro:
        gyro_cov[0] = -1.0
    out = {topics["imu"]: (rio.IMU, [(int(ns[i]), _imu(store, ns[i], FRAMES["imu"], acc[i], acc_cov, gyro[i], gyro_cov))
                                     for i in range(n)])}
    if "v" not in c:
        raise BadInput("the drive has no speed column v: a bag needs one for its speed topic", source=where, field="v")
    out[topics["speed"]] = (rio.TWIST, [(int(ns[i]), _twist(store, ns[i], FRAMES["speed"], c["v"][i])) for i in range(n)])
    written = {"imu": topics["imu"], "speed": topics["speed"]}
    if all(k in c for k in ("gnss_lat", "gnss_lon", "gnss_alt", "gnss_age", "gnss_fix")):
        rows = np.flatnonzero(np.asarray(c["gnss_fix"]) == 1.0)
        rows = np.unique(np.concatenate([[0], rows]))
        fix_ns = epoch + np.rint((t[rows] - np.asarray(c["gnss_age"])[rows]) * 1e9).astype(np.int64)
        if (fix_ns < 0).any():
            raise BadInput("a GNSS fix would be stamped before time 0 of the bag's clock; pass an epoch",
                           source=where, field="epoch_ns")
        T = store.types
        status = T["sensor_msgs/msg/NavSatStatus"](status=0, service=1)     # STATUS_FIX, SERVICE_GPS
        fixes = [(int(s), T[rio.NAVSATFIX](header=_header(store, s, FRAMES["gnss"]), status=status,
                                           latitude=float(c["gnss_lat"][i]), longitude=float(c["gnss_lon"][i]),
                                           altitude=float(c["gnss_alt"][i]), position_covariance=np.zeros(9),
                                           position_covariance_type=0))
                 for i, s in zip(rows, fix_ns)]
        out[topics["gnss"]] = (rio.NAVSATFIX, fixes)
        written["gnss"] = topics["gnss"]
        if "gnss_speed" in c and "gnss_bearing" in c:
            b = np.radians(np.asarray(c["gnss_bearing"])[rows])
            sp = np.asarray(c["gnss_speed"])[rows]
            out[topics["gnss_velocity"]] = (rio.TWIST, [(int(s), _twist(store, s, FRAMES["gnss"], e, no))
                                                        for s, e, no in zip(fix_ns, sp * np.sin(b), sp * np.cos(b))])
            written["gnss_velocity"] = topics["gnss_velocity"]
    cal_axes = [a for a in "xyz" if f"a_cal_{a}" in c]
    if cal_axes:
        cal = np.stack([c[f"a_cal_{a}"] if f"a_cal_{a}" in c else c[f"a_raw_{a}"] for a in "xyz"], axis=1)
        std = np.stack([c.get(f"a_cal_{a}_std", np.zeros(n)) for a in "xyz"], axis=1)
        msgs = []
        for i in range(n):
            cov = np.zeros(9)
            cov[[0, 4, 8]] = std[i] ** 2
            msgs.append((int(ns[i]), _imu(store, ns[i], FRAMES["imu"], cal[i], cov, gyro[i], gyro_cov)))
        out[topics["calibrated"]] = (rio.IMU, msgs)
        written["calibrated"] = topics["calibrated"]
    rest = [k for k in c if k not in CARRIED]
    T = store.types
    if rest:
        data = np.stack([np.asarray(c[k], dtype=np.float64) for k in rest], axis=1)
        dim = [T["std_msgs/msg/MultiArrayDimension"](label="columns", size=len(rest), stride=len(rest))]
        layout = T["std_msgs/msg/MultiArrayLayout"](dim=dim, data_offset=0)
        out[topics["columns"]] = ("std_msgs/msg/Float64MultiArray",
                                  [(int(ns[i]), T["std_msgs/msg/Float64MultiArray"](layout=layout, data=data[i].copy()))
                                   for i in range(n)])
        written["columns"] = topics["columns"]
    custom = {rio.META_KEY: json.dumps(meta, sort_keys=True, allow_nan=False, default=json_default),
              rio.COLUMNS_KEY: json.dumps(rest), rio.COLUMNS_KEY + ".all": json.dumps(list(c)),
              rio.TOPICS_KEY: json.dumps(written), "accelcal.epoch_ns": str(epoch),
              "accelcal.linear_acceleration_covariance": cov_how,
              "accelcal.calibrated_axes": "".join(cal_axes)}
    return out, custom, {"covariance": acc_cov[[0, 4, 8]].tolist(), "covariance_how": cov_how,
                         "calibrated_axes": "".join(cal_axes), "extra_columns": rest}


def export_bag(drive: Drive, out: str | Path, *, storage: str = "mcap", epoch_ns: int | None = None,
               topics: dict | None = None, force: bool = False) -> dict:
    """Write ``drive`` as the bag folder ``out`` (module docstring); nothing is left at ``out`` on failure,
    and an existing ``out`` is replaced only with ``force``. Returns what was written."""
    out = Path(out)
    where = str(drive.path or "drive")
    if storage not in STORAGES:
        raise BadInput(f"storage {storage!r} is not one of {', '.join(STORAGES)}", field="--storage")
    if (out.exists() or out.is_symlink()) and not force:
        raise BadInput("the bag folder exists; pass --force to replace it", source=str(out), field="--out")
    if not out.parent.is_dir():
        raise BadInput("its folder does not exist", source=str(out), field="--out")
    store = rio.typestore()
    topics = {**TOPICS, **(topics or {})}
    epoch = epoch_of(drive.meta, epoch_ns)
    if epoch < 0:
        raise BadInput(f"epoch {epoch} ns is before 0", field="epoch_ns")
    msgs, custom, report = bag_messages(drive, store, epoch, topics, where)
    # written in a hidden folder beside it under its own name (the storage file is named after the bag), moved
    # into place when complete
    box = out.parent / f".{out.name}.{os.getpid()}.tmp"
    shutil.rmtree(box, ignore_errors=True)
    box.mkdir()
    try:
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        with Writer(box / out.name, version=9, storage_plugin=plugin) as writer:
            for k, v in custom.items():
                writer.set_custom_data(k, v)
            for topic, (msgtype, items) in msgs.items():
                conn = writer.add_connection(topic, msgtype, typestore=store)
                for stamp, m in items:
                    writer.write(conn, stamp, store.serialize_cdr(m, msgtype))
        if out.is_dir() and not out.is_symlink():
            shutil.rmtree(out)
        elif out.exists() or out.is_symlink():
            out.unlink()
        os.replace(box / out.name, out)
    finally:
        shutil.rmtree(box, ignore_errors=True)
    return {"out": str(out), "storage": storage, "epoch_ns": epoch, "rows": drive.n,
            "topics": {t: {"type": rio._short(mt), "messages": len(items)} for t, (mt, items) in msgs.items()},
            **report}
