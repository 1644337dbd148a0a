"""The default blueprints open on something to see (issue 18), read back from the saved .rrd:
the time panel's timeline, the ego posed where the panel opens and standing on a road surface,
training curves on the timeline that opens, the calibrator's blocks marked on the time plots,
one naming scheme for series, y ranges not set by start-up transients, sweep cells named and
ordered by their parameters."""
from __future__ import annotations

import numpy as np
import pytest
import rerun.blueprint as rrb

from accelcal.core.drive import Drive
from accelcal.evaluate.stress.worst import FinishedCell
from accelcal.viewer import read_recording, save_drive_recording, save_sweep_recording, split_spans
from accelcal.commands.view import preset_values
from accelcal.viewer.sweep_log import cell_name, order_cells
from accelcal.viewer.synthetic import circle_drive


class Trained:
    """A calibration model stand-in with a training record (as calib's trainers write it)."""

    axes = ("x",)
    feature_spec = {"name": "fake"}
    reference = "truth"
    record = [{"iteration": i, "loss": 10.0 ** -i, "val_loss": 2 * 10.0 ** -i, "mu": 1e-3, "grad_norm": 1.0,
               "wall_s": 0.01 * (i + 1), "accepted": True} for i in range(6)]

    def predict(self, drive):
        return (0.98 * drive["a_raw_x"])[:, None]


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    d = circle_drive(20.0, seed=2)
    cols = {k: v[1:] for k, v in d.columns.items()}  # starts at 0.01 s, as a simulated drive's first output does
    cols["a_raw_x"] = cols["a_raw_x"].copy()
    cols["a_raw_x"][:30] += 40.0  # a start-up transient in the first 0.3 s
    drive = Drive(cols, d.meta)
    spans = split_spans(drive, {"fractions": [0.7, 0.15, 0.15]})
    rrd = tmp_path_factory.mktemp("bp") / "cal.rrd"
    res = save_drive_recording(drive, rrd, {"lm": Trained()}, split=spans)
    return drive, spans, res, read_recording(rrd)


def test_time_panel_opens_on_the_drive_timeline_with_the_ego_posed_there(recording):
    drive, _, _, rec = recording
    assert rec.timeline == "time"
    t, trans = rec.column("/world/ego", "Transform3D:translation", "time")
    assert t[0] == 0 and drive.t[0] > 0  # the panel opens at 0: the ego has a pose there
    np.testing.assert_allclose(np.ravel(trans[0]), [drive["x"][0], drive["y"][0], drive["z"][0]], atol=1e-5)
    view = next(v for v in rec.views if v["class"] == "3D")
    # the camera tracks an entity with geometry under the ego (the viewer does not follow a bare transform)
    assert rec.blueprint_rows[view["entity"] + "/EyeControls3D"]["EyeControls3D:tracking_entity"] == "/world/ego/frame"
    assert len(rec.static("/world/ego/frame", "Points3D:positions")) == 8


