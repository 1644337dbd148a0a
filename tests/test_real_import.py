"""A real car in (issue 36): `accelcal import SEGMENT --format comma2k19` on the example segment of
comma2k19 (tests/data/comma2k19, MIT licence), checked against oracles of its own: the device's own
means, a recomputation of the pose's specific force with scipy's quaternions and a closed-form
normal gravity written here, the GNSS receiver's bearing and the CAN speed; the alignment on made-up
streams whose answer is known; the generic per-stream form against the comma2k19 form."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pcsv
import pytest
from scipy.signal import butter, sosfiltfilt
from scipy.spatial.transform import Rotation

from accelcal.cli import main
from accelcal.core.drive import COLUMNS, Drive
from accelcal.real.streams import Stream, align, common_rows

SEG = Path(__file__).resolve().parent / "data" / "comma2k19" / "b0c9d2329ad1606b_2018-08-02--08-34-47" / "40"


def raw(path: str) -> np.ndarray:
    return np.load(SEG / path, allow_pickle=False)


@pytest.fixture(scope="module")
def real(tmp_path_factory):
    out = tmp_path_factory.mktemp("real") / "real.parquet"
    assert main(["import", str(SEG), "--format", "comma2k19", "--out", str(out), "--quiet"]) == 0
    return Drive.load(out)


def _lp(y, fs, hz=1.0):
    return sosfiltfilt(butter(2, hz, fs=fs, output="sos"), y)


# -- the oracle's own geodesy: the WGS-84 closed forms, written apart from accelcal.real.geodesy -------------
A_, B_ = 6378137.0, 6356752.314245      # WGS-84 semi-axes (NIMA TR8350.2 tables 3.1, 3.3)
GE, GP = 9.7803253359, 9.8321849378     # normal gravity at the equator and the pole (TR8350.2 table 3.4)


def oracle_geodetic(p):
    """Bowring's closed form (Bowring 1976, Survey Review 23, one step; sub-mm at road heights)."""
    x, y, z = p.T
    e2, ep2 = 1 - B_ ** 2 / A_ ** 2, A_ ** 2 / B_ ** 2 - 1
    r = np.hypot(x, y)
    th = np.arctan2(z * A_, r * B_)
    lat = np.arctan2(z + ep2 * B_ * np.sin(th) ** 3, r - e2 * A_ * np.cos(th) ** 3)
    n = A_ / np.sqrt(1 - e2 * np.sin(lat) ** 2)
    return lat, np.arctan2(y, x), r / np.cos(lat) - n


def oracle_gravity(lat, h):
    """Somigliana in its original form (TR8350.2 eq. 4-1, the a/b one) and the free-air gradient
    -0.3086 mGal/m (TR8350.2 sec. 4; an approximation of eq. 4-3, a few 1e-5 m/s^2 apart at 100 m)."""
    c2, s2 = np.cos(lat) ** 2, np.sin(lat) ** 2
    return (A_ * GE * c2 + B_ * GP * s2) / np.sqrt(A_ ** 2 * c2 + B_ ** 2 * s2) - 3.086e-6 * h


def oracle_fref(t_rows):
    """The pose's specific force on ``t_rows`` (boot clock), FLU, by this file's own code."""
    tp = raw("global_pose/frame_times")
    p, v, q = raw("global_pose/frame_positions"), raw("global_pose/frame_velocities"), raw("global_pose/frame_orientations")
    acc = np.empty_like(v)
    acc[1:-1] = (v[2:] - v[:-2]) / (tp[2:] - tp[:-2])[:, None]
    acc[0], acc[-1] = (v[1] - v[0]) / (tp[1] - tp[0]), (v[-1] - v[-2]) / (tp[-1] - tp[-2])
    lat, lon, h = oracle_geodetic(p)
    up = np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], 1)
    omega = np.array([0.0, 0.0, 7.292115e-5])
    f_ecef = acc + 2 * np.cross(omega, v) + oracle_gravity(lat, h)[:, None] * up
    # [w, x, y, z] rotates ECEF into the camera frame as q* v q: scipy's rotation of q, inverted
    f_frd = Rotation.from_quat(q[:, [1, 2, 3, 0]]).inv().apply(f_ecef)
    f = f_frd * [1.0, -1.0, -1.0]
    return np.stack([np.interp(t_rows, tp, f[:, i]) for i in range(3)], 1)


