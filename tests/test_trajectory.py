"""`accelcal drive --trajectory`: a user's own path through the kinematic truth and the sensor model."""
from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pyarrow.csv as pcsv
import pytest

from accelcal.cli import main
from accelcal.core.drive import Drive
from accelcal.core.errors import BadInput
from accelcal.sim import pipeline, trajectory
from accelcal.sim.vehicle.attitude import euler_zyx

POSE = ("t", "x", "y", "z", "qw", "qx", "qy", "qz")


def _pose_csv(drive: Drive, path, names=POSE, rename=None):
    cols = {(rename or {}).get(k, k): drive.columns[k] for k in names}
    pcsv.write_csv(pa.table(cols), path)
    return path


@pytest.fixture(scope="module")
def kinematic_drives():
    # skidpad: steady turn; slalom: lateral and yaw transients; 10 s each (0.1-0.2 s to simulate)
    return {name: pipeline.generate_drive(name, truth="kinematic", duration=10.0, seed=3)
            for name in ("skidpad", "slalom")}


@pytest.mark.parametrize("name", ["skidpad", "slalom"])
def test_round_trip_of_a_drives_own_pose_reproduces_its_truth(tmp_path, capsys, kinematic_drives, name):
    drive = kinematic_drives[name]
    csv = _pose_csv(drive, tmp_path / "pose.csv")
    out = tmp_path / "again.parquet"
    assert main(["drive", "--trajectory", str(csv), "--seed", "3", "--out", str(out), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["scenario"] == "trajectory pose.csv"
    again = Drive.load(out)
    assert again.n == drive.n
    np.testing.assert_allclose(again.t, drive.t, atol=1e-9)  # rows land on the drive's own instants
    for a in "xyz":
        err = again[f"f_true_{a}"] - drive[f"f_true_{a}"]
        assert np.sqrt(np.mean(err ** 2)) < 1e-3, (name, a)
    np.testing.assert_allclose(np.column_stack([again[c] for c in ("x", "y")]),
                               np.column_stack([drive[c] for c in ("x", "y")]), atol=1e-6)


def test_heading_and_rpy_files_give_the_quaternion_files_drive(tmp_path, kinematic_drives):
    drive = kinematic_drives["slalom"]
    w, x, y, z = (drive[c] for c in ("qw", "qx", "qy", "qz"))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    base = trajectory.generate_drive(_pose_csv(drive, tmp_path / "q.csv"), seed=1)
    heading = tmp_path / "h.csv"
    pcsv.write_csv(pa.table({"time": drive.t, "east": drive["x"], "north": drive["y"], "psi": yaw}), heading)
    by_heading = trajectory.generate_drive(heading, "t=time,x=east,y=north,heading=psi", seed=1)
    rpy = tmp_path / "rpy.csv"
    pcsv.write_csv(pa.table({"t": drive.t, "x": drive["x"], "y": drive["y"], "roll": 0 * yaw, "pitch": 0 * yaw,
                             "yaw": yaw}), rpy)
    by_rpy = trajectory.generate_drive(rpy, seed=1)
    for other in (by_heading, by_rpy):
        np.testing.assert_allclose(other["f_true_y"], base["f_true_y"], atol=1e-9)
    assert by_heading.meta["reference"]["trajectory"]["orientation"] == "heading"


def _write(path, header, rows):
    path.write_text(header + "\n" + "\n".join(",".join(map(str, r)) for r in rows) + "\n")
    return path


def _line(n=30, dt=0.1, v=10.0):
    return [[round(k * dt, 6), k * dt * v, 0.0, 0.0] for k in range(n)]


def _bad_time(rows):
    rows[5][0] = rows[4][0]
    return rows


def _nan(rows):
    rows[7][2] = "nan"
    return rows


def _jump(rows):
    rows[9][1] += 40.0
    return rows


def _spin(rows):
    rows[9][3] = 2.0  # a 2 rad heading step in 0.1 s: 20 rad/s
    return rows


@pytest.mark.parametrize("break_it, column, words", [
    (_bad_time, "column t", "not strictly increasing at row 5"),
    (_nan, "column y", "non-finite value nan at row 7"),
    (_jump, "column x", "position jumps 41 m between rows 8 and 9"),
    (_spin, "column heading", "turns 2 rad between rows 8 and 9"),
    (lambda rows: rows[:3], "column t", "3 rows"),
    (lambda rows: rows[:8], "column t", "spans 0.7 s"),
])
def test_bad_files_exit_2_naming_file_column_and_value(tmp_path, capsys, break_it, column, words):
    csv = _write(tmp_path / "traj.csv", "t,x,y,heading", break_it(_line()))
    out = tmp_path / "o.parquet"
    assert main(["drive", "--trajectory", str(csv), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(csv) in err and column in err and words in err, err
    assert not out.exists()


def test_missing_orientation_and_bad_map_are_bad_input(tmp_path):
    csv = _write(tmp_path / "traj.csv", "t,x,y", [r[:3] for r in _line()])
    with pytest.raises(BadInput, match="no orientation"):
        trajectory.read_trajectory(csv)
    with pytest.raises(BadInput, match="did you mean 'heading'"):
        trajectory.read_trajectory(csv, "headng=y")
    with pytest.raises(BadInput, match="has no column 'psi'"):
        trajectory.read_trajectory(csv, "heading=psi")


# -- the full pose (issue 40): z, roll and pitch honoured, or the pose refused --------------------------

README_EXPORT = {"t": "time", "x": "east", "y": "north"}  # the README's path CSV (z and qw..qz by their names)


@pytest.fixture(scope="module")
def dynamic_drive():
    # the README's example, shortened: a dynamic slalom rolls ~4 deg and heaves, so a level replay
    # of its pose was 0.45 m/s^2 RMS off on y and 0.34 on z (main 77d1fa2); 12 s take ~1 s
    return pipeline.generate_drive("slalom", sensor="paper", truth="dynamic", duration=12.0, seed=0)


def _rms(a: Drive, b: Drive, prefix: str) -> np.ndarray:
    return np.array([np.sqrt(np.mean((a[f"{prefix}_{c}"] - b[f"{prefix}_{c}"]) ** 2)) for c in "xyz"])


def test_readme_round_trip_of_a_dynamic_drives_full_pose(tmp_path, capsys, dynamic_drive):
    """The README's commands on a dynamic drive: its f_true back within 1e-3 m/s^2 RMS per axis (measured
    0.22e-3, 0.86e-3, 0.56e-3: the cubic spline through the 100 Hz pose is the floor, it reads the same
    off the exported samples directly), its angular rate within 1e-3 rad/s, its pose exactly."""
    csv = _pose_csv(dynamic_drive, tmp_path / "path.csv", rename=README_EXPORT)
    out = tmp_path / "mine-sim.parquet"
    assert main(["drive", "--trajectory", str(csv), "--map", "t=time,x=east,y=north", "--sensor", "consumer",
                 "--out", str(out), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["trajectory"]["pose"] == "height, roll and pitch as given"
    again = Drive.load(out)
    np.testing.assert_allclose(again.t, dynamic_drive.t, atol=1e-9)
    assert (_rms(again, dynamic_drive, "f_true") < 1e-3).all(), _rms(again, dynamic_drive, "f_true")
    assert (_rms(again, dynamic_drive, "w_true") < 1e-3).all(), _rms(again, dynamic_drive, "w_true")
    for c in ("x", "y", "z", "qw", "qx", "qy", "qz"):
        np.testing.assert_allclose(again[c], dynamic_drive[c], atol=1e-9, err_msg=c)


def test_a_graded_banked_roads_pose_is_honoured(tmp_path):
    """country-road's hills and banked bends (kinematic truth, the car on the road's surface): gravity
    through the given pitch and roll and the climb's vertical acceleration come back (0.51, 0.25, 0.14
    m/s^2 RMS off with the level car of main 77d1fa2; 1e-5 now)."""
    drive = pipeline.generate_drive("country-road", truth="kinematic", duration=10.0, seed=3)
    roll, pitch, _ = euler_zyx(np.column_stack([drive[c] for c in ("qw", "qx", "qy", "qz")]))
    assert np.abs(roll).max() > 0.01 and np.abs(pitch).max() > 0.01 and np.ptp(drive["z"]) > 1.0
    again = trajectory.generate_drive(_pose_csv(drive, tmp_path / "pose.csv"), seed=3)
    assert (_rms(again, drive, "f_true") < 1e-4).all(), _rms(again, drive, "f_true")


def test_rpy_and_z_give_the_quaternion_files_drive_on_a_tilted_pose(tmp_path, dynamic_drive):
    d = dynamic_drive
    roll, pitch, yaw = euler_zyx(np.column_stack([d[c] for c in ("qw", "qx", "qy", "qz")]))
    base = trajectory.generate_drive(_pose_csv(d, tmp_path / "q.csv"), seed=1)
    rpy = tmp_path / "rpy.csv"
    pcsv.write_csv(pa.table({"t": d.t, "x": d["x"], "y": d["y"], "z": d["z"], "phi": roll, "theta": pitch,
                             "yaw": yaw}), rpy)
    by_rpy = trajectory.generate_drive(rpy, "roll=phi,pitch=theta", seed=1)
    for c in "xyz":
        np.testing.assert_allclose(by_rpy[f"f_true_{c}"], base[f"f_true_{c}"], atol=1e-9)
    assert by_rpy.meta["reference"]["trajectory"]["orientation"] == "rpy"


def test_the_lever_arm_moves_the_chassis_not_the_sensor(tmp_path, dynamic_drive):
    """The file is the sensor's pose: another lever arm puts the chassis elsewhere, the sensor's motion and
    so its specific force stay (the offset is turned by the chassis's full attitude, roll and pitch too)."""
    from accelcal.sim.vehicle.car import VehicleConfig

    csv = _pose_csv(dynamic_drive, tmp_path / "pose.csv")
    far = trajectory.generate_drive(csv, seed=0, vehicle=VehicleConfig(lever_arm=(1.2, -0.4, 0.6)))
    assert (_rms(far, dynamic_drive, "f_true") < 1e-3).all(), _rms(far, dynamic_drive, "f_true")
    np.testing.assert_allclose(far["z"], dynamic_drive["z"], atol=1e-9)


def test_a_level_file_without_z_is_the_level_car_it_always_was(tmp_path, kinematic_drives):
    """No z and a level pose: the car rides at its own height (the z column then says where the sensor
    was), as before issue 40; with the drive's z the same f_true within rounding."""
    drive = kinematic_drives["slalom"]
    no_z = trajectory.generate_drive(_pose_csv(drive, tmp_path / "p.csv", names=("t", "x", "y", "qw", "qx", "qy", "qz")),
                                     seed=3)
    with_z = trajectory.generate_drive(_pose_csv(drive, tmp_path / "pz.csv"), seed=3)
    assert no_z.meta["reference"]["trajectory"]["pose"] == "level car (no z column)"
    np.testing.assert_allclose(no_z["f_true_z"], with_z["f_true_z"], atol=1e-9)
    np.testing.assert_allclose(no_z["z"], drive["z"], atol=1e-9)
