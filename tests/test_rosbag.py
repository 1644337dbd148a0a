"""ROS 2 bags (issue 41): a drive -> bag -> drive round trip (a simulated drive and the comma2k19 one), a bag
written here by rosbags' own Writer from the comma2k19 segment's raw arrays imported and calibrated like the
comma2k19 import, the speed message types and their clocks, the covariances against an independent
oracle, and bad bags (exit 2, one line naming the topic, nothing written)."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from accelcal.cli import main
from accelcal.core.drive import Drive
from accelcal.real import assemble, comma2k19
from accelcal.real.rosbag_export import accel_covariance, export_bag
from accelcal.real.rosbag_io import import_bag
from accelcal.sim.pipeline import generate_drive
from faultcase import run_case

SEG = Path(__file__).parent / "data" / "comma2k19" / "b0c9d2329ad1606b_2018-08-02--08-34-47" / "40"
TS = get_typestore(Stores.ROS2_HUMBLE)
T = TS.types
NS_TOL = 1e-9          # one bag tick: a time, or a time difference, comes back within 0.5 ns each end


# -- a bag written with rosbags alone (no accelcal code) -------------------------------------------------------------

def _header(ns, frame="base_link"):
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=int(ns) // 10**9, nanosec=int(ns) % 10**9),
                                    frame_id=frame)


def _v3(x, y, z):
    return T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))


def imu_msg(ns, acc, gyro=(0.0, 0.0, 0.0), no_gyro=False):
    cov = np.zeros(9)
    gcov = np.zeros(9)
    ocov = np.zeros(9)
    ocov[0] = -1.0
    if no_gyro:
        gcov[0] = -1.0
    return T["sensor_msgs/msg/Imu"](header=_header(ns, "imu_link"),
                                    orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                                    orientation_covariance=ocov, angular_velocity=_v3(*gyro),
                                    angular_velocity_covariance=gcov, linear_acceleration=_v3(*acc),
                                    linear_acceleration_covariance=cov)


def twist_msg(ns, x, y=0.0):
    return T["geometry_msgs/msg/TwistStamped"](header=_header(ns), twist=T["geometry_msgs/msg/Twist"](
        linear=_v3(x, y, 0.0), angular=_v3(0, 0, 0)))


def odom_msg(ns, v):
    pose = T["geometry_msgs/msg/PoseWithCovariance"](pose=T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
        orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)), covariance=np.zeros(36))
    tw = T["geometry_msgs/msg/TwistWithCovariance"](twist=twist_msg(ns, v).twist, covariance=np.zeros(36))
    return T["nav_msgs/msg/Odometry"](header=_header(ns, "odom"), child_frame_id="base_link", pose=pose, twist=tw)


def fix_msg(ns, lat, lon, alt, status=0):
    return T["sensor_msgs/msg/NavSatFix"](header=_header(ns, "gnss"),
                                          status=T["sensor_msgs/msg/NavSatStatus"](status=status, service=1),
                                          latitude=float(lat), longitude=float(lon), altitude=float(alt),
                                          position_covariance=np.zeros(9), position_covariance_type=0)


def write_bag(path: Path, topics: dict, storage=StoragePlugin.MCAP, recv_offset_ns: int = 0) -> Path:
    """``topics``: name -> (msgtype, [(stamp ns, message)]); each received ``recv_offset_ns`` after its stamp."""
    with Writer(path, version=9, storage_plugin=storage) as w:
        for topic, (msgtype, items) in topics.items():
            conn = w.add_connection(topic, msgtype, typestore=TS)
            for ns, m in items:
                w.write(conn, int(ns) + recv_offset_ns, TS.serialize_cdr(m, msgtype))
    return path


def _seg(name):
    d = SEG / comma2k19.LAYOUT[name][0]
    return np.load(d / "t", allow_pickle=False), np.load(d / "value", allow_pickle=False)


def segment_bag(path: Path, speed_type="nav_msgs/msg/Odometry") -> Path:
    """The segment's accelerometer (with the uncalibrated gyro interpolated onto its instants, as a driver
    publishing one sensor_msgs/Imu does), CAN speed and u-blox fixes, turned into REP 103's forward-left-up."""
    ta, a = _seg("accel")
    tg, g = _seg("gyro")
    ts, v = _seg("speed")
    tf, f = _seg("gnss")                      # lat, lon, speed, utc, alt, bearing
    flu = np.array([1.0, -1.0, -1.0])
    gi = np.stack([np.interp(ta, tg, g[:, k]) for k in range(3)], axis=1)
    ns = lambda t: np.rint(t * 1e9).astype(np.int64)      # noqa: E731
    mk_speed = odom_msg if speed_type == "nav_msgs/msg/Odometry" else twist_msg
    b = np.radians(f[:, 5])
    return write_bag(path, {
        "/imu/data": ("sensor_msgs/msg/Imu", [(n, imu_msg(n, a[i] * flu, gi[i] * flu)) for i, n in enumerate(ns(ta))]),
        "/vehicle/odom": (speed_type, [(n, mk_speed(n, v[i, 0])) for i, n in enumerate(ns(ts))]),
        "/ublox/fix": ("sensor_msgs/msg/NavSatFix", [(n, fix_msg(n, f[i, 0], f[i, 1], f[i, 4])) for i, n in enumerate(ns(tf))]),
        "/ublox/fix_velocity": ("geometry_msgs/msg/TwistStamped",
                                [(n, twist_msg(n, f[i, 2] * np.sin(b[i]), f[i, 2] * np.cos(b[i]))) for i, n in enumerate(ns(tf))]),
    }, recv_offset_ns=3_000_000)