def test_raw_means_are_the_devices_in_flu(real):
    dev = raw("processed_log/IMU/accelerometer/value") * [1.0, -1.0, -1.0]
    for i, a in enumerate("xyz"):
        assert abs(real[f"a_raw_{a}"].mean() - dev[:, i].mean()) < 0.02, a
    assert real["a_raw_z"].mean() > 9.0                   # up: +g at rest on a road


def test_rows_are_the_accelerometers_own_instants_trimmed(real):
    ta = raw("processed_log/IMU/accelerometer/t")
    t_boot = real.t + real.meta["t0_boot_s"]
    assert np.all(np.diff(real.t) > 0) and real.t[0] == 0.0
    assert np.allclose(t_boot, ta[np.searchsorted(ta, t_boot[0]):][:real.n], atol=1e-9)
    streams = [raw(p) for p in ("processed_log/CAN/speed/t", "processed_log/GNSS/live_gnss_ublox/t",
                                "global_pose/frame_times")]
    assert t_boot[0] >= max(s[0] for s in streams) and t_boot[-1] <= min(s[-1] for s in streams) + 0.5
    assert set(real.columns) <= set(COLUMNS)              # every column documented
    al = real.meta["alignment"]
    assert al["rows_kept"] == real.n == al["rows_in"] - al["trimmed_start"] - al["trimmed_end"] - al["dropped_inside"]


def test_f_ref_is_the_poses_specific_force_by_an_independent_recomputation(real):
    fs = real.record.odr_hz
    mine = oracle_fref(real.t + real.meta["t0_boot_s"])
    for i, a in enumerate("xyz"):
        got, want = _lp(real[f"f_ref_{a}"], fs), _lp(mine[:, i], fs)
        assert np.sqrt(np.mean((got - want) ** 2)) < 0.003, a      # measured 0.4-0.7 mm/s^2 (the low-passes)
        # the means within 0.03 mg (measured: under 0.04 mm/s^2): Coriolis (2 Omega v, 2 mm/s^2 at 15 m/s)
        # and the latitude's gravity (20 mm/s^2 off the equator's) show here
        assert abs(np.mean(got - want)) < 3e-4, a
        if a == "x":
            assert np.corrcoef(got, want)[0, 1] >= 0.98
    # and the reference follows the accelerometer on x, the way the issue measured it (0.998 at 1 Hz)
    assert np.corrcoef(_lp(real["f_ref_x"], fs), _lp(real["a_raw_x"], fs))[0, 1] >= 0.98
    cruise = (real["v"] > 5.0) & (np.abs(_lp(real["a_enc"], fs)) < 0.3)
    assert cruise.sum() > 1000
    assert abs(real["f_ref_z"][cruise].mean() - 9.8) < 0.1
    ref = real.record.reference("f_ref")
    assert ref is not None and ref.name == "pose" and ref.band_hz == (0.0, 2.0)
    assert ref.settings["truth"] is False


def test_pose_heading_and_speed_agree_with_the_gnss_and_the_can(real):
    moving = real["v"] > 5.0
    bearing = np.degrees(np.pi / 2 - real["pose_yaw"])     # ENU yaw from east -> clockwise from north
    d = (bearing - real["gnss_bearing"] + 180.0) % 360.0 - 180.0
    assert np.median(np.abs(d[moving])) < 5.0
    speed = np.hypot(real["pose_ve"], real["pose_vn"])
    assert np.median(np.abs(speed[moving] / real["v"][moving] - 1)) < 0.03
    assert np.all(np.abs(real["pose_pitch"]) < 0.3) and np.all(np.abs(real["pose_roll"]) < 0.3)


