"""`accelcal view` and accelcal.viewer: what is logged is read back from the .rrd and compared
with the drive's columns, the model's prediction and the sweep store (an independent decode
path: rerun.chunk.RrdReader)."""
from __future__ import annotations

import json
import math
import socket
import urllib.request

import numpy as np
import pytest
import rerun as rr

from accelcal.cli import main
from accelcal.core.drive import Drive, import_table
from accelcal.viewer import WebServer, read_recording
from accelcal.viewer.synthetic import circle_drive

SERIES = {  # entity -> drive column it must equal, sample for sample
    **{f"/accel/{a}/truth": f"f_true_{a}" for a in "xyz"},
    **{f"/accel/{a}/raw": f"a_raw_{a}" for a in "xyz"},
    **{f"/rate/{a}": f"w_true_{a}" for a in "xyz"},
    "/reference/a_enc": "a_enc", "/reference/a_kin_x": "a_kin_x", "/vehicle/speed": "v",
    "/vehicle/steer": "steer", "/sensor/temp": "temp",
}


@pytest.fixture(scope="module")
def drive_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("view") / "circle.parquet"
    circle_drive(20.0, seed=3).save(path)
    return path


@pytest.fixture(scope="module")
def drive(drive_file):
    return Drive.load(drive_file)


def _view(capsys, *argv):
    rc = main(["view", *map(str, argv), "--json"])
    out, err = capsys.readouterr()
    return rc, (json.loads(out) if rc == 0 else None), err


def test_drive_recording_round_trip(tmp_path, capsys, drive_file, drive):
    rrd = tmp_path / "d.rrd"
    rc, res, err = _view(capsys, drive_file, "--save", rrd)
    assert rc == 0, err
    assert res["rrd_bytes"] == rrd.stat().st_size > 0
    rec = read_recording(rrd)
    expected = set(SERIES) | {f"/error/{a}/raw" for a in "xyz"} | {
        "/world", "/world/road/lanes", "/world/path", "/world/ego", "/world/ego/body", "/events",
        "/world/traffic/1", "/world/traffic/1/body", "/world/traffic/2", "/world/traffic/2/body"}
    assert expected <= rec.entity_paths, expected - rec.entity_paths
    for entity, col in SERIES.items():
        t, v = rec.scalars(entity)
        assert len(v) == drive.n, entity
        np.testing.assert_array_equal(v, drive[col], err_msg=entity)
        np.testing.assert_allclose(t, drive.t, atol=1e-9, rtol=0)
    for a in "xyz":
        _, v = rec.scalars(f"/error/{a}/raw")
        np.testing.assert_array_equal(v, drive[f"a_raw_{a}"] - drive[f"f_true_{a}"])
    # the ego box follows the pose: translation and quaternion (MuJoCo wxyz -> Rerun xyzw) per sample
    _, trans = rec.column("/world/ego", "Transform3D:translation", "time")
    _, quat = rec.column("/world/ego", "Transform3D:quaternion", "time")
    np.testing.assert_allclose(np.array(trans).reshape(-1, 3), np.column_stack([drive["x"], drive["y"], drive["z"]]), atol=1e-5)
    np.testing.assert_allclose(np.array(quat).reshape(-1, 4), np.column_stack([drive["qx"], drive["qy"], drive["qz"], drive["qw"]]),
                               atol=1e-6)
    # traffic: one transform per traffic sample, at the traffic's own times
    tr = drive.meta["traffic"]
    t_tr, trans = rec.column("/world/traffic/2", "Transform3D:translation", "time")
    assert len(trans) == len(tr["t"])
    np.testing.assert_allclose(t_tr * 1e-9, tr["t"], atol=1e-9)
    np.testing.assert_allclose(np.array(trans).reshape(-1, 3)[:, :2], np.column_stack([tr["vehicles"][1]["x"],
                                                                        tr["vehicles"][1]["y"]]), atol=1e-4)
    lanes = rec.static("/world/road/lanes", "LineStrips3D:strips")
    assert len(lanes) == len(drive.meta["road"]["lanes"])
    np.testing.assert_allclose(np.array(lanes[0])[:, :2], drive.meta["road"]["lanes"][0]["points"], atol=1e-4)
    # the default blueprint: a 3D view of the world and per-axis force/error plots in a "drive" tab
    views = {(v["class"], v["origin"]) for v in rec.views}
    assert ("3D", "/world") in views
    for a in "xyz":
        assert ("TimeSeries", f"/accel/{a}") in views and ("TimeSeries", f"/error/{a}") in views
    assert "drive" in {c["name"] for c in rec.containers}
    assert "training" not in {c["name"] for c in rec.containers}  # no model, no training tab
    assert rr.get_global_data_recording() is None  # the library never touches the global stream