SEG_FLAGS = ["--imu-topic", "/imu/data", "--speed-topic", "/vehicle/odom", "--gnss-topic", "/ublox/fix",
             "--gnss-velocity-topic", "/ublox/fix_velocity"]


@pytest.fixture(scope="module")
def ws(tmp_path_factory):
    root = tmp_path_factory.mktemp("rosbag")
    sim = generate_drive("slalom", seed=1, sensor="consumer", truth="kinematic", duration=8.0, unit_seed=1)
    sim.save(root / "sim.parquet")
    assert main(["import", str(SEG), "--format", "comma2k19", "--out", str(root / "real.parquet"), "--quiet"]) == 0
    segment_bag(root / "seg_bag")
    return root


def _max_diff(a: Drive, b: Drive) -> dict:
    return {c: float(np.max(np.abs(np.asarray(a[c], float) - np.asarray(b[c], float)))) for c in a.columns}


# -- round trip ---------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name,storage", [("sim", "mcap"), ("real", "mcap"), ("sim", "sqlite3"), ("real-from-3", "mcap")])
def test_drive_bag_drive_round_trip(ws, tmp_path, name, storage):
    d = Drive.load(ws / f"{name.split('-')[0]}.parquet")
    if name == "real-from-3":       # its first row holds a fix 31 ms old: not a new one (gnss_fix 0) and stays so
        d = Drive({k: np.asarray(v)[3:] for k, v in d.columns.items()}, d.meta)
        assert d["gnss_fix"][0] == 0.0
    export_bag(d, tmp_path / "bag", storage=storage)
    assert main(["import", str(tmp_path / "bag"), "--format", "rosbag", "--out", str(tmp_path / "back.parquet"),
                 "--quiet"]) == 0
    e = Drive.load(tmp_path / "back.parquet")
    assert list(e.columns) == list(d.columns)
    diff = _max_diff(d, e)
    times = {"t", "gnss_age"}                 # times: the bag's 1 ns tick
    assert {c: x for c, x in diff.items() if c not in times and x > 1e-12} == {}
    assert all(diff[c] <= NS_TOL for c in times if c in diff), diff
    assert {k: v for k, v in e.meta.items() if k not in ("rosbag", "units")} == \
        {k: v for k, v in d.meta.items() if k != "units"}
    if name == "real":                        # the rows' stamps are the drive's own clock (t0_boot_s) in ns
        assert e.meta["rosbag"]["t0_stamp_ns"] == round(d.meta["t0_boot_s"] * 1e9)


