"""Plots of calibration results (matplotlib, Agg backend, written atomically)."""
from __future__ import annotations

import numpy as np

from accelcal.core.atomic import atomic_path
from accelcal.calib.plot_style import (FLOOR, NEGLIGIBLE, RAW, TRUTH, legend_beside, log_positive, overlap_widths,
                                       palette, rolling_rmse, window_samples)


def _pyplot():
    # matplotlib costs 0.24 s of CPU to import; only --plot (and the demo's figure) needs it
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path) -> None:
    suffix = str(path).rsplit(".", 1)[-1].lower() if "." in str(path) else "png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=suffix, dpi=110)


def rmse_curve(model) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(iteration, training RMSE, validation RMSE) in physical units from a model's record.

    The record holds the MSE of the targets normalized to [-1, 1], summed over the outputs; with
    one output the inverse map scales the RMSE by (hi - lo) / 2. With several outputs no single
    scale turns it into m/s^2 (an axis of small span, z, weighs as much as x in the normalized loss:
    a quadrature mean of the scales read 0.15-0.7 m/s^2 where the test table said 0.013-0.031), so
    the curve stays normalized (:func:`rmse_unit` says which).
    """
    it = np.array([r["iteration"] for r in model.record], dtype=float)
    half = 0.5 * (model.y_norm.hi - model.y_norm.lo)
    s = float(half[0]) if len(half) == 1 else 1.0
    tr = np.sqrt(np.array([r["loss"] for r in model.record], dtype=float)) * s
    vals = [r["val_loss"] for r in model.record]
    va = None if any(v is None for v in vals) else np.sqrt(np.array(vals, dtype=float)) * s
    return it, tr, va


def rmse_unit(model) -> str:
    """The unit of :func:`rmse_curve`'s values for ``model``."""
    return "m/s^2" if len(model.y_norm.hi) == 1 else "normalized targets, [-1, 1]"


def plot_report(report, path, *, max_points: int = 4000, summary_rows=None, online_rows=None,
                online_method: str | None = None, floor_of=None) -> None:
    """Write :func:`report_figure` to ``path`` (atomic)."""
    plt = _pyplot()
    fig = report_figure(report, max_points=max_points, summary_rows=summary_rows, online_rows=online_rows,
                        online_method=online_method, floor_of=floor_of)
    _save(fig, path)
    plt.close(fig)