class AffineModel:
    """A stand-in with the CalibrationModel interface: y = 0.5 * a_raw + 1 on two axes."""

    axes = ("x", "y")
    feature_spec = {"name": "fake"}
    reference = "kinematic"
    record = [{"iteration": i, "loss": 10.0 ** -i, "val_loss": 2 * 10.0 ** -i if i else None, "mu": 1e-3 * 10 ** i,
               "grad_norm": 1.0 / (i + 1), "accepted": True} for i in range(5)]

    def predict(self, drive):
        return np.column_stack([0.5 * drive["a_raw_x"] + 1, 0.5 * drive["a_raw_y"] + 1])


def test_calibration_and_training_logged(tmp_path, drive):
    from accelcal.viewer import save_drive_recording

    rrd = tmp_path / "cal.rrd"
    res = save_drive_recording(drive, rrd, {"fake": AffineModel()})
    assert res["models"] == ["fake"] and res["trained"] == ["fake"]
    rec = read_recording(rrd)
    for j, a in enumerate("xy"):
        _, v = rec.scalars(f"/accel/{a}/cal/fake")
        np.testing.assert_array_equal(v, 0.5 * drive[f"a_raw_{a}"] + 1)
        _, e = rec.scalars(f"/error/{a}/fake")  # kinematic reference -> error against a_kin
        np.testing.assert_array_equal(e, 0.5 * drive[f"a_raw_{a}"] + 1 - drive[f"a_kin_{a}"])
    assert "/accel/z/cal/fake" not in rec.entity_paths
    it, loss = rec.scalars("/training/loss/fake", timeline="iteration")
    np.testing.assert_array_equal(it, np.arange(5))
    np.testing.assert_array_equal(loss, [r["loss"] for r in AffineModel.record])
    it, vl = rec.scalars("/training/val_loss/fake", timeline="iteration")  # the None is skipped
    np.testing.assert_array_equal(it, np.arange(1, 5))
    _, lmu = rec.scalars("/training/log10_mu/fake", timeline="iteration")
    np.testing.assert_allclose(lmu, np.log10([r["mu"] for r in AffineModel.record]), rtol=1e-12)
    assert "training" in {c["name"] for c in rec.containers}
    assert ("TimeSeries", "/training/log10_loss") in {(v["class"], v["origin"]) for v in rec.views}


def test_real_model_from_calibrator(tmp_path, capsys, drive_file, drive):
    from accelcal.calib.api import calibrate

    report = calibrate([drive], trainers=("lm",), axes=("x", "y", "z"), seed=0, options={"lm": {"epochs": 8}})
    model = report.models["lm"]
    mpath = tmp_path / "lm.npz"
    model.save(mpath)
    rrd = tmp_path / "lm.rrd"
    rc, res, err = _view(capsys, drive_file, "--model", f"lm={mpath}", "--save", rrd)
    assert rc == 0, err
    rec = read_recording(rrd)
    pred = model.predict(drive)
    for j, a in enumerate("xyz"):
        _, v = rec.scalars(f"/accel/{a}/cal/lm")
        np.testing.assert_array_equal(v, pred[:, j])
        _, e = rec.scalars(f"/error/{a}/lm")
        np.testing.assert_array_equal(e, pred[:, j] - drive[f"f_true_{a}"])
    it, loss = rec.scalars("/training/loss/lm", timeline="iteration")
    assert len(loss) == len(model.record) > 1
    np.testing.assert_array_equal(loss, [r["loss"] for r in model.record])
    _, mu = rec.scalars("/training/mu/lm", timeline="iteration")
    np.testing.assert_array_equal(mu, [r["mu"] for r in model.record])