def test_gnss_is_held_causally_and_each_fix_marked_once(real):
    tu = raw("processed_log/GNSS/live_gnss_ublox/t")
    lat = raw("processed_log/GNSS/live_gnss_ublox/value")[:, 0]
    t_boot = real.t + real.meta["t0_boot_s"]
    j = np.searchsorted(tu, t_boot, side="right") - 1
    assert np.array_equal(real["gnss_lat"], lat[j])
    assert np.allclose(real["gnss_age"], t_boot - tu[j]) and real["gnss_age"].min() >= 0
    inside = (tu > t_boot[0]) & (tu <= t_boot[-1])
    assert real["gnss_fix"].sum() == inside.sum() + (1 if real["gnss_fix"][0] else 0)


def test_a_enc_is_the_rear_wheels_derivative_and_latency_is_recorded(real):
    fs = real.record.odr_hz
    rear = 0.5 * (real["v_wheel_rl"] + real["v_wheel_rr"])
    want = _lp(np.gradient(rear, real.t), fs)
    inner = slice(int(fs), -int(fs))
    assert np.corrcoef(_lp(real["a_enc"], fs)[inner], want[inner])[0, 1] > 0.98
    rec = real.record.recording
    assert rec.format == "comma2k19" and rec.can_latency_applied == 0.0
    assert 0.0 < rec.can_latency_s < 0.2                  # the CAN lags the IMU (the issue: about 57 ms)
    assert real.record.reference("encoder").band_hz == pytest.approx((0.0, 1.35))


def test_can_latency_applied_shifts_the_can_streams_only(real, tmp_path):
    out = tmp_path / "lat.parquet"
    assert main(["import", str(SEG), "--format", "comma2k19", "--out", str(out), "--can-latency", "0.05",
                 "--quiet"]) == 0
    d = Drive.load(out)
    assert d.record.recording.can_latency_applied == 0.05
    tc, vc = raw("processed_log/CAN/speed/t"), raw("processed_log/CAN/speed/value")[:, 0]
    t_boot = d.t + d.meta["t0_boot_s"]
    assert np.allclose(d["v"], np.interp(t_boot + 0.05, tc, vc))          # the value measured 50 ms later
    k = np.searchsorted(real.t + real.meta["t0_boot_s"], t_boot[0])
    assert np.array_equal(d["a_raw_x"][:100], real["a_raw_x"][k:k + 100])


# -- the alignment, on streams whose answer is known -------------------------------------------------------

def test_linear_interpolation_of_a_ramp_is_exact():
    rng = np.random.default_rng(0)
    ts = np.cumsum(rng.uniform(0.005, 0.02, 200))
    s = Stream("ramp", ts, np.stack([3.0 * ts - 1.0, -ts], 1), ("a", "b")).validate()
    rows = np.sort(rng.uniform(ts[0], ts[-1], 500))
    al = align(s, rows)
    assert al.ok.all()
    assert np.allclose(al.column("a"), 3.0 * rows - 1.0, rtol=0, atol=1e-12)
    assert np.allclose(al.column("b"), -rows, rtol=0, atol=1e-12)


def test_a_causal_hold_never_sees_the_future():
    rng = np.random.default_rng(1)
    ts = np.cumsum(rng.uniform(0.05, 0.15, 100))
    s = Stream("fix", ts, ts[:, None] * 10.0, ("stamp",), "causal").validate()
    rows = np.sort(rng.uniform(ts[0] - 1.0, ts[-1], 2000))
    al = align(s, rows)
    held = al.column("stamp")[al.ok] / 10.0
    assert np.all(held <= rows[al.ok])                    # never a sample newer than the row
    later = np.searchsorted(ts, rows[al.ok], side="right")
    assert np.all((later == len(ts)) | (ts[np.minimum(later, len(ts) - 1)] > rows[al.ok]))   # the latest one
    assert not al.ok[rows < ts[0]].any()                  # nothing before the first fix
    assert np.allclose(al.age[al.ok], rows[al.ok] - held)


