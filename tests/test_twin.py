"""`accelcal twin`: the simulator's twin of the real comma2k19 minute in tests/data.

The real drive is built here from the segment with this file's own geodesy (WGS-84 ECEF -> geodetic ->
local ENU, the pose quaternion, normal gravity), so the checks do not lean on the import command: the
twin's motion comes from MuJoCo's dynamic car following a path built from the pose's positions, the
oracle ``f_ref`` from the pose's velocity derivative and attitude, two independent models of one motion.

Measured on the minute (consumer preset, windshield mount, seed 0; see the asserts' margins): duration
59.900 s against the real 59.906 s (within one 10 ms output period); the sensor site's path 0.022 m RMS
from the pose's track (0.023 m without aligning the start), its height 0.034 m RMS from pose_u; speed 0.146 m/s RMS against CAN, 0.017 m/s against the pose; f_band against f_ref, both
low-passed at 1 Hz: correlation x 0.988, y 0.839, z 0.937 (y: the road's crossfall and the car's roll on
it are not in the twin, a level-banked road).
"""
from __future__ import annotations

import contextlib
import hashlib
import io
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import butter, sosfiltfilt

from accelcal.cli import main
from accelcal.core.drive import SIM_REQUIRED, Drive

SEGMENT = Path(__file__).parent / "data" / "comma2k19" / "b0c9d2329ad1606b_2018-08-02--08-34-47" / "40"

# WGS-84 (NIMA TR8350.2, 3rd ed., 2000: Table 3.1 defining parameters, eq. 4-1 Somigliana's normal gravity,
# eq. 4-3 its free-air height correction)
A, F = 6378137.0, 1 / 298.257223563
E2 = F * (2 - F)
OMEGA = 7.292115e-5
GM = 3.986004418e14
B = A * (1 - F)


def _geodetic(p):
    """ECEF -> latitude, longitude (rad), ellipsoidal height (m): Bowring-style fixed-point iteration."""
    x, y, z = p.T
    lon = np.arctan2(y, x)
    r = np.hypot(x, y)
    lat = np.arctan2(z, r * (1 - E2))
    for _ in range(8):
        nn = A / np.sqrt(1 - E2 * np.sin(lat) ** 2)
        h = r / np.cos(lat) - nn
        lat = np.arctan2(z, r * (1 - E2 * nn / (nn + h)))
    return lat, lon, h


def _quat_matrix(q):
    """R(q) of Hamilton quaternions [w, x, y, z] (N, 3, 3): v' = q v q* (Shuster 1993, eq. 159 transposed)."""
    w, x, y, z = q.T
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                     np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                     np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], 1)