def _recording_without_pose(tmp_path, drive) -> Drive:
    import pyarrow as pa
    import pyarrow.csv as pcsv

    csv = tmp_path / "rec.csv"
    pcsv.write_csv(pa.table({"t": drive.t, "a_raw_x": drive["a_raw_x"], "a_raw_y": drive["a_raw_y"],
                             "a_raw_z": drive["a_raw_z"]}), csv)
    rec = import_table(csv)
    rec.save(tmp_path / "rec.parquet")
    return tmp_path / "rec.parquet"


def test_bad_inputs_exit_2(tmp_path, capsys, drive_file, drive):
    nopose = _recording_without_pose(tmp_path, drive)
    # issue 18: a recording without pose is viewed without the 3D scene (it used to exit 2), and says so
    rc, res, err = _view(capsys, nopose, "--save", tmp_path / "a.rrd")
    assert rc == 0 and "no pose (x, y, z, qw..qz): no 3D scene" in err and len(err.strip().splitlines()) == 1
    assert "/world/ego" not in read_recording(tmp_path / "a.rrd").entity_paths
    rc, res, err = _view(capsys, nopose, "--no-3d", "--save", tmp_path / "a.rrd", "--force")  # series only: fine
    assert rc == 0, err
    assert "/world/ego" not in read_recording(tmp_path / "a.rrd").entity_paths
    # a model for other axes / another shape than the drive -> exit 2, and the old file survives
    target = tmp_path / "keep.rrd"
    target.write_bytes(b"old")

    class WrongShape(AffineModel):
        def predict(self, d):
            return np.zeros((d.n, 3))

    class OtherAxes(AffineModel):
        axes = ("x", "w")

    from accelcal.core.errors import BadInput
    from accelcal.viewer import save_drive_recording
    for model, msg in ((WrongShape(), "returned shape"), (OtherAxes(), "axes must be")):
        with pytest.raises(BadInput, match=msg):
            save_drive_recording(drive, target, {"m": model})
        assert target.read_bytes() == b"old"
    for argv, msg in (([tmp_path / "nope.parquet"], "does not exist"),
                      ([drive_file, "--save", tmp_path / "x.txt"], "must end in .rrd"),
                      ([drive_file, "--model", tmp_path / "nope.npz", "--force", "--save", target], "does not exist"),
                      ([drive_file, "--png", tmp_path / "x.jpg", "--save", target], "must end in .png")):
        rc, _, err = _view(capsys, *argv)
        assert rc == 2 and msg in err, (argv, err)
        assert target.read_bytes() == b"old" or argv[-1] != target


def test_model_for_another_feature_set_exits_2(tmp_path, capsys, drive, drive_file):
    from accelcal.calib.api import calibrate

    # trained with the gyro features on a part with a gyro: a recording without w_raw_* cannot feed it
    gyro = Drive({**drive.columns, **{f"w_raw_{a}": drive[f"w_true_{a}"].copy() for a in "xyz"}}, drive.meta)
    model = calibrate([gyro], trainers=("lm",), features="full+gyro", axes=("x",), seed=0,
                      options={"lm": {"epochs": 2}}).models["lm"]
    model.save(tmp_path / "gyro.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a model")
    nopose = _recording_without_pose(tmp_path, drive)
    for model_file, msg in ((tmp_path / "gyro.npz", "does not fit this drive"),
                            (tmp_path / "junk.npz", "not a readable model file")):
        rc, _, err = _view(capsys, nopose, "--no-3d", "--model", model_file, "--save", tmp_path / "g.rrd")
        assert rc == 2 and msg in err and "Traceback" not in err, err
    assert not (tmp_path / "g.rrd").exists()


def _sweep_dir(tmp_path, drive_file):
    """Six cells (2 trainers x 3 seeds), one failed; cell 'c4' is the worst by reduction."""
    d = tmp_path / "sweep"
    d.mkdir()
    cells = []
    for i, (trainer, seed) in enumerate([(tr, s) for s in range(3) for tr in ("lm", "linear")]):
        red = {"c4": 12.5}.get(f"c{i}", 60.0 + 5 * i)
        rows = [{"axis": a, "rmse": 0.01 * (i + 1) + (0.001 if a == "y" else 0), "raw_rmse": 0.2 + 0.01 * i,
                 "reduction_pct": red + (3.0 if a == "y" else 0), "floor_static": 0.006, "floor_filtered": 0.005,
                 "max_error": 0.1, "iterations": 10 + i, "seconds": 0.5, "scored_against": "f_band"} for a in "xy"]
        cells.append({"cell": f"c{i}", "status": "failed" if i == 5 else "ok", "error": "boom" if i == 5 else None,
                      "scenario": "circle", "sensor": "consumer", "seed": seed, "trainer": trainer,
                      "protocol": "same-drive", "params": {"noise.density_ug": 100.0 * (i + 1)},
                      "software_version": "0", "rows": [] if i == 5 else rows, "sim_s": 1.0, "train_s": 2.0})
    # written out of order, as a parallel sweep finishes them
    lines = [json.dumps(c) for c in cells[::-1]]
    (d / "results.jsonl").write_text("\n".join(lines) + "\n")
    (d / "drives").mkdir()
    (d / "drives" / "c4.parquet").write_bytes(drive_file.read_bytes())
    return d, cells


