"""Plots of calibration results (matplotlib, Agg backend, written atomically)."""
from __future__ import annotations

import numpy as np

from accelcal.core.atomic import atomic_path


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


def plot_report(report, path, *, max_points: int = 4000, summary_rows=None) -> None:
    """Test-set outputs vs truth per axis, plus the RMSE-vs-iteration curves of the networks.

    ``summary_rows``: rows over repeats (:func:`accelcal.evaluate.repeat.aggregate`: ``rmse_mean``,
    ``rmse_ci95``, ``unexcited``); given, a panel of the RMSE per trainer and axis with its 95 % CI
    (error bars) is added, unexcited axes hatched."""
    plt = _pyplot()
    axes = report.axes
    nets = [k for k, m in report.models.items() if m.is_network]
    nrows = len(axes) + (1 if nets else 0) + (1 if summary_rows else 0)
    fig, ax = plt.subplots(nrows, 1, figsize=(10, 2.6 * nrows), squeeze=False)
    t = report.test["t"]
    step = max(1, len(t) // max_points)
    for k, a in enumerate(axes):
        h = ax[k, 0]
        h.plot(t[::step], report.test["raw"][::step, k], color="0.7", lw=0.8, label="raw")
        h.plot(t[::step], report.test["truth"][::step, k], color="k", lw=1.0,
               label=f"truth ({report.info.get('scored_against')})")
        for name, pred in report.test["predictions"].items():
            if not report.models[name].calibrates:   # the raw output is drawn already
                continue
            h.plot(t[::step], pred[::step, k], lw=0.8, label=name)
        h.set_ylabel(f"{a} [m/s^2]")
        h.legend(loc="upper right", fontsize=7, ncol=6)
    ax[len(axes) - 1, 0].set_xlabel("t [s] (test rows)")
    row = len(axes)
    if summary_rows:
        _summary_panel(ax[row, 0], summary_rows, axes)
        row += 1
    if nets:
        h = ax[row, 0]
        for name in nets:
            it, tr, va = rmse_curve(report.models[name])
            h.plot(np.maximum(it, 0.5), tr, label=f"{name} train")
            if va is not None:
                h.plot(np.maximum(it, 0.5), va, ls="--", label=f"{name} val")
        h.set_xscale("log")
        h.set_yscale("log")
        h.set_xlabel("iteration")
        h.set_ylabel(f"training RMSE [{rmse_unit(report.models[nets[0]])}]", fontsize=8)
        h.legend(fontsize=7, ncol=4)
    fig.suptitle(f"calibration, reference {report.reference}, features {report.feature_spec.get('name')}, "
                 f"scored against {report.info.get('scored_against')}")
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def _summary_panel(h, rows, axes) -> None:
    """Grouped bars: RMSE mean per trainer (groups) and axis (bars), 95 % CI as error bars."""
    trainers = list(dict.fromkeys(r["trainer"] for r in rows))
    by = {(r["trainer"], r["axis"]): r for r in rows}
    width = 0.8 / max(1, len(axes))
    x = np.arange(len(trainers))
    for k, a in enumerate(axes):
        got = [by.get((t, a), {}) for t in trainers]
        mean = np.array([np.nan if g.get("rmse_mean") is None else g["rmse_mean"] for g in got])
        ci = np.array([0.0 if g.get("rmse_ci95") is None else g["rmse_ci95"] for g in got])
        bars = h.bar(x + (k - (len(axes) - 1) / 2) * width, mean, width, yerr=ci, capsize=2, label=a)
        for b, g in zip(bars, got):
            if g.get("unexcited"):
                b.set_hatch("//")
    h.set_xticks(x, trainers)
    h.set_yscale("log")
    n = max((r.get("n") or 0 for r in rows), default=0)
    h.set_ylabel("test RMSE [m/s^2]")
    h.set_title(f"mean over {n} repeats, error bars 95 % CI (hatched: axis unexcited)", fontsize=9)
    h.legend(fontsize=7, ncol=len(axes))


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