def build_real(path: Path) -> Drive:
    """The example segment as a real drive file of the issue-36 contract (the columns the twin and this
    test read): accelerometer rows trimmed to the pose's and CAN's span."""
    load = lambda p: np.load(SEGMENT / p, allow_pickle=False)  # noqa: E731
    ta, fa = load("processed_log/IMU/accelerometer/t"), load("processed_log/IMU/accelerometer/value")
    tc, vc = load("processed_log/CAN/speed/t"), load("processed_log/CAN/speed/value").reshape(-1)
    tp, pos = load("global_pose/frame_times"), load("global_pose/frame_positions")
    vel, quat = load("global_pose/frame_velocities"), load("global_pose/frame_orientations")
    keep = (ta >= max(tp[0], tc[0])) & (ta <= min(tp[-1], tc[-1]))
    t = ta[keep]
    frd_to_flu = np.diag([1.0, -1.0, -1.0])
    lat, lon, h = _geodetic(pos)
    up = np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], 1)
    s2 = np.sin(lat) ** 2
    gamma = 9.7803253359 * (1 + 0.00193185265241 * s2) / np.sqrt(1 - E2 * s2)
    m = OMEGA ** 2 * A ** 2 * B / GM
    gamma = gamma * (1 - 2 / A * (1 + F + m - 2 * F * s2) * h + 3 * h ** 2 / A ** 2)
    # specific force in ECEF: d v / dt + 2 Omega x v + normal gravity's magnitude along the ellipsoid normal
    # (the centrifugal part is inside normal gravity; Groves 2013, eq. 5.35 with eq. 2.142)
    f_ecef = np.gradient(vel, tp, axis=0) + 2 * np.cross([0.0, 0.0, OMEGA], vel) + gamma[:, None] * up
    # the dataset's quaternion takes ECEF vectors into the camera frame as q* v q (issue 36's contract note)
    r_ecef_cam = _quat_matrix(quat)
    f_dev = np.einsum("nji,nj->ni", r_ecef_cam, f_ecef) @ frd_to_flu
    f_dev = sosfiltfilt(butter(2, 2.0, fs=20.0, output="sos"), f_dev, axis=0)
    lat0, lon0 = lat[0], lon[0]
    rn = np.array([[-np.sin(lon0), np.cos(lon0), 0.0],
                   [-np.sin(lat0) * np.cos(lon0), -np.sin(lat0) * np.sin(lon0), np.cos(lat0)],
                   [np.cos(lat0) * np.cos(lon0), np.cos(lat0) * np.sin(lon0), np.sin(lat0)]])
    enu, venu = (pos - pos[0]) @ rn.T, vel @ rn.T
    r_enu_flu = np.einsum("ij,njk,kl->nil", rn, r_ecef_cam, frd_to_flu)
    yaw = np.unwrap(np.arctan2(r_enu_flu[:, 1, 0], r_enu_flu[:, 0, 0]))
    pitch = -np.arcsin(np.clip(r_enu_flu[:, 2, 0], -1, 1))
    roll = np.arctan2(r_enu_flu[:, 2, 1], r_enu_flu[:, 2, 2])
    cols = {"t": t - t[0], "v": np.interp(t, tc, vc)}
    for j, a in enumerate("xyz"):
        cols[f"a_raw_{a}"] = (fa[keep] @ frd_to_flu)[:, j]
        cols[f"f_ref_{a}"] = np.interp(t, tp, f_dev[:, j])
    for j, a in enumerate("enu"):
        cols[f"pose_{a}"] = np.interp(t, tp, enu[:, j])
        cols[f"pose_v{a}"] = np.interp(t, tp, venu[:, j])
    for name, ang in (("yaw", yaw), ("pitch", pitch), ("roll", roll)):
        cols[f"pose_{name}"] = np.interp(t, tp, ang)
    meta = {"source": "recording", "format": "comma2k19", "segment": "b0c9d2329ad1606b|2018-08-02--08-34-47/40",
            "t0_boot_s": float(t[0])}
    d = Drive(cols, meta)
    d.save(path)
    return Drive.load(path)


def _cli(*args):
    """``accelcal ARGS`` in this process (the CLI's main, as tests/faultcase.py runs it): rc, stdout, stderr."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main([*map(str, args), "--quiet"])
        except SystemExit as exc:      # argparse's own usage errors
            rc = exc.code
    return subprocess.CompletedProcess(args, rc, out.getvalue(), err.getvalue())


def _lp(x, fs, hz=1.0):
    return sosfiltfilt(butter(2, hz, fs=fs, output="sos"), np.asarray(x, dtype=float))


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    d = tmp_path_factory.mktemp("twin")
    real = build_real(d / "real.parquet")
    r = _cli("twin", d / "real.parquet", "--sensor", "consumer", "--out", d / "twin.parquet", "--json")
    assert r.returncode == 0, r.stderr
    return real, Drive.load(d / "twin.parquet"), json.loads(r.stdout), d


def test_real_builder_is_sane(pair):
    """The test's own pose: its yaw is the velocity's bearing within the mount's few degrees (the
    quaternion convention right), and its f_ref has gravity on z."""
    real = pair[0]
    bearing = np.arctan2(real["pose_vn"], real["pose_ve"])
    diff = np.angle(np.exp(1j * (real["pose_yaw"] - bearing)))
    assert abs(np.degrees(np.median(diff))) < 5.0
    assert 9.5 < float(np.mean(real["f_ref_z"])) < 10.1


def test_twin_is_a_simulated_drive_of_the_real_one(pair):
    real, twin, out, _ = pair
    assert twin.meta["source"] == "sim"
    for c in (*SIM_REQUIRED, "f_band_x", "f_band_y", "f_band_z"):
        assert c in twin.columns, c
    tw = twin.meta["twin"]
    assert tw["of"]["file"] == "real.parquet" and tw["of"]["format"] == "comma2k19"
    assert tw["of"]["segment"] == real.meta["segment"]
    assert tw["sensor"]["preset"] == "consumer" and tw["mount"]["name"] == "windshield"
    assert tw["truth"] == "dynamic" and twin.meta["truth_mode"] == "dynamic"
    assert "enabled" in tw["vibration"] and tw["path"]["grade"]["rows"] > 100
    # same span: the first row at the real drive's first instant, the last within one output period
    period = 1.0 / twin.meta["odr_hz"]
    assert twin.t[0] == pytest.approx(real.t[0], abs=1e-9)
    assert abs((twin.t[-1] - twin.t[0]) - (real.t[-1] - real.t[0])) <= period + 1e-9
    assert out["rows"] == twin.n


def test_twin_follows_the_pose_track_and_speed(pair):
    """Sensor site x, y against the pose's ENU track (start aligned), speed against CAN and the pose."""
    real, twin, _, _ = pair
    ri = lambda c: np.interp(twin.t, real.t, real[c])  # noqa: E731
    de, dn = ri("pose_e") - ri("pose_e")[0], ri("pose_n") - ri("pose_n")[0]
    dist = np.hypot(twin["x"] - twin["x"][0] - de, twin["y"] - twin["y"][0] - dn)
    assert np.sqrt(np.mean(dist ** 2)) < 0.1      # measured 0.022 m
    # the twin's world is the pose's ENU frame itself: no alignment needed (the lever arm taken out right)
    dist = np.hypot(twin["x"] - ri("pose_e"), twin["y"] - ri("pose_n"))
    assert np.sqrt(np.mean(dist ** 2)) < 0.1      # measured 0.023 m
    # and its height climbs the recorded hills (the grade table's integral; 18 m of relief in the minute)
    dz = (twin["z"] - twin["z"][0]) - (ri("pose_u") - ri("pose_u")[0])
    assert np.sqrt(np.mean(dz ** 2)) < 0.2        # measured 0.034 m
    assert np.sqrt(np.mean((twin["v"] - ri("v")) ** 2)) < 0.3      # measured 0.146 m/s (CAN's own scale: 0.8 %)
    speed = np.hypot(ri("pose_ve"), ri("pose_vn"))
    assert np.sqrt(np.mean((twin["v"] - speed) ** 2)) < 0.1       # measured 0.017 m/s