def test_a_gap_is_not_bridged():
    ts = np.r_[np.arange(0.0, 1.0, 0.01), np.arange(2.0, 3.0, 0.01)]     # a 1 s hole in a 100 Hz stream
    s = Stream("speed", ts, np.sin(ts)[:, None], ("v",)).validate()
    rows = np.arange(0.0, 2.99, 0.0096)
    al = align(s, rows)
    hole = (rows > ts[99]) & (rows < ts[100])
    assert hole.any() and not al.ok[hole].any() and al.ok[~hole].all()
    assert np.isnan(al.values[hole]).all()
    keep, rep = common_rows({"speed": al}, len(rows))
    assert not keep[hole].any() and rep["dropped_inside"] == hole.sum()


# -- the generic form: the same segment as one CSV per stream ---------------------------------------------

def _csv(path: Path, t, values, names) -> str:
    cols = {"time": t, **{n: values[:, i] for i, n in enumerate(names)}}
    pcsv.write_csv(pa.table(cols), path)
    return str(path)


def test_the_generic_form_gives_the_comma2k19_columns(real, tmp_path):
    def v(p):
        a = raw(p + "/value")
        return a.reshape(-1, 1) if a.ndim == 1 else a

    flags = []
    for name, folder, keys in (("accel", "processed_log/IMU/accelerometer", "x,y,z"),
                               ("gyro", "processed_log/IMU/gyro_uncalibrated", "x,y,z"),
                               ("speed", "processed_log/CAN/speed", "v"),
                               ("wheel_speed", "processed_log/CAN/wheel_speed", "fl,fr,rl,rr"),
                               ("steering", "processed_log/CAN/steering_angle", "deg")):
        cols = [f"c{i}" for i in range(len(keys.split(",")))]
        f = _csv(tmp_path / f"{name}.csv", raw(folder + "/t"), v(folder), cols)
        flags += ["--stream", f"{name}={f}:t=time," + ",".join(f"{k}={c}" for k, c in zip(keys.split(","), cols))]
    g = v("processed_log/GNSS/live_gnss_ublox")
    f = _csv(tmp_path / "gnss.csv", raw("processed_log/GNSS/live_gnss_ublox/t"), g,
             ("lat", "lon", "speed", "utc", "alt", "bearing"))
    flags += ["--stream", f"gnss={f}:t=time"]                 # same-named columns map themselves
    pose = np.concatenate([raw(f"global_pose/{a}") for a in ("frame_positions", "frame_velocities",
                                                             "frame_orientations")], 1)
    f = _csv(tmp_path / "pose.csv", raw("global_pose/frame_times"), pose,
             ("x", "y", "z", "vx", "vy", "vz", "qw", "qx", "qy", "qz"))
    flags += ["--stream", f"pose={f}:t=time"]
    out = tmp_path / "generic.parquet"
    assert main(["import", "--format", "streams", *flags, "--frame", "frd", "--out", str(out), "--quiet"]) == 0
    d = Drive.load(out)
    assert list(d.columns) == list(real.columns)
    for c in real.columns:
        assert np.allclose(d[c], real[c], rtol=1e-12, atol=1e-9), c
    assert d.meta["format"] == "streams" and d.meta["t0_boot_s"] == real.meta["t0_boot_s"]


def test_import_help_says_how(capsys):
    with pytest.raises(SystemExit):
        main(["import", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for s in ("--format", "comma2k19", "forward-left-up", "f_ref", "0 to 2 Hz", "--can-latency", "--stream",
              "NAME=FILE[:KEY=COLUMN,...]"):
        assert s in text, s