def test_the_bag_is_standard_messages_read_by_rosbags_alone(ws, tmp_path):
    d = Drive.load(ws / "real.parquet")
    export_bag(d, tmp_path / "bag")
    with Reader(tmp_path / "bag") as r:
        types = {c.topic: c.msgtype for c in r.connections}
        imu = [(ts, TS.deserialize_cdr(raw, c.msgtype)) for c, ts, raw in r.messages()
               if c.topic == "/imu"]
        fixes = [TS.deserialize_cdr(raw, c.msgtype) for c, ts, raw in r.messages() if c.topic == "/fix"]
    assert types["/imu"] == "sensor_msgs/msg/Imu" and types["/fix"] == "sensor_msgs/msg/NavSatFix"
    assert types["/vehicle/speed"] == "geometry_msgs/msg/TwistStamped"
    acc = np.array([(m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z) for _, m in imu])
    assert np.array_equal(acc, d.stack("a_raw"))
    stamps = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in imu])
    assert np.array_equal(stamps, np.array([ts for ts, _ in imu]))          # receive time = stamp
    assert np.abs((stamps - stamps[0]) / 1e9 - d.t).max() <= 0.5e-9 + 1e-12
    assert all(m.orientation_covariance[0] == -1 for _, m in imu)
    assert all(not m.linear_acceleration_covariance.any() for _, m in imu)   # a recording: unknown (all zeros)
    new = np.flatnonzero(np.asarray(d["gnss_fix"]) == 1.0)
    assert len(fixes) == len(np.unique(np.concatenate([[0], new])))
    assert all(m.status.status == 0 for m in fixes)


def test_applied_output_goes_on_its_own_topic(ws, tmp_path):
    sim = ws / "sim.parquet"
    assert main(["calibrate", str(sim), "--trainer", "linear", "--axes", "xyz", "--save", str(tmp_path / "m.npz"),
                 "--quiet"]) == 0
    assert main(["apply", str(tmp_path / "m.npz"), str(sim), "--out", str(tmp_path / "cal.parquet"), "--quiet"]) == 0
    cal = Drive.load(tmp_path / "cal.parquet")
    assert main(["export", str(tmp_path / "cal.parquet"), "--format", "rosbag", "--out", str(tmp_path / "bag"),
                 "--quiet"]) == 0
    with Reader(tmp_path / "bag") as r:
        msgs = [TS.deserialize_cdr(raw, c.msgtype) for c, _, raw in r.messages() if c.topic == "/imu/calibrated"]
    got = np.array([(m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z) for m in msgs])
    assert np.array_equal(got, cal.stack("a_cal"))
    assert main(["import", str(tmp_path / "bag"), "--format", "rosbag", "--out", str(tmp_path / "b.parquet"),
                 "--quiet"]) == 0
    back = Drive.load(tmp_path / "b.parquet")
    assert np.array_equal(back.stack("a_cal"), cal.stack("a_cal")) and list(back.columns) == list(cal.columns)


# -- a bag from the comma2k19 segment's raw arrays ----------------------------------------------------------------------

@pytest.fixture(scope="module")
def seg_drive(ws):
    out = ws / "seg.parquet"
    assert main(["import", str(ws / "seg_bag"), "--format", "rosbag", *SEG_FLAGS, "--out", str(out), "--quiet"]) == 0
    return Drive.load(out)


def test_segment_bag_imports_like_the_comma2k19_import(ws, seg_drive):
    real = Drive.load(ws / "real.parquet")
    bag_ns = seg_drive.meta["t0_stamp_ns"] + np.rint(np.asarray(seg_drive.t) * 1e9).astype(np.int64)
    real_ns = np.rint((real.meta["t0_boot_s"] + np.asarray(real.t)) * 1e9).astype(np.int64)
    common, i, j = np.intersect1d(bag_ns, real_ns, return_indices=True)
    assert len(common) >= 0.99 * real.n                   # the comma import also trims to the pose's span
    for c in ("a_raw_x", "a_raw_y", "a_raw_z"):
        assert np.abs(seg_drive[c][i] - real[c][j]).max() <= 1e-9, c
    for c in ("w_raw_x", "w_raw_y", "w_raw_z", "gnss_lat", "gnss_lon", "gnss_alt", "gnss_speed", "gnss_bearing",
              "gnss_age"):
        assert np.abs(seg_drive[c][i] - real[c][j]).max() <= 1e-9, c
    # the CAN speed is read between its samples at instants the bag moved by up to 1 ns (0.5 ns each clock):
    # within the stream's steepest slope times 1 ns (CAN frames come down to 0.1 ms apart)
    ts, v = _seg("speed")
    bound = np.abs(np.diff(v[:, 0]) / np.diff(ts)).max() * 1e-9
    assert np.abs(seg_drive["v"][i] - real["v"][j]).max() <= bound + 1e-12
    assert np.array_equal(seg_drive["gnss_fix"][i][1:], real["gnss_fix"][j][1:])
    # every accelerometer sample in the span is a row, in FLU (REP 103): the segment's y and z negated
    ta, a = _seg("accel")
    k = np.searchsorted(np.rint(ta * 1e9).astype(np.int64), bag_ns)
    assert np.array_equal(seg_drive.stack("a_raw"), a[k] * np.array([1.0, -1.0, -1.0]))
    clocks = seg_drive.meta["rosbag"]["clocks"]
    assert clocks["/vehicle/odom"]["clock"] == "header.stamp"
    assert clocks["/imu/data"]["receive_minus_stamp_median_s"] == pytest.approx(3e-3)   # the receive time is not used
    assert "f_ref_x" not in seg_drive.columns and seg_drive.record.recording.format == "rosbag"


