"""Issue 40, trajectory: `drive --trajectory` honours the full pose it is given or refuses it, never drops
it (sim/trajectory.py). A tilted pose without z, a pose the dynamic car cannot ride and a bad z value
are each exit 2 with one line on stderr naming the file, the column or flag and the value, and leave
every file in the folder as it was (main 77d1fa2 simulated a level car from each and exited 0)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pcsv
import pytest

from accelcal.cli import main
from faultcase import md5s


def _quat_pitch_roll(pitch, roll):
    """World-from-sensor (w, x, y, z) of a pitch and a roll at zero yaw (z-y-x; Diebel 2006, eq. 297), written
    out here so that this file runs on the old code too."""
    cp, sp, cr, sr = np.cos(0.5 * pitch), np.sin(0.5 * pitch), np.cos(0.5 * roll), np.sin(0.5 * roll)
    return cp * cr, cp * sr, sp * cr, -sp * sr


def _md5s(folder: Path) -> dict[str, str]:
    return md5s(folder)


def _pose(pitch=0.02, roll=0.0, dz=0.0):
    """3 s at 20 Hz along x at 10 m/s, the sensor pitched and rolled by constant angles, its height
    0.5 m rising by ``dz`` over the run: a pose no level car rides."""
    t = np.round(np.arange(61) * 0.05, 6)
    yaw = np.zeros_like(t)
    return {"t": t, "x": 10.0 * t, "y": 0.0 * t, "z": 0.5 + dz * t / t[-1],
            **dict(zip(("qw", "qx", "qy", "qz"), _quat_pitch_roll(pitch + 0 * t, roll + 0 * t))),
            "roll": roll + 0 * t, "pitch": pitch + 0 * t, "yaw": yaw, "heading": yaw}


def _quat(**kw):
    return {k: v for k, v in _pose(**kw).items() if k in ("t", "x", "y", "z", "qw", "qx", "qy", "qz")}


def _no_z(cols):
    return {k: v for k, v in cols.items() if k != "z"}


def _nan_z(cols):
    cols = dict(cols)
    cols["z"] = cols["z"].copy()
    cols["z"][7] = math.nan
    return cols


#: (id, file columns, extra flags, what the one stderr line must hold besides the file's path)
CASES = [
    ("quaternion-pitched-without-z", _no_z(_quat()), [],
     ["columns qw, qx, qy, qz", "pitch 0.02 rad at row 0", "no z", "--map z="]),
    ("quaternion-rolled-without-z", _no_z(_quat(pitch=0.0, roll=-0.05)), [],
     ["columns qw, qx, qy, qz", "roll -0.05 rad at row 0", "no z"]),
    ("rpy-mapped-pitch-without-z",
     {"time": _pose()["t"], "x": _pose()["x"], "y": _pose()["y"], "phi": _pose()["roll"],
      "theta": _pose()["pitch"], "yaw": _pose()["yaw"]}, ["--map", "t=time,roll=phi,pitch=theta"],
     ["column theta", "pitch 0.02 rad", "no z"]),
    ("dynamic-truth-tilted-pose", _quat(), ["--truth", "dynamic"],
     ["--truth", "pitch up to 0.02 rad", "cannot be honoured", "--truth kinematic"]),
    ("dynamic-truth-climbing-z",
     {k: v for k, v in _pose(pitch=0.0, dz=2.0).items() if k in ("t", "x", "y", "z", "heading")},
     ["--truth", "dynamic"], ["--truth", "z over 2 m", "cannot be honoured"]),
    ("non-finite-z", _nan_z(_quat()), [], ["column z", "non-finite value nan at row 7"]),
]


@pytest.mark.parametrize("cols, flags, words", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_a_pose_that_cannot_be_honoured_is_refused(tmp_path, capsys, cols, flags, words):
    csv = tmp_path / "pose.csv"
    pcsv.write_csv(pa.table(cols), csv)
    (tmp_path / "kept.parquet").write_bytes(b"an earlier drive: keep it\n")
    before = _md5s(tmp_path)
    out = tmp_path / "sim.parquet"
    rc = main(["drive", "--trajectory", str(csv), *flags, "--out", str(out)])
    lines = [x for x in capsys.readouterr().err.splitlines() if x.strip()]
    assert rc == 2, lines
    assert len(lines) == 1, lines
    assert str(csv) in lines[0] and all(w in lines[0] for w in words), lines[0]
    assert _md5s(tmp_path) == before and not out.exists()


def test_the_same_poses_are_honoured_where_they_can_be(tmp_path, capsys):
    """The refusals are about the pose, not the file: the tilted pose with its z drives (kinematic), and
    its f_true carries gravity through the pitch (f_x = -g sin(theta) at constant speed)."""
    from accelcal.core.drive import Drive
    from accelcal.sim.vehicle.car import load as load_vehicle

    csv = tmp_path / "pose.csv"
    pcsv.write_csv(pa.table(_quat()), csv)
    out = tmp_path / "sim.parquet"
    assert main(["drive", "--trajectory", str(csv), "--out", str(out), "--json"]) == 0
    d = Drive.load(out)
    g = -float(load_vehicle().model.opt.gravity[2])  # models/car.xml's gravity
    np.testing.assert_allclose(d["f_true_x"], -g * math.sin(0.02), atol=1e-6)
    np.testing.assert_allclose(d["f_true_z"], g * math.cos(0.02), atol=1e-6)
