"""A matplotlib PNG of the same panels as the drive blueprint (for reports, and where no
browser can render the web viewer): top view of road, path and traffic; speed/steering;
encoder reference; temperature; per-axis specific force and error."""
from __future__ import annotations

import os
from typing import Mapping

from accelcal.calib.plot_style import legend_entries, log_positive, palette, rolling_rmse, window_samples
from accelcal.core.atomic import atomic_path
from accelcal.core.drive import Drive
from accelcal.core.errors import BadInput
from accelcal.core.vocab import AXES
from accelcal.viewer.calibration_log import model_outputs
from accelcal.viewer.drive_log import _lanes, _traffic


def title(drive: Drive) -> str:
    """``accelcal drive brake seed 0`` for a simulated drive; the file's name for a recording."""
    rec = drive.record
    if rec.provenance.scenario is not None:
        return f"accelcal drive {rec.provenance.scenario} seed {rec.seeds.seed}"
    name = drive.path.name if drive.path is not None else "recording"
    src = rec.provenance.imported_from
    return f"{name} (recording" + (f" imported from {src})" if src and src != name else ")")


#: the colours the panels give their fixed series; a model's colour is none of these
FIXED = {"ego": "tab:blue", "speed": "black", "steer": "tab:brown", "encoder": "tab:purple", "truth": "tab:green",
         "temp": "tab:orange", "raw": "tab:red"}


def plot_drive_png(drive: Drive, path: str | os.PathLike, models: Mapping[str, object] | None = None, *,
                   show_3d: bool = True, dpi: int = 90) -> str:
    import matplotlib  # 0.38 s at start-up; only --png needs it
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not str(path).endswith(".png"):
        raise BadInput(f"output file {os.path.basename(str(path))!r} must end in .png", field="--png")
    fig = drive_figure(drive, models, show_3d=show_3d)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    plt.close(fig)
    return str(path)


