"""Log ``accelcal compare``'s two drives to a Rerun recording: each drive's raw output and residual on the
drive's own "time" timeline, both drives' PSDs on a "frequency_mHz" timeline, the band ratios and the
table. The viewer is handed plain arrays (the command wires :mod:`accelcal.real.bands` to it; neither
imports the other).

Entity layout::

    raw/<axis>/<A|B>           Scalars on "time": the drive's a_raw_<axis> (on its uniform grid)
    residual/<axis>/<A|B>      Scalars on "time": a_raw_<axis> minus the drive's reference
    psd/<axis>/raw_<A|B>       Scalars on "frequency_mHz": log10 of the raw PSD [(m/s^2)^2/Hz]
    psd/<axis>/residual_<A|B>  the same for the residual
    bands/<axis>/raw|residual  BarChart, static: log10(B / A) of the band RMS per band (0: equal)
    table                      TextDocument, static: the command's table

A Rerun time-series view has no log axis, so the PSDs go out as log10 and their x axis, the frequency,
as a sequence timeline in millihertz (one integer per bin: 0.125 Hz bins are 125, 250, ...). The
recording opens on that timeline, on the PSD tab; the "series" tab needs the time panel on "time".
"""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from accelcal.viewer._series import duration_column, send_scalars
from accelcal.viewer.recording import _recording_id, _write, new_recording

FREQ = "frequency_mHz"
AXES = ("x", "y", "z")
#: drive A and B, as in the PNG (tab10's first two, accelcal.calib.plot_style's palette)
COLORS = {"A": (31, 119, 180), "B": (255, 127, 14)}
#: a PSD bin at or below this is logged at it (log10 of 0 has no value)
PSD_FLOOR = 1e-30


def log_compare(rec: rr.RecordingStream, drives: list[dict], *, bands: list[str], ratios: dict, table: str) -> dict:
    """``drives``: per drive {"key": "A"|"B", "label", "reference", "t", "raw": {axis: array}, "residual":
    {axis: array|None}, "freq", "psd_raw": {axis: array}, "psd_residual": {axis: array|None}};
    ``ratios``: {"raw"|"residual": {axis: [B / A per band, None where not defined]}}. Returns entity -> samples."""
    series: dict[str, int] = {}
    for d in drives:
        key, label = d["key"], d["label"]
        tcol = duration_column(np.asarray(d["t"], dtype=np.float64))
        fcol = rr.TimeColumn(FREQ, sequence=np.round(np.asarray(d["freq"]) * 1e3).astype(np.int64))
        for a in AXES:
            path = f"/raw/{a}/{key}"
            series[path] = send_scalars(rec, path, tcol, d["raw"][a], name=f"{key} {label}: a_raw_{a}",
                                        color=COLORS[key])
            path = f"/psd/{a}/raw_{key}"
            series[path] = send_scalars(rec, path, fcol, np.log10(np.maximum(d["psd_raw"][a], PSD_FLOOR)),
                                        name=f"{key} raw: log10 PSD", color=COLORS[key])
            if d["residual"].get(a) is None:
                continue
            path = f"/residual/{a}/{key}"
            series[path] = send_scalars(rec, path, tcol, d["residual"][a],
                                        name=f"{key} {label}: a_raw_{a} - {d['reference']}_{a}", color=COLORS[key])
            path = f"/psd/{a}/residual_{key}"
            series[path] = send_scalars(rec, path, fcol, np.log10(np.maximum(d["psd_residual"][a], PSD_FLOOR)),
                                        name=f"{key} residual: log10 PSD", color=_dim(COLORS[key]))
    for kind in ("raw", "residual"):
        for a in AXES:
            vals = [math.log10(r) if r is not None and r > 0 else 0.0 for r in ratios[kind][a]]
            rec.log(f"/bands/{a}/{kind}", rr.BarChart(np.asarray(vals, dtype=np.float64),
                                                      color=(120, 120, 120)), static=True)
            series[f"/bands/{a}/{kind}"] = len(vals)
    legend = "bands (bar i): " + ", ".join(f"{i} = {b} Hz" for i, b in enumerate(bands))
    rec.log("/table", rr.TextDocument(f"```\n{table}\n```\n\nBar charts: log10(B / A) of the band RMS, "
                                      f"0 where equal or undefined; {legend}.", media_type="text/markdown"),
            static=True)
    return series


def _dim(rgb) -> tuple[int, int, int]:
    return tuple(int(round(c + 0.5 * (255 - c))) for c in rgb)


def compare_blueprint() -> rrb.Blueprint:
    psd = rrb.Vertical(*(rrb.TimeSeriesView(origin=f"/psd/{a}", name=f"{a}: log10 PSD [(m/s^2)^2/Hz] vs frequency [mHz]")
                         for a in AXES), name="PSD")
    series = rrb.Horizontal(
        rrb.Vertical(*(rrb.TimeSeriesView(origin=f"/raw/{a}", name=f"{a}: a_raw [m/s^2] (time panel: time)")
                       for a in AXES)),
        rrb.Vertical(*(rrb.TimeSeriesView(origin=f"/residual/{a}", name=f"{a}: a_raw - reference [m/s^2]")
                       for a in AXES)), name="series")
    bars = rrb.Horizontal(
        rrb.Vertical(*(rrb.BarChartView(origin=f"/bands/{a}/{kind}", name=f"{a} {kind}: log10(B / A) per band",
                                        plot_legend=rrb.PlotLegend(visible=False))
                       for kind in ("raw", "residual") for a in AXES)),
        rrb.TextDocumentView(origin="/table", name="band RMS table"), name="bands")
    return rrb.Blueprint(rrb.Tabs(psd, bars, series, active_tab=0),
                         rrb.TimePanel(timeline=FREQ, play_state="paused", state="expanded"), collapse_panels=True)


def save_compare_recording(path: str | os.PathLike, drives: list[dict], *, bands: list[str], ratios: dict,
                           table: str) -> dict:
    """Write the recording to ``path`` (atomic); ``{"path", "rrd_bytes", "series"}``."""
    out: dict = {}

    def fill(tmp):
        rec = new_recording(_recording_id("compare", [str(d["label"]) for d in drives] + [table]))
        bp = compare_blueprint()
        rec.save(tmp, default_blueprint=bp)
        out["series"] = log_compare(rec, drives, bands=bands, ratios=ratios, table=table)
        return rec, bp

    size = _write(Path(path), fill)
    return {"path": str(path), "rrd_bytes": size, **out}