def test_sweep_view(tmp_path, capsys, drive_file, drive):
    d, cells = _sweep_dir(tmp_path, drive_file)
    rc, res, err = _view(capsys, d)
    assert rc == 0, err
    assert res["cells"] == 6 and res["failed"] == 1 and res["worst"]["cell"] == "c4"
    rec = read_recording(d / "sweep.rrd")
    # per-cell series on the "cell" timeline: one sample per finished cell of that trainer
    idx, v = rec.scalars("/sweep/rmse/x/lm", timeline="cell")
    lm_ok = [i for i, c in enumerate(cells) if c["trainer"] == "lm" and c["status"] == "ok"]
    np.testing.assert_array_equal(idx, lm_ok)
    np.testing.assert_array_equal(v, [cells[i]["rows"][0]["rmse"] for i in lm_ok])
    idx, v = rec.scalars("/sweep/reduction_pct/y/linear", timeline="cell")
    lin_ok = [i for i, c in enumerate(cells) if c["trainer"] == "linear" and c["status"] == "ok"]
    np.testing.assert_array_equal(v, [cells[i]["rows"][1]["reduction_pct"] for i in lin_ok])
    idx, p = rec.scalars("/sweep/params/noise.density_ug", timeline="cell")
    np.testing.assert_array_equal(p, [c["params"]["noise.density_ug"] for c in cells])
    bars = rec.static("/sweep/bars/reduction_pct_x", "BarChart:values")[0]
    assert bars["shape"] == [6]  # every cell; the failed one drawn as 0
    np.testing.assert_array_equal(bars["buffer"], [c["rows"][0]["reduction_pct"] for c in cells[:5]] + [0.0])
    t_cells, rows = rec.column("/sweep/cells", "TextLog:text", "cell")
    texts = [r[0] for r in rows]
    # issue 18: cells named by their parameters (no store hash), in their order
    assert len(texts) == 6 and "FAILED: boom" in texts[5]
    assert texts[4].startswith("#4 circle, consumer, noise.density_ug=500, seed 2, lm") and "c4" not in texts[4]
    assert "c4" in rec.static("/sweep/worst", "TextDocument:text")[0]
    # the worst cell's drive, one tab away
    _, v = rec.scalars("/worst_cell/accel/x/raw")
    np.testing.assert_array_equal(v, drive["a_raw_x"])
    assert "/worst_cell/world/ego" in rec.entity_paths
    names = {c["name"] for c in rec.containers}
    assert {"sweep", "worst cell drive"} <= names
    views = {(v["class"], v["origin"]) for v in rec.views}
    assert {("TimeSeries", "/sweep/rmse/x"), ("BarChart", "/sweep/bars/reduction_pct_x"),
            ("3D", "/worst_cell/world")} <= views


def test_sweep_bad_store_exits_2(tmp_path, capsys):
    d = tmp_path / "s"
    d.mkdir()
    rc, _, err = _view(capsys, d)
    assert rc == 2 and "no results.jsonl" in err
    (d / "results.jsonl").write_text('{"cell": 1, "status": "ok", "rows": [{"axis": "x", "rmse": 0.1}]}\n{"cell": 2,\n')
    rc, _, err = _view(capsys, d)
    assert rc == 2 and "results.jsonl:2" in err and "not valid JSON" in err
    (d / "results.jsonl").write_text('{"cell": 1, "status": "done"}\n')
    rc, _, err = _view(capsys, d)
    assert rc == 2 and "'status' is 'done'" in err
    (d / "results.jsonl").write_text("")
    rc, _, err = _view(capsys, d)
    assert rc == 2 and "no finished cells" in err
    assert not (d / "sweep.rrd").exists()