def test_the_ego_stands_on_a_road_surface(recording):
    drive, _, _, rec = recording
    verts = np.array(rec.static("/world/road/surface", "Mesh3D:vertex_positions")).reshape(-1, 3)
    tris = np.array(rec.static("/world/road/surface", "Mesh3D:triangle_indices")).reshape(-1, 3)
    assert verts[:, 2].max() < 0 and len(tris) > 100  # under the lanes (z = 0)

    def covered(x, y):
        a, b, c = (verts[tris[:, k], :2] for k in range(3))

        def side(p, q):
            return (q[:, 0] - p[:, 0]) * (y - p[:, 1]) - (q[:, 1] - p[:, 1]) * (x - p[:, 0])
        s1, s2, s3 = side(a, b), side(b, c), side(c, a)
        return bool((((s1 >= 0) & (s2 >= 0) & (s3 >= 0)) | ((s1 <= 0) & (s2 <= 0) & (s3 <= 0))).any())

    w, z = drive["qw"], drive["qz"]
    yaw = 2 * np.arctan2(z, w)
    for i in (0, drive.n // 3, drive.n - 1):  # under the whole car wherever it is: +-2.5 m ahead, +-2 m aside
        for fwd, left in ((2.5, 2.0), (2.5, -2.0), (-2.5, 2.0), (-2.5, -2.0)):
            x = drive["x"][i] + fwd * np.cos(yaw[i]) - left * np.sin(yaw[i])
            y = drive["y"][i] + fwd * np.sin(yaw[i]) + left * np.cos(yaw[i])
            assert covered(x, y), (i, fwd, left)


def test_training_curves_show_on_the_timeline_that_opens(recording):
    _, _, _, rec = recording
    t, loss = rec.scalars("/training/log10_loss/lm", timeline="time")
    np.testing.assert_allclose(t, [r["wall_s"] for r in Trained.record], atol=1e-9)
    np.testing.assert_allclose(loss, -np.arange(6), atol=1e-12)
    it, _ = rec.scalars("/training/log10_loss/lm", timeline="iteration")
    np.testing.assert_array_equal(it, np.arange(6))
    # the training row is in the drive tab itself, not only one click away
    drive_tab = next(c for c in rec.containers if c["name"] == "drive")
    assert drive_tab["kind"] == rrb.components.ContainerKind.Vertical.value
    assert any(v["origin"] == "/training/log10_loss" for v in rec.views)


def test_calibration_blocks_are_marked_on_the_time_plots(recording):
    drive, spans, res, rec = recording
    assert set(spans) == {"train", "validation", "test"} and res["spans"] == spans
    t, states = rec.column("/split", "StateChange:state", "time")
    assert [s[0] for s in states] == ["train", "validation", "test"]
    np.testing.assert_allclose(t * 1e-9, [spans[k][0] for k in ("train", "validation", "test")], atol=1e-9)
    assert spans["test"][1] == pytest.approx(drive.t[-1]) and spans["train"][0] == pytest.approx(drive.t[0])
    for plot in ("/error/x", "/error/z"):
        tt, y = rec.scalars(f"{plot}/split/test")
        np.testing.assert_allclose(tt, spans["test"], atol=1e-9)
        lo, hi = rec.blueprint_rows[_view(rec, plot)["entity"] + "/ScalarAxis"]["ScalarAxis:range"]
        assert lo < y[0] < lo + 0.1 * (hi - lo)  # a bar along the bottom of the plot
    assert any(v["class"] == "StateTimeline" and v["origin"] == "/split" for v in rec.views)


def _view(rec, origin):
    return next(v for v in rec.views if v["origin"] == origin)


def test_one_naming_scheme_and_units_in_every_title(recording):
    _, _, _, rec = recording
    names = {e: rec.static(e, "SeriesLines:names")[0] for e in
             ("/accel/x/truth", "/accel/x/raw", "/accel/x/cal/lm", "/error/x/raw", "/error/x/lm")}
    assert names == {"/accel/x/truth": "truth", "/accel/x/raw": "raw", "/accel/x/cal/lm": "lm",
                     "/error/x/raw": "raw error", "/error/x/lm": "lm error"}
    for v in rec.views:
        if v["class"] in ("TimeSeries", "3D", "StateTimeline"):
            assert "[" in v["name"] and "]" in v["name"], v["name"]
    # steering does not share an axis with speed
    assert _view(rec, "/vehicle/speed")["name"] == "speed [m/s]"
    assert _view(rec, "/vehicle/steer")["name"] == "steering angle [rad]"


def test_error_plot_ranges_are_not_set_by_the_first_second(recording):
    drive, _, _, rec = recording
    lo, hi = rec.blueprint_rows[_view(rec, "/error/x")["entity"] + "/ScalarAxis"]["ScalarAxis:range"]
    settled = (drive["a_raw_x"] - drive["f_true_x"])[drive.t > 1.0]
    assert lo < settled.min() and settled.max() < hi < 2.0  # the +40 m/s^2 transient is left out of the scale


def _cell(i, params, trainer="lm"):
    rec = {"scenario": "slalom", "sensor": "automotive", "seed": 0, "trainer": trainer, "protocol": "same",
           "params": params, "label": "automotive" + (f"[{params}]" if params else "")}
    rows = {"x": {"rmse": 0.01 * (i + 1), "raw_rmse": 0.1, "reduction_pct": 90.0 - i}}
    return FinishedCell(index=i, id=f"{i:016x}", status="ok", record=rec, rows=rows)


def test_sweep_cells_are_named_and_ordered_by_their_parameters(tmp_path):
    # store order, and the label's string order, would put 150 < 300 < 50 and the base cell first
    cells = [_cell(0, {}), _cell(1, {"noise.density_ug": 150.0}), _cell(2, {"noise.density_ug": 300.0}),
             _cell(3, {"noise.density_ug": 50.0})]
    presets = preset_values(cells)
    assert presets == {"automotive": {"noise.density_ug": 80.0}}  # the preset's own value (sim/sensor/presets)
    ordered, worst = order_cells(cells, cells[2], presets)
    assert [cell_name(c, presets) for c in ordered] == [
        "slalom, automotive, noise.density_ug=50, seed 0, lm, same",
        "slalom, automotive, noise.density_ug=80 (preset), seed 0, lm, same",
        "slalom, automotive, noise.density_ug=150, seed 0, lm, same",
        "slalom, automotive, noise.density_ug=300, seed 0, lm, same"]
    assert [c.index for c in ordered] == [0, 1, 2, 3] and worst.index == 3 and worst.id == cells[2].id
    rrd = tmp_path / "s.rrd"
    res = save_sweep_recording(cells, rrd, worst=cells[2], source=tmp_path, presets=presets)
    rec = read_recording(rrd)
    assert rec.timeline == "cell"
    _, p = rec.scalars("/sweep/params/noise.density_ug", timeline="cell")
    np.testing.assert_array_equal(p, [50.0, 80.0, 150.0, 300.0])
    doc = rec.static("/sweep/worst", "TextDocument:text")[0]
    assert "noise.density_ug=300" in doc and "smallest RMSE reduction over the axes: 88 %" in doc
    assert "score =" not in doc and res["worst"]["index"] == 3
    table = rec.static("/sweep/table", "TextDocument:text")[0]
    assert table.index("noise.density_ug=50,") < table.index("(preset)") < table.index("noise.density_ug=150")
    bars = [v for v in rec.views if v["class"] == "BarChart"]
    assert bars and all(rec.blueprint_rows[v["entity"] + "/PlotLegend"]["PlotLegend:visible"] is False
                        for v in bars)  # no raw entity path as a legend


def test_calibrate_rerun_marks_the_blocks_it_trained_and_tested_on(tmp_path):
    # the CLI passes calibrate's own cut to the recording: train / validation / test of one drive
    from accelcal.calib.synthetic import synthetic_drive
    from accelcal.cli import main

    d = synthetic_drive(2000, seed=1)
    src, rrd = tmp_path / "d.parquet", tmp_path / "c.rrd"
    d.save(src)
    assert main(["calibrate", str(src), "--trainer", "linear", "--rerun", str(rrd), "--json"]) == 0
    t, states = read_recording(rrd).column("/split", "StateChange:state", "time")
    # the default 70 / 15 / 15 chronological cut of accelcal.calib.protocol.blocks
    np.testing.assert_allclose(t * 1e-9, [d.t[0], d.t[1400], d.t[1700]], atol=1e-9)