def drive_figure(drive: Drive, models: Mapping[str, object] | None = None, *, show_3d: bool = True):
    """The panels as a matplotlib Figure (unsaved). Every series has one colour in every panel and
    no two series share one (the models' colours come from :func:`accelcal.calib.plot_style.palette`
    without the fixed series' colours); one legend under the panels names them all, so none covers
    a trace. The error panels draw each output's RMS error over 1 s on a log axis: the raw error
    (0.1-1 m/s^2) and a calibrated one (0.01) differ tenfold, and signed traces of both overlap."""
    import matplotlib  # as in plot_drive_png
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import to_hex

    c, t = drive.columns, drive.t
    where = str(drive.path or "drive")
    outputs = model_outputs(drive, models)
    colour = dict(zip(outputs, palette(len(outputs), avoid=[to_hex(v) for v in FIXED.values()])))
    axes = [a for a in AXES if f"a_raw_{a}" in c]
    fig = plt.figure(figsize=(16, 10.6), layout="constrained")
    grid = fig.add_gridspec(max(3, len(axes)), 4, width_ratios=[1.3, 1.3, 1.5, 1.5])

    def finish(ax, missing: str):
        # a panel with nothing to draw says what it would need
        if not ax.get_legend_handles_labels()[0] and missing:
            ax.text(0.5, 0.5, f"not in this recording:\n{missing}", ha="center", va="center", color="0.4",
                    transform=ax.transAxes, fontsize=9)
            ax.set_xticks([])
            ax.set_yticks([])

    ax3 = fig.add_subplot(grid[0:2, 0:2])
    if show_3d and all(k in c for k in ("x", "y")):
        for i, (name, pts) in enumerate(_lanes(drive.meta, where)):
            ax3.plot(pts[:, 0], pts[:, 1], color="0.75", lw=1, label="road (lane lines)" if i == 0 else None)
        ax3.plot(c["x"], c["y"], color=FIXED["ego"], lw=1.5, label="ego path")
        ax3.plot(c["x"][-1], c["y"][-1], "s", color=FIXED["ego"], ms=8, label="ego (end)")
        t_tr, vehicles = _traffic(drive.meta, where)
        for i, v in enumerate(vehicles):
            ax3.plot(v["x"], v["y"], color="0.4", lw=0.8, ls="--", label="traffic path" if i == 0 else None)
            ax3.plot(v["x"][-1], v["y"][-1], "s", color="0.4", ms=7, label="traffic (end)" if i == 0 else None)
        # frame the ego's path (the road polylines may run for kilometres beyond it)
        x0, x1, y0, y1 = c["x"].min(), c["x"].max(), c["y"].min(), c["y"].max()
        pad = max(20.0, 0.05 * max(x1 - x0, y1 - y0))
        ax3.set_xlim(x0 - pad, x1 + pad)
        ax3.set_ylim(y0 - pad, y1 + pad)
        if max(x1 - x0, y1 - y0) <= 4 * (min(x1 - x0, y1 - y0) + 2 * pad):
            ax3.set_aspect("equal", adjustable="box")
        ax3.set_xlabel("x east [m]")
        ax3.set_ylabel("y north [m]")
    finish(ax3, "pose columns x, y (the scene)" if show_3d else "the scene (--no-3d)")
    ax3.set_title("scene (top view, world frame): road, ego, traffic [m]")
    ax = fig.add_subplot(grid[2, 0])
    if "v" in c:
        ax.plot(t, c["v"], color=FIXED["speed"], label="speed")
        ax.set_ylabel("speed [m/s]", color=FIXED["speed"])
    if "steer" in c:
        # steering in rad on an axis of its own: it is not on the speed's m/s scale
        ax_s = ax.twinx() if "v" in c else ax
        ax_s.plot(t, c["steer"], color=FIXED["steer"], lw=0.8, label="steering")
        ax_s.set_ylabel("steering [rad]", color=FIXED["steer"])
    ax.set_title("speed [m/s] (left axis) and steering [rad] (right axis)", fontsize=9)
    ax.set_xlabel("time [s]")
    if "v" not in c and "steer" not in c:
        finish(ax, "v, steer")
    ax = fig.add_subplot(grid[2, 1])
    if "a_enc" in c:
        ax.plot(t, c["a_enc"], color=FIXED["encoder"], lw=0.7, label="encoder a_x")
    if "a_kin_x" in c:
        ax.plot(t, c["a_kin_x"], color=FIXED["truth"], label="truth (a_kin_x; f_true in the force panels)")
    ax.set_title("encoder reference vs truth a_x [m/s^2]; temperature [degC]", fontsize=9)
    ax.set_xlabel("time [s]")
    if "temp" in c:
        ax2 = ax.twinx()
        ax2.plot(t, c["temp"], color=FIXED["temp"], lw=1, label="temperature (reading)")
        if "temp_true" in c:    # the die temperature the reading lags (simulated drives)
            ax2.plot(t, c["temp_true"], color=FIXED["temp"], lw=0.8, ls="--", label="temperature (die)")
        ax2.set_ylabel("temp [degC] (dashed: die)" if "temp_true" in c else "temp [degC]", color=FIXED["temp"])
    finish(ax, "" if "temp" in c else "a_enc, temp")
    win = window_samples(t, 1.0)
    for i, a in enumerate(axes):
        ax = fig.add_subplot(grid[i, 2])
        if f"f_true_{a}" in c:
            ax.plot(t, c[f"f_true_{a}"], color=FIXED["truth"], lw=1.2, label="truth")
        ax.plot(t, c[f"a_raw_{a}"], color=FIXED["raw"], lw=0.6, alpha=0.8, label="raw")
        for name, (o, _) in outputs.items():
            if a in o:
                ax.plot(t, o[a], color=colour[name], lw=0.6, label=name)
        ax.set_title(f"specific force {a} [m/s^2]", fontsize=9)
        ax = fig.add_subplot(grid[i, 3])
        if f"f_true_{a}" in c:
            ax.plot(t, rolling_rmse(c[f"a_raw_{a}"] - c[f"f_true_{a}"], win), color=FIXED["raw"], lw=0.8,
                    label="raw")
        for name, (o, truth) in outputs.items():
            col = truth.get(a)
            if a in o and col in c:
                ax.plot(t, rolling_rmse(o[a] - c[col], win), color=colour[name], lw=0.8, label=name)
        ax.set_title(f"error {a}: output - truth, RMS over 1 s [m/s^2] (log)", fontsize=9)
        if ax.lines:
            log_positive(ax, [ln.get_ydata() for ln in ax.lines])
        finish(ax, f"a truth (f_true_{a})")
        if i == len(axes) - 1:
            ax.set_xlabel("time [s]")
    handles, labels = legend_entries(fig)
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncol=min(8, len(labels)), fontsize=8, frameon=False)
    fig.suptitle(f"{title(drive)} ({drive.duration:.0f} s, {drive.rate_hz:.0f} Hz)")
    return fig