def test_file_size_proportional_to_samples(tmp_path):
    """No per-sample overhead blow-up: bytes per logged sample is flat from 10 s to 80 s."""
    from accelcal.viewer import save_drive_recording

    per = []
    for dur in (10.0, 80.0):
        d = circle_drive(dur, seed=0)
        res = save_drive_recording(d, tmp_path / f"{dur}.rrd")
        per.append(res["rrd_bytes"] / sum(res["series"].values()))
    assert per[1] < 1.1 * per[0], per  # a fixed cost per file only makes the longer one cheaper per sample
    assert per[1] < 64, per  # 8 B value + 8 B time + 16 B row id + offsets, plus little


def _listening_addrs(port: int) -> set[str]:
    out = set()
    for line in open("/proc/net/tcp").read().splitlines()[1:]:
        local, state = line.split()[1], line.split()[3]
        host, p = local.split(":")
        if int(p, 16) == port and state == "0A":
            out.add(socket.inet_ntoa(bytes.fromhex(host)[::-1]))
    return out


def test_serve_localhost_and_stops(tmp_path, capsys, drive):
    from accelcal.viewer import save_drive_recording

    rrd = tmp_path / "s.rrd"
    save_drive_recording(drive, rrd)
    with WebServer(rrd) as server:
        html = urllib.request.urlopen(f"http://127.0.0.1:{server.web_port}/", timeout=10).read()
        assert b"rerun" in html.lower()
        assert _listening_addrs(server.web_port) == {"127.0.0.1"}
        assert _listening_addrs(server.grpc_port) == {"127.0.0.1"}
        proc = server.proc
    assert proc.poll() is not None  # stopped by the context manager
    # the CLI's --serve stops by itself after --serve-seconds
    rc, res, err = _view(capsys, drive.path, "--save", rrd, "--force", "--serve", "--serve-seconds", "1")
    assert rc == 0, err
    assert res["serve"]["url"].startswith("http://127.0.0.1:")
    with socket.socket() as s:
        assert s.connect_ex(("127.0.0.1", res["serve"]["web_port"])) != 0


def test_png_stand_in(tmp_path, capsys, drive_file):
    from PIL import Image

    png = tmp_path / "d.png"
    rc, res, err = _view(capsys, drive_file, "--save", tmp_path / "d.rrd", "--png", png)
    assert rc == 0, err
    img = Image.open(png)
    assert img.format == "PNG" and img.size[0] > 1000
    # not blank: the plots put many colors on the canvas
    assert len(np.unique(np.asarray(img.convert("RGB")).reshape(-1, 3), axis=0)) > 100


def test_time_column_exact(drive):
    """Durations are rounded to the nanosecond, not truncated (0.29 s must not become 289999999 ns)."""
    from accelcal.viewer._series import duration_column

    t = np.array([0.0, 0.29, 0.57, 1e3 + 0.01])
    ns = duration_column(t).times.cast("int64").to_numpy()
    np.testing.assert_array_equal(ns, [0, 290_000_000, 570_000_000, 1_000_010_000_000])
    assert math.isclose(ns[1] * 1e-9, 0.29)


def test_traffic_vehicle_enters_and_leaves(tmp_path, drive):
    """A vehicle seen from traffic.t[start] for m samples: its box appears then and is cleared after."""
    from accelcal.viewer import save_drive_recording

    meta = json.loads(json.dumps(drive.meta))
    v = meta["traffic"]["vehicles"][1]
    start, m = 10, 50
    for k in ("x", "y", "heading"):
        v[k] = v[k][start:start + m]
    v["start"] = start
    d = Drive(dict(drive.columns), meta)
    rec = read_recording(save_drive_recording(d, tmp_path / "t.rrd")["path"])
    t_all = np.array(meta["traffic"]["t"])
    t_tr, trans = rec.column("/world/traffic/2", "Transform3D:translation", "time")
    np.testing.assert_allclose(t_tr * 1e-9, t_all[start:start + m], atol=1e-9)
    np.testing.assert_allclose(np.array(trans).reshape(-1, 3)[:, 0], v["x"], atol=1e-4)
    t_box, _ = rec.column("/world/traffic/2/body", "Boxes3D:half_sizes", "time")
    np.testing.assert_allclose(t_box * 1e-9, [t_all[start]], atol=1e-9)
    t_clear, _ = rec.column("/world/traffic/2", "Clear:is_recursive", "time")
    np.testing.assert_allclose(t_clear * 1e-9, [t_all[start + m]], atol=1e-6)
    with pytest.raises(KeyError):  # the vehicle that stays all drive long is never cleared
        rec.column("/world/traffic/1", "Clear:is_recursive", "time")
    # a track longer than traffic.t allows is bad input
    v["start"] = len(t_all) - 5
    from accelcal.core.errors import BadInput
    with pytest.raises(BadInput, match=r"traffic.vehicles\[1\].x has 50 values"):
        save_drive_recording(Drive(dict(drive.columns), meta), tmp_path / "bad.rrd")
    assert not (tmp_path / "bad.rrd").exists()