def test_twin_specific_force_against_the_pose(pair):
    """The independent oracle: MuJoCo's f_band against the pose's f_ref, both low-passed at 1 Hz."""
    real, twin, out, _ = pair
    fs = twin.meta["odr_hz"]
    corr = {}
    for a in "xyz":
        ref = np.interp(twin.t, real.t, real[f"f_ref_{a}"])
        corr[a] = float(np.corrcoef(_lp(twin[f"f_band_{a}"], fs), _lp(ref, fs))[0, 1])
    assert corr["x"] >= 0.95, corr      # measured 0.988
    assert corr["y"] >= 0.75, corr      # measured 0.839
    assert corr["z"] >= 0.85, corr      # measured 0.937
    for a in "xyz":   # the command's own report agrees with this computation
        assert out["figures"]["corr_1hz_vs_f_ref"][a] == pytest.approx(corr[a], abs=1e-6)


def test_twin_grade_against_the_pose_vertical_velocity(pair):
    """The road's grade the twin drove (from pose_u along the path) against pose_vu / |pose_v_en|,
    which the path builder never reads."""
    real, twin, _, _ = pair
    ri = lambda c: np.interp(twin.t, real.t, real[c])  # noqa: E731
    grade_v = ri("pose_vu") / np.hypot(ri("pose_ve"), ri("pose_vn"))
    fs = twin.meta["odr_hz"]
    g_twin, g_pose = _lp(twin["grade"], fs), _lp(grade_v, fs)
    assert np.corrcoef(g_twin, g_pose)[0, 1] > 0.95
    assert np.sqrt(np.mean((g_twin - g_pose) ** 2)) < 0.01      # one percent of grade


def test_same_seed_same_bytes_and_a_short_cut(pair, tmp_path):
    real_path = pair[3] / "real.parquet"
    outs = []
    for name in ("a", "b"):
        r = _cli("twin", real_path, "--duration", "5", "--out", tmp_path / f"{name}.parquet")
        assert r.returncode == 0, r.stderr
        outs.append(hashlib.md5((tmp_path / f"{name}.parquet").read_bytes()).hexdigest())
    assert outs[0] == outs[1]
    short = Drive.load(tmp_path / "a.parquet")
    assert abs(short.t[-1] - 5.0) <= 1.0 / short.meta["odr_hz"] + 1e-9
    assert short.meta["twin"]["of"]["duration_cut_s"] == 5.0


def _one_line_exit2(r):
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    return lines[0]