def test_segment_bag_calibrates_like_the_same_streams_of_the_segment(ws, seg_drive, tmp_path, capsys):
    # the oracle: the comma2k19 reader's own streams (the same subset a bag carries) through assemble
    st = comma2k19.read_segment(SEG)
    ta = st["accel"].t
    gi = np.stack([np.interp(ta, st["gyro"].t, st["gyro"].values[:, k]) for k in range(3)], axis=1)
    g = st["gnss"]
    sub = {"accel": st["accel"], "gyro": assemble.Stream("gyro", ta, gi, ("x", "y", "z")), "speed": st["speed"],
           "gnss": assemble.Stream("gnss", g.t, g.values[:, [0, 1, 4, 2, 5]], ("lat", "lon", "alt", "speed", "bearing"),
                                   "causal")}
    cols, meta, _ = assemble.build(sub, frame="frd", meta={"format": "comma2k19"}, required=assemble.MINIMAL)
    ref, _ = assemble.to_drive(cols, meta, "oracle")
    ref.save(tmp_path / "ref.parquet")
    assert ref.n == seg_drive.n
    for c in seg_drive.columns:
        if c in ref.columns:
            assert np.abs(np.asarray(seg_drive[c]) - np.asarray(ref[c])).max() <= 1e-7, c     # a_enc: d/dt of 1e-9
    results = []
    for p in (ws / "seg.parquet", tmp_path / "ref.parquet"):
        assert main(["calibrate", str(p), "--reference", "encoder", "--trainer", "linear", "--json", "--quiet"]) == 0
        results.append(json.loads(capsys.readouterr().out)["results"][0])
    bag, same = results
    for k in ("rmse", "raw_rmse", "sigma_mean"):
        assert bag[k] == pytest.approx(same[k], rel=1e-6), k
    # the full comma2k19 import differs in a_enc's speed (the rear wheels' mean, not the CAN speed) and its span;
    # it also has the pose, so calibrate scores it against f_ref: its raw-to-wheels gap is compared directly
    from accelcal.calib.protocol import blocks

    comma = Drive.load(ws / "real.parquet")
    te = blocks(comma.n)[2]                      # calibrate's test block (70/15/15)
    gap = float(np.sqrt(np.mean((np.asarray(comma["a_raw_x"])[te] - np.asarray(comma["a_enc"])[te]) ** 2)))
    assert bag["raw_rmse"] == pytest.approx(gap, rel=0.1)


# -- speed types, clocks, covariance --------------------------------------------------------------------------------------