def test_sweep_torn_last_line_ignored(tmp_path, capsys, drive_file):
    d, cells = _sweep_dir(tmp_path, drive_file)
    with open(d / "results.jsonl", "a") as fh:
        fh.write('{"cell": "c9", "status": "ok", "ro')  # a write cut short by a kill
    rc, res, err = _view(capsys, d, "--no-worst-drive", "--save", tmp_path / "s.rrd")
    assert rc == 0, err
    assert res["cells"] == 6 and "unterminated last line" in err
    assert res["worst"]["cell"] == "c4" and res["worst_drive"] is None
    assert "/worst_cell/accel/x/raw" not in read_recording(tmp_path / "s.rrd").entity_paths


def test_real_sweep_view_rebuilds_worst_drive(tmp_path, capsys):
    """End to end with the stress tool: a tiny real sweep, then `view DIR` rebuilds the worst drive
    and retrains its cell, and the raw series equals a fresh generate_drive of that cell."""
    out = tmp_path / "sweep"
    rc = main(["stress", "--scenarios", "brake", "--sensors", "consumer", "--seeds", "2", "--trainers", "linear",
               "--duration", "10", "--out", str(out), "--backend", "inline", "--cache", str(tmp_path / "cache"),
               "--json"])
    capsys.readouterr()
    assert rc == 0
    import os
    os.environ["ACCELCAL_CACHE"] = str(tmp_path / "cache")
    try:
        rc, res, err = _view(capsys, out)
    finally:
        os.environ.pop("ACCELCAL_CACHE")
    assert rc == 0, err
    assert res["worst_drive"] and "rebuilt" in res["worst_drive"]
    rec = read_recording(out / "sweep.rrd")
    from accelcal.evaluate.stress.worst import load_results, pick_worst
    from accelcal.sim.pipeline import generate_drive
    worst = pick_worst(load_results(out))
    # cross-drive (the default protocol since issue 16): the view shows the cell's test drive, seed + 1000, same unit
    fresh = generate_drive("brake", sensor="consumer", seed=worst.get("seed") + 1000, unit_seed=worst.get("seed"),
                           duration=10)
    _, v = rec.scalars("/worst_cell/accel/x/raw")
    np.testing.assert_array_equal(v, fresh["a_raw_x"])
    assert "/worst_cell/accel/x/cal/linear" in rec.entity_paths
    # the drive shown is the cell's test drive: all of it is marked test, from its first to its last sample
    t, _ = rec.column("/worst_cell/split", "StateChange:state", "time")
    assert t[0] * 1e-9 == pytest.approx(fresh.t[0])


@pytest.mark.slow
def test_web_viewer_screenshot(tmp_path):
    """benchmarks/view_screenshot.py: headless Chromium renders the served default blueprint."""
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    if shutil.which("chromium") is None:
        pytest.skip("no chromium (apt-get install -y chromium)")
    script = Path(__file__).resolve().parents[1] / "benchmarks" / "view_screenshot.py"
    drive = tmp_path / "d.parquet"
    circle_drive(20.0, seed=0).save(drive)
    out = subprocess.run([sys.executable, str(script), "--drive", str(drive), "--out", str(tmp_path / "shot"),
                          "--no-train", "--json", "--wait", "240"], capture_output=True, text=True, timeout=1200)
    res = json.loads(out.stdout)
    assert res["drive"]["ok"], res["drive"]["attempts"]
    assert Path(res["drive"]["png"]).stat().st_size > 20000