def test_bad_inputs(pair, tmp_path):
    real_path = pair[3] / "real.parquet"
    sim = tmp_path / "sim.parquet"
    assert _cli("drive", "--scenario", "static", "--duration", "3", "--out", sim).returncode == 0
    out = tmp_path / "twin.parquet"
    # a simulated drive: no pose
    line = _one_line_exit2(_cli("twin", sim, "--out", out))
    assert str(sim) in line and "pose_e" in line
    # a table import without the pose columns
    csv = tmp_path / "log.csv"
    t = np.arange(0, 5, 0.01)
    csv.write_text("t,a_raw_x,a_raw_y,a_raw_z\n" + "".join(f"{v:.2f},0.1,0.0,9.8\n" for v in t))
    imported = tmp_path / "imported.parquet"
    assert _cli("import", csv, "--out", imported).returncode == 0
    line = _one_line_exit2(_cli("twin", imported, "--out", out))
    assert str(imported) in line and "pose_e" in line
    # a drive missing one pose column only
    d = Drive.load(real_path)
    del d.columns["pose_u"]
    partial = tmp_path / "partial.parquet"
    d.save(partial)
    line = _one_line_exit2(_cli("twin", partial, "--out", out))
    assert str(partial) in line and "pose_u" in line
    # an unknown preset: the preset lookup's own message
    line = _one_line_exit2(_cli("twin", real_path, "--sensor", "no-such-part", "--out", out))
    from accelcal.core.errors import BadInput
    from accelcal.sim.sensor.spec_file import load_spec
    with pytest.raises(BadInput) as exc:
        load_spec("no-such-part")
    assert str(exc.value) in line
    # bad mount, bad duration
    _one_line_exit2(_cli("twin", real_path, "--mount", "roof", "--out", out))
    _one_line_exit2(_cli("twin", real_path, "--duration", "600", "--out", out))
    assert not out.exists()
    # an existing --out without --force: refused, bytes unchanged
    out.write_bytes(b"keep me")
    before = hashlib.md5(out.read_bytes()).hexdigest()
    line = _one_line_exit2(_cli("twin", real_path, "--duration", "3", "--out", out))
    assert "--force" in line and hashlib.md5(out.read_bytes()).hexdigest() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["imported.parquet", "log.csv", "partial.parquet",
                                                          "sim.parquet", "twin.parquet"]


def test_recorded_path_against_closed_forms():
    """sim/path/recorded.py on tracks whose path, heading, speed and grade are known in closed form."""
    from accelcal.sim.path import recorded

    lever = (0.5, 0.3, 0.6)
    # a circle of radius 200 m at 15 m/s, counter-clockwise: the heading is the tangent, angle + pi/2
    t = np.arange(0.0, 20.0, 0.01)
    ang = 15.0 / 200.0 * t
    e, n = 200.0 * np.cos(ang), 200.0 * np.sin(ang)
    ref, origin = recorded.reference_from_track(t, e, n, np.zeros_like(t), lever_arm=lever,
                                                opts=recorded.PathOptions(grade=False))
    assert origin == 0.0 and ref.t[0] == 0.0 and ref.t[-1] == pytest.approx(t[-1])
    mid = (ref.t > 2) & (ref.t < 18)   # away from the smoothing spline's natural ends
    a = 15.0 / 200.0 * ref.t[mid]
    head = a + np.pi / 2
    assert np.abs(ref.heading[mid] - head).max() < 1e-4
    assert np.abs(ref.speed[mid] - 15.0).max() < 1e-3
    # the chassis origin is the sensor less the lever arm turned by the heading (x forward, y left)
    ex = 200.0 * np.cos(a) - (np.cos(head) * lever[0] - np.sin(head) * lever[1])
    ny = 200.0 * np.sin(a) - (np.sin(head) * lever[0] + np.cos(head) * lever[1])
    assert np.hypot(ref.x[mid] - ex, ref.y[mid] - ny).max() < 2e-3
    # a 3 km straight road whose grade is 4 % plus a 300 m wave, its heights as a tangent plane at the start
    # sees them (the sphere's drop d^2 / 2R below the plane taken off: 0.7 m at 3 km, 4.7e-4 of grade)
    t = np.arange(0.0, 200.0, 0.01)
    d = 15.0 * t
    c, s = np.cos(0.5), np.sin(0.5)
    h = 0.04 * d + 3.0 * np.sin(2 * np.pi * d / 300.0)
    u = h - d ** 2 / (2 * recorded.EARTH_RADIUS_M)
    ref, _ = recorded.reference_from_track(t, c * d, s * d, u, lever_arm=lever)
    rows = np.array(ref.meta["surface"]["grade"])
    # the road's distance is the chassis's arc length from the path's start; the sensor is lever[0] ahead
    dist = rows[:, 0]
    want = 0.04 + 3.0 * 2 * np.pi / 300.0 * np.cos(2 * np.pi * (dist - lever[0]) / 300.0)
    inner = (dist > 100) & (dist < 2900)
    assert np.abs(rows[inner, 1] - want[inner]).max() < 1e-4
    assert np.median(np.diff(dist)) == pytest.approx(recorded.DEFAULT_GRADE_STEP_M)