@pytest.mark.parametrize("msgtype", ["std_msgs/msg/Float64", "geometry_msgs/msg/TwistStamped", "nav_msgs/msg/Odometry"])
def test_speed_message_types_and_their_clocks(tmp_path, msgtype):
    n, t = 1200, np.arange(1200) * 0.01
    v = 10.0 + np.sin(0.5 * t)
    lag = 5_000_000                                     # received 5 ms after the stamp
    base = 10**18
    ns = base + np.rint(t * 1e9).astype(np.int64)
    msg = {"std_msgs/msg/Float64": lambda s, x: T["std_msgs/msg/Float64"](data=float(x)),
           "geometry_msgs/msg/TwistStamped": twist_msg, "nav_msgs/msg/Odometry": odom_msg}[msgtype]
    write_bag(tmp_path / "b", {"/imu": ("sensor_msgs/msg/Imu", [(s, imu_msg(s, (0.5, 0.0, 9.8), no_gyro=True)) for s in ns]),
                               "/speed": (msgtype, [(s, msg(s, x)) for s, x in zip(ns, v)])}, recv_offset_ns=lag)
    d, rep = import_bag(tmp_path / "b", imu_topic="/imu", speed_topic="/speed")
    assert "w_raw_x" not in d.columns                   # angular_velocity_covariance[0] = -1: no gyro
    # Float64 has no header: its clock is the receive time, 5 ms late, so it reads v 5 ms earlier
    shift = lag / 1e9 if msgtype == "std_msgs/msg/Float64" else 0.0
    tt = np.asarray(d.t) + (d.meta["t0_stamp_ns"] - base) / 1e9      # the rows on the stamps' clock
    assert np.abs(np.asarray(d["v"]) - np.interp(tt - shift, t, v)).max() < 1e-9
    assert d.meta["t0_stamp_ns"] == base + (10_000_000 if shift else 0)   # rows before the speed's first are trimmed
    assert d.meta["rosbag"]["clocks"]["/speed"]["clock"].startswith("receive time" if shift else "header.stamp")


def _butter_enbw_numeric(fc, order):
    from scipy.signal import butter, freqs
    b, a = butter(order, 2 * np.pi * fc, analog=True)
    f = np.linspace(0.0, 2000 * fc, 2_000_001)
    _, h = freqs(b, a, worN=2 * np.pi * f)
    return float(np.trapezoid(np.abs(h) ** 2, f))


def test_covariance_from_the_spec_by_an_independent_integral(ws):
    d = Drive.load(ws / "sim.parquet")
    spec = d.meta["sensor"]["spec"]
    cov, _ = accel_covariance(d.meta)
    fc, order = spec["filter"]["bandwidth_hz"], spec["filter"]["order"]
    dens = np.array(spec["noise"]["density_ug"]) * 1e-6 * 9.80665        # one-sided, m/s^2/rtHz
    lsb = spec["quantization"]["lsb_mg"] * 1e-3 * 9.80665
    expect = dens ** 2 * _butter_enbw_numeric(fc, order) + lsb ** 2 / 12
    assert np.allclose(cov[[0, 4, 8]], expect, rtol=1e-4)
    assert not cov[[1, 2, 3, 5, 6, 7]].any()
    two = {**d.meta, "sensor": {**d.meta["sensor"], "spec": {**spec, "noise": {**spec["noise"], "convention": "two-sided"}}}}
    assert np.allclose(accel_covariance(two)[0][[0, 4, 8]], 2 * dens ** 2 * _butter_enbw_numeric(fc, order) + lsb ** 2 / 12,
                       rtol=1e-4)
    assert not accel_covariance({"source": "recording"})[0].any()


# -- bad bags ------------------------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def bad(tmp_path_factory):
    root = tmp_path_factory.mktemp("badbags")
    ns = 10**12 + np.arange(400) * 10_000_000
    good_imu = [(s, imu_msg(s, (0.1, 0.0, 9.8), (0.0, 0.0, 0.01))) for s in ns]
    speed = [(s, twist_msg(s, 5.0 + 1e-3 * k)) for k, s in enumerate(ns)]
    write_bag(root / "good", {"/imu": ("sensor_msgs/msg/Imu", good_imu), "/speed": ("geometry_msgs/msg/TwistStamped", speed),
                              "/fix": ("sensor_msgs/msg/NavSatFix", [(s, fix_msg(s, 37.0, -122.0, 5.0)) for s in ns[::10]])})
    nan_imu = [(s, imu_msg(s, (np.nan if k % 5 == 0 else 0.1, 0.0, 9.8))) for k, s in enumerate(ns)]
    write_bag(root / "nan", {"/imu": ("sensor_msgs/msg/Imu", nan_imu), "/speed": ("geometry_msgs/msg/TwistStamped", speed)})
    swapped = list(good_imu)
    swapped[100], swapped[101] = (swapped[100][0], imu_msg(ns[101], (0.1, 0.0, 9.8))), \
        (swapped[101][0], imu_msg(ns[100], (0.1, 0.0, 9.8)))
    write_bag(root / "order", {"/imu": ("sensor_msgs/msg/Imu", swapped), "/speed": ("geometry_msgs/msg/TwistStamped", speed)})
    write_bag(root / "nofix", {"/imu": ("sensor_msgs/msg/Imu", good_imu), "/speed": ("geometry_msgs/msg/TwistStamped", speed),
                               "/fix": ("sensor_msgs/msg/NavSatFix", [(s, fix_msg(s, 0, 0, 0, status=-1)) for s in ns[::10]])})
    (root / "file.mcap").write_bytes(b"\x89MCAP0\r\n not really")
    (root / "folder").mkdir()
    shutil.copytree(root / "good", root / "broken")
    db = next((root / "broken").glob("*.mcap"))
    db.write_bytes(db.read_bytes()[:200])
    (root / "exists.parquet").write_bytes(b"old")
    return root


