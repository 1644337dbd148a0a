"""The ladder's figure (``ladder.png``, :func:`accelcal.evaluate.ladder.plot_ladder` writes it): per
preset LM/fir with its 95 % CI against the nonlinear room, the tie line, the corrected crossover and
the rungs outside the datasheet."""
from __future__ import annotations

import textwrap

import numpy as np

from accelcal.calib.plot_style import FLOOR, legend_beside, palette

#: the room's axis is linear below this and logarithmic above (the rungs crowd near 0 on a linear one)
LINTHRESH = 0.05


def ladder_figure(result: dict):
    """The figure of :func:`accelcal.evaluate.ladder.summarize`'s ``result`` (unsaved): one panel per
    preset it ran (:func:`_panel`), stacked."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(result["presets"])
    fig, axes = plt.subplots(len(names), 1, figsize=(8.6, 4.6 * len(names)), layout="constrained", squeeze=False)
    labels = [_panel(ax, result["by_preset"][n], result, n) for ax, n in zip(axes[:, 0], names)]
    fig.canvas.draw()       # the labels' extents are known once the layout is drawn
    renderer = fig.canvas.get_renderer()
    for ax, rs in zip(axes[:, 0], labels):
        placed = [ax.get_legend().get_window_extent(renderer)]
        for r in rs:
            a = ax.annotate(f"{r['rung']:g}", (r["room"], r["lm_over_fir"]), textcoords="offset points",
                            xytext=(7, 6), ha="left", fontsize=8, color=palette(3)[0])
            box = a.get_window_extent(renderer)
            if any(box.overlaps(p) for p in placed):
                a.remove()
            else:
                placed.append(box)
    return fig


def _panel(ax, res: dict, result: dict, name: str) -> list[dict]:
    """One preset's panel; returns the rungs drawn (for their labels).

    LM/fir is a positive ratio: a log axis (2x better and 2x worse equally far from the tie); a CI
    whose t interval reaches 0 or below (two or three seeds) runs to the axis' edge with a marker
    that says so. The room is >= 0: its axis starts at 0, with non-negative ticks only. A rung
    outside the preset's datasheet (``outside_datasheet``) is drawn hollow, and the rooms beyond the
    last rung inside it shaded where the rooms keep the rungs' order. A rung's label that would cover another (or the legend) is left out;
    the caption lists every rung's room. The crossover line is the corrected one (Holm)."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, LogLocator, NullFormatter, NullLocator

    main_c, seed_c, cross_c = palette(3)
    rs = [r for r in res["rungs"] if r["room"] is not None and r["ci95"] is not None]
    x = np.array([r["room"] for r in rs], dtype=float)
    m = np.array([r["lm_over_fir"] for r in rs], dtype=float)
    ci_lo = np.array([r["ci95"][0] for r in rs], dtype=float)
    ci_hi = np.array([r["ci95"][1] for r in rs], dtype=float)
    out = np.array([bool(r.get("outside_datasheet")) for r in rs], dtype=bool)
    seeds = [np.asarray([v for v in (r.get("per_seed") or []) if v is not None and v > 0], dtype=float)
             for r in rs]
    positive = np.concatenate([m[m > 0], ci_lo[ci_lo > 0], ci_hi[ci_hi > 0], *seeds, [1.0]])
    y0, y1 = positive.min() / 2.0, positive.max() * 2.0
    ax.set_yscale("log")
    ax.set_ylim(y0, y1)
    ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(NullFormatter())
    top = max(float(x.max()) * 1.6 if len(x) else 1.0, 2 * LINTHRESH)
    c = res["crossover"]
    if c is not None:   # behind the points: it passes through the crossover rung's own CI bar
        ax.axvline(c["room"], color=cross_c, lw=1.2, ls=":", zorder=0,
                   label=f"crossover: room {c['room']:.3g}\n(Holm-corrected, holds to the top rung)")
    ax.axhline(1.0, color=FLOOR, lw=0.9, ls="--", zorder=0, label="tie (LM = fir)")
    # the band only where the rooms keep the rungs' order across the datasheet's edge (a part with a
    # large fixed nonlinearity, `paper`, has rooms that do not): else it would cover rungs inside
    if out.any() and (not (~out).any() or float(x[out].min()) > float(x[~out].max())):
        edge = (float(x[~out].max()) + float(x[out].min())) / 2 if (~out).any() else 0.0
        ax.axvspan(edge, top, color=FLOOR, alpha=0.12, lw=0, zorder=0, label="rooms of the rungs outside\nthe datasheet")
    lo = np.where(ci_lo > 0, ci_lo, y0)       # a CI reaching <= 0 runs to the axis' edge
    ax.errorbar(x, m, yerr=[m - lo, ci_hi - m], fmt="-", color=main_c, capsize=3, zorder=2)
    ax.plot(x[~out], m[~out], "o", color=main_c, zorder=3, label="LM / fir: mean over seeds,\nbar 95 % CI")
    if out.any():
        ax.plot(x[out], m[out], "o", mfc="white", mec=main_c, zorder=3,
                label="LM / fir, rung outside\nthe datasheet" if (~out).any() else "LM / fir: mean over seeds,\n"
                      "bar 95 % CI (outside the datasheet)")
    if any(len(v) for v in seeds):
        # a little to the right of the mean, or the mean's marker hides them
        for xi, v in zip(x, seeds):
            ax.plot(np.full(len(v), xi * 1.08 + 0.004), v, ".", color=seed_c, ms=5, zorder=3)
        ax.plot([], [], ".", color=seed_c, ms=5, label="one seed (unit)")
    clipped = ci_lo <= 0
    if clipped.any():
        ax.plot(x[clipped], np.full(int(clipped.sum()), y0), "v", color=main_c, ms=7, clip_on=False, zorder=4,
                label="95 % CI reaches 0 or below\n(t interval of few seeds)")
    ax.set_xscale("symlog", linthresh=LINTHRESH, linscale=0.5)
    ax.set_xlim(0.0, top)
    decades = [10.0 ** k for k in range(-6, 7) if 2 * LINTHRESH <= 10.0 ** k <= top]
    ax.xaxis.set_major_locator(FixedLocator([0.0] + decades))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.xaxis.set_minor_locator(NullLocator())
    vary = result["spec"]["vary"]
    rungs = ", ".join(f"{r['rung']:g} -> {r['room']:.3g}" for r in rs)
    ax.set_xlabel(f"nonlinear room: residual / white noise on {result['spec']['ratio_axis']} (test drive)\n"
                  + textwrap.fill(f"point labels: the rung ({vary}); rung -> room: {rungs}", 90), fontsize=9)
    ax.set_ylabel("test RMSE, LM / fir (log; below 1: LM better)")
    t = res.get("trend") or {}
    ax.set_title(f"{result['ladder']}: {vary} on {name}" + (f"; trend: {t['verdict']}" if t else ""), fontsize=9)
    h, lab = ax.get_legend_handles_labels()
    first = [i for i, t in enumerate(lab) if t.startswith("LM / fir")]
    order = first + [i for i in range(len(lab)) if i not in first]
    legend_beside(ax, [h[i] for i in order], [lab[i] for i in order])
    return rs