def report_figure(report, *, max_points: int = 4000, summary_rows=None, online_rows=None,
                  online_method: str | None = None, floor_of=None):
    """Per axis, the test-set outputs vs truth and under them each trainer's rolling RMSE against
    the truth (the outputs overlap within a line width; their errors do not), plus the
    RMSE-vs-iteration curves of the networks. One colour per trainer throughout; legends beside
    the panels, never on the data.

    ``summary_rows``: rows over repeats (:func:`accelcal.evaluate.repeat.aggregate`: ``rmse_mean``,
    ``rmse_ci95``, ``unexcited``); given, a panel of the RMSE per trainer and axis with its 95 % CI
    (error bars) is added, unexcited axes hatched, with ``floor_of(row)`` (the row's floor, None for none:
    the demo passes :func:`accelcal.calib.report.protocol_floor`, which this module cannot import, as
    the report imports it) marked on each bar; with
    ``online_rows`` (the same under the online protocol ``online_method``) a second such panel on the
    same scale. The summary panels come first: they are the verdict, the panels below repeat 0's
    evidence. Returns the Figure (unsaved)."""
    plt = _pyplot()
    axes = report.axes
    # a closed-form network (fir) records no iterations: no curve to draw, the title names it
    nets = [k for k, m in report.models.items() if m.is_network and m.record]
    closed = [k for k, m in report.models.items() if m.is_network and not m.record]
    shown = [n for n in report.test["predictions"] if report.models[n].calibrates]  # raw is drawn already
    names = list(dict.fromkeys(shown + nets + [r["trainer"] for r in (summary_rows or [])]))
    colour = dict(zip(names, palette(len(names) + len(axes))))
    summaries = [(summary_rows, None)] if summary_rows else []
    if summary_rows and online_rows:
        summaries.append((online_rows, online_method or "online"))
    heights = [2.0] * len(summaries) + [2.0, 1.3] * len(axes) + ([1.8] if nets else [])
    fig, ax = plt.subplots(len(heights), 1, figsize=(FIG_WIDTH_IN, 1.45 * sum(heights) + 0.6), squeeze=False,
                           gridspec_kw={"height_ratios": heights})
    _fixed_margins(fig, len(heights))
    ax = ax[:, 0]
    for h, (rows, method) in zip(ax, summaries):
        _summary_panel(h, rows, axes, colour, method=method, floor_of=floor_of)
    if len(summaries) > 1:
        ax[1].sharey(ax[0])      # one scale: the drop from offline to online is the bars' height
    ax = ax[len(summaries):]
    which = "repeat 0, " if summaries else ""     # under the summaries: one repeat's evidence
    t = report.test["t"]
    step = max(1, len(t) // max_points)
    win = window_samples(t, 1.0)
    truth_all = report.test["truth"]
    width = overlap_widths(names)
    for k, a in enumerate(axes):
        h, e = ax[2 * k], ax[2 * k + 1]
        h.set_label(f"signal {a}")
        e.set_label(f"error {a}")       # how a caller (tests/test_plots.py) finds the error panels
        h.plot(t[::step], report.test["raw"][::step, k], color=RAW, lw=0.8, label="raw (uncalibrated)")
        h.plot(t[::step], truth_all[::step, k], color=TRUTH, lw=1.0,
               label=f"truth ({report.info.get('scored_against')})")
        for name in shown:
            pred = report.test["predictions"][name]
            h.plot(t[::step], pred[::step, k], color=colour[name], lw=width[name], label=name)
            rm = _row_value(report, name, a, "rmse")
            e.plot(t[::step], rolling_rmse(pred[:, k] - truth_all[:, k], win)[::step], color=colour[name],
                   lw=width[name], label=f"{name}: test RMSE {rm:.3g}" if rm is not None else name)
        fl = _row_value(report, shown[0], a, "floor_filtered") if shown else None
        if fl and fl > NEGLIGIBLE:     # below it the floor measures a truth that does not move
            e.axhline(fl, color=FLOOR, ls="-.", lw=1.0, label=f"floor_filtered {fl:.3g} (true parameters)")
        h.set_ylabel(f"{a} [m/s^2]")
        h.set_title(f"{which}{a}: outputs and truth on the test rows", fontsize=9, loc="left")
        h.tick_params(labelbottom=False)
        legend_beside(h)
        e.sharex(h)
        e.set_ylabel(f"RMSE {a} [m/s^2]", fontsize=8)
        e.set_title(f"{which}{a}: each output minus truth, RMS over {win * float(np.median(np.diff(t))):.2g} s "
                    f"(log scale; lower is better)", fontsize=9, loc="left")
        if e.lines:
            log_positive(e, [ln.get_ydata() for ln in e.lines])
            legend_beside(e)
    ax[2 * len(axes) - 1].set_xlabel("t [s] (test rows)")
    row = 2 * len(axes)
    if nets:
        h = ax[row]
        for name in nets:
            it, tr, va = rmse_curve(report.models[name])
            # a fit stopped after an epoch or two: markers, or a point would not show at all
            mk = "o" if len(it) <= 3 else None
            h.plot(np.maximum(it, 0.5), tr, color=colour[name], lw=width[name], marker=mk,
                   label=f"{name} training")
            if va is not None:
                h.plot(np.maximum(it, 0.5), va, color=colour[name], lw=width[name], ls="--", marker=mk and "s",
                       mfc="none", label=f"{name} validation")
        h.set_xscale("log")
        h.set_yscale("log")
        h.set_xlabel("iteration (0 drawn at 0.5)")
        h.set_ylabel(f"RMSE [{rmse_unit(report.models[nets[0]])}]", fontsize=8)
        h.set_title(f"{which}network training curves: solid training, dashed validation"
                    + (f" ({', '.join(closed)}: closed form, no curve)" if closed else ""), fontsize=9, loc="left")
        legend_beside(h)
    for a in fig.axes:
        _plain_log_labels(a)
    fig.suptitle(f"calibration, reference {report.reference}, features {report.feature_spec.get('name')}, "
                 f"scored against {report.info.get('scored_against')}", y=1.0 - 0.12 / fig.get_size_inches()[1],
                 va="top")
    return fig


#: inches: the figure's width, the y labels' margin, the legends' column beside the panels (the widest
#: legend line, "floor_filtered 0.00511 (true parameters)" at 8 pt, is 2.4 in), the suptitle's margin
#: above, the x labels' below, and the gap between panels that holds a panel's x ticks and the next title
FIG_WIDTH_IN, LEFT_IN, LEGEND_IN, TOP_IN, BOTTOM_IN, GAP_IN = 11.0, 0.85, 2.75, 0.55, 0.5, 0.72


def _fixed_margins(fig, panels: int) -> None:
    """Margins fixed in inches, in place of constrained layout, which measured every text twice per
    draw: 0.7-1.0 s of the demo's 1.5-1.8 s figure (2026-12-25), a tenth of the warm demo (issue 37)."""
    w, h = fig.get_size_inches()
    inner = h - TOP_IN - BOTTOM_IN
    mean_panel = (inner - GAP_IN * (panels - 1)) / panels
    fig.subplots_adjust(left=LEFT_IN / w, right=1.0 - LEGEND_IN / w, top=1.0 - TOP_IN / h, bottom=BOTTOM_IN / h,
                        hspace=GAP_IN / mean_panel)


def _plain_log_labels(ax) -> None:
    """Plain-text tick labels (``6e-03``) on a log axis, in place of matplotlib's mathtext ones
    (6x10^-3): the same ticks and the same thinning of the minor labels, and a third less CPU for
    the demo's figure (measured: savefig 1.0 s against 1.5-1.7 s, 9 panels, 2026-12-25), since every
    mathtext label is parsed and laid out at each draw."""
    import matplotlib.ticker as mt

    class Plain(mt.LogFormatter):
        # LogFormatter picks which ticks to label, but prints one significant digit: on an axis spanning
        # less than a decade (a training curve from 0.0300 to 0.0330) every label read "3e-02"
        def __call__(self, x, pos=None):
            return f"{x:.3g}" if super().__call__(x, pos) else ""

    for axis, scale in ((ax.xaxis, ax.get_xscale()), (ax.yaxis, ax.get_yscale())):
        if scale == "log":
            axis.set_major_formatter(Plain(base=10.0))
            axis.set_minor_formatter(Plain(base=10.0, labelOnlyBase=False))


def _row_value(report, trainer, axis, key):
    for r in report.rows:
        if r.get("trainer") == trainer and r.get("axis") == axis:
            return r.get(key)
    return None


def _summary_panel(h, rows, axes, colour, method: str | None = None, floor_of=None) -> None:
    """Grouped bars: RMSE mean per trainer (groups) and axis (bars), 95 % CI as error bars; one
    colour per axis, none of them a trainer's colour elsewhere in the figure; a black tick on each bar
    at ``floor_of(row)`` (the protocol's floor: floor_blind offline, floor_static online). ``method``:
    the online protocol the rows are under (None: offline)."""
    trainers = list(dict.fromkeys(r["trainer"] for r in rows))
    by = {(r["trainer"], r["axis"]): r for r in rows}
    width = 0.8 / max(1, len(axes))
    x = np.arange(len(trainers))
    edge = palette(len(colour) + len(axes))[len(colour):]    # one colour per axis, none a trainer's
    for k, a in enumerate(axes):
        got = [by.get((t, a), {}) for t in trainers]
        mean = np.array([np.nan if g.get("rmse_mean") is None else g["rmse_mean"] for g in got])
        ci = np.array([0.0 if g.get("rmse_ci95") is None else g["rmse_ci95"] for g in got])
        bars = h.bar(x + (k - (len(axes) - 1) / 2) * width, mean, width, yerr=ci, capsize=2, label=f"axis {a}",
                     color=edge[k], edgecolor="black", lw=0.5)
        for b, g in zip(bars, got):
            if g.get("unexcited"):
                b.set_hatch("//")
        floors = np.array([np.nan if floor_of is None or floor_of(g) is None else floor_of(g) for g in got])
        if np.isfinite(floors).any():
            h.plot(x + (k - (len(axes) - 1) / 2) * width, floors, ls="none", marker="_", ms=9, mew=2,
                   color="black", label="its floor" if k == 0 else None)
    h.set_xticks(x, trainers)
    h.set_yscale("log")
    n = max((r.get("n") or 0 for r in rows), default=0)
    h.set_ylabel("test RMSE [m/s^2]")
    which = ("offline (static map): " if method is None else f"online ({method}): ") if _has_protocol(rows) else ""
    floor = "floor_bl" if method is None else "floor_st"
    h.set_title(f"{which}mean over {n} repeats, error bars 95 % CI (hatched: axis unexcited)"
                + (f"; black tick: {floor}" if floor_of is not None else ""), fontsize=9, loc="left")
    legend_beside(h)


def _has_protocol(rows) -> bool:
    """Whether the rows say which protocol scored them (a demo's do; a bare test's may not)."""
    return any("online" in r for r in rows)


def regression_fit(target: np.ndarray, output: np.ndarray) -> dict:
    """MATLAB ``plotregression``'s figures for one output: the least-squares line
    ``output = slope * target + intercept`` and Pearson's R between them."""
    t = np.asarray(target, dtype=float)
    o = np.asarray(output, dtype=float)
    ok = np.isfinite(t) & np.isfinite(o)
    t, o = t[ok], o[ok]
    if len(t) < 2 or np.ptp(t) == 0:
        return {"slope": None, "intercept": None, "r": None, "n": int(len(t))}
    slope, intercept = np.polyfit(t, o, 1)
    r = float(np.corrcoef(t, o)[0, 1]) if np.std(o) > 0 else None
    return {"slope": float(slope), "intercept": float(intercept), "r": r, "n": int(len(t))}


def regression_stats(report) -> list[dict]:
    """:func:`regression_fit` of every trainer's test output against the truth, per axis."""
    truth = report.test["truth"]
    return [{"trainer": name, "axis": a, **regression_fit(truth[:, k], pred[:, k])}
            for name, pred in report.test["predictions"].items() for k, a in enumerate(report.axes)]


def plot_regression(report, path, *, max_points: int = 4000) -> list[dict]:
    """Calibrated output vs target (the truth scored against) on the test rows, one panel per
    trainer (rows) and axis (columns), with the least-squares fit line, the line output = target and
    R in the title (MATLAB ``plotregression``); returns :func:`regression_stats`."""
    plt = _pyplot()
    stats = regression_stats(report)
    names = list(report.test["predictions"])
    axes = report.axes
    fig, ax = plt.subplots(len(names), len(axes), figsize=(3.4 * len(axes), 3.0 * len(names)), squeeze=False)
    truth = report.test["truth"]
    step = max(1, len(truth) // max_points)
    by = {(s["trainer"], s["axis"]): s for s in stats}
    for i, name in enumerate(names):
        pred = report.test["predictions"][name]
        for k, a in enumerate(axes):
            h = ax[i, k]
            tt, pp = truth[::step, k], pred[::step, k]
            h.plot(tt, pp, ".", ms=1.5, alpha=0.4, color="C0", label="data")
            lo, hi = float(np.nanmin(tt)), float(np.nanmax(tt))
            h.plot([lo, hi], [lo, hi], ":", color="k", lw=0.8, label="output = target")
            s = by[(name, a)]
            if s["slope"] is not None:
                h.plot([lo, hi], [s["slope"] * lo + s["intercept"], s["slope"] * hi + s["intercept"]],
                       color="C3", lw=1.0, label="fit")
                r = "-" if s["r"] is None else f"{s['r']:.5f}"
                h.set_title(f"{name} {a}: R = {r}\noutput ~= {s['slope']:.4f} target + {s['intercept']:.4f}",
                            fontsize=8)
            else:
                h.set_title(f"{name} {a}: target constant, no fit", fontsize=8)
            h.set_xlabel(f"target {a} [m/s^2]", fontsize=8)
            h.set_ylabel(f"output {a} [m/s^2]", fontsize=8)
            h.tick_params(labelsize=7)
            if i == 0 and k == 0:
                h.legend(fontsize=6, loc="upper left")
    fig.suptitle(f"regression on the test rows: output vs {report.info.get('scored_against')}", fontsize=10)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)
    return stats