B = "{ws}/"
IMP = ["import", "--format", "rosbag", "--out", B + "out.parquet"]
CASES = [
    ("a file, not a bag", [*IMP, B + "file.mcap", "--imu-topic", "/imu", "--speed-topic", "/speed"], 2, "not a ROS 2 bag"),
    ("a folder, no metadata", [*IMP, B + "folder", "--imu-topic", "/imu", "--speed-topic", "/speed"], 2, "metadata.yaml"),
    ("no such bag", [*IMP, B + "nope", "--imu-topic", "/imu", "--speed-topic", "/speed"], 2, "no such bag"),
    ("truncated storage", [*IMP, B + "broken", "--imu-topic", "/imu", "--speed-topic", "/speed"], 2, "broken"),
    ("topic missing", [*IMP, B + "good", "--imu-topic", "/imu/data", "--speed-topic", "/speed"], 2,
     "topic /imu/data is not in the bag (it has: /imu (sensor_msgs/Imu), /speed"),
    ("wrong type", [*IMP, B + "good", "--imu-topic", "/imu", "--speed-topic", "/fix"], 2,
     "topic /fix is sensor_msgs/NavSatFix, expected std_msgs/Float64 or geometry_msgs/TwistStamped"),
    ("gnss of the wrong type", [*IMP, B + "good", "--imu-topic", "/imu", "--speed-topic", "/speed", "--gnss-topic",
                                "/imu"], 2, "topic /imu is sensor_msgs/Imu, expected sensor_msgs/NavSatFix"),
    ("no topic flags", [*IMP, B + "good"], 2, "--imu-topic is required for a bag accelcal did not write"),
    ("NaN fields", [*IMP, B + "nan", "--imu-topic", "/imu", "--speed-topic", "/speed"], 2, "topic /imu"),
    ("stamps out of order", [*IMP, B + "order", "--imu-topic", "/imu", "--speed-topic", "/speed"], 2,
     "topic /imu: 'header.stamp': header.stamp is not strictly increasing at sample 101"),
    ("no fix at all", [*IMP, B + "nofix", "--imu-topic", "/imu", "--speed-topic", "/speed", "--gnss-topic", "/fix"], 2,
     "topic /fix: 0 of 40 messages hold a fix"),
    ("topic flag on a table", ["import", B + "exists.parquet", "--imu-topic", "/imu", "--out", B + "o.parquet"], 2,
     "--imu-topic is for --format rosbag"),
    ("output exists", ["import", B + "good", "--format", "rosbag", "--imu-topic", "/imu", "--speed-topic", "/speed",
                       "--out", B + "exists.parquet"], 2, "--force"),
    ("export of a file that is no drive", ["export", B + "exists.parquet", "--format", "rosbag", "--out", B + "good"], 2, "exists.parquet"),
]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_bags_exit_2_naming_the_topic(bad, capsys, case):
    run_case(main, bad, capsys, case)


def test_export_refuses_an_existing_bag_without_force(ws, tmp_path, capsys):
    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "keep").write_text("x")
    rc = main(["export", str(ws / "sim.parquet"), "--format", "rosbag", "--out", str(tmp_path / "bag"), "--quiet"])
    assert rc == 2 and "--force" in capsys.readouterr().err
    assert (tmp_path / "bag" / "keep").read_text() == "x" and sorted(p.name for p in tmp_path.iterdir()) == ["bag"]
    assert main(["export", str(ws / "sim.parquet"), "--format", "rosbag", "--out", str(tmp_path / "bag"), "--force",
                 "--quiet"]) == 0
    assert sorted(p.name for p in (tmp_path / "bag").iterdir()) == ["bag.mcap", "metadata.yaml"]
