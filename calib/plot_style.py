"""What every figure of the package shares so a person can read it (issue 40): one colour per
series and never the same colour for two series of one figure, legends beside the data rather
than on it, a rolling RMSE for error traces that would overlap, and positive quantities on axes
that start at 0 or are logarithmic.

The palette is matplotlib's qualitative ``tab10`` without its grey (grey is the raw sensor's colour
and black the truth's in every figure here), then the light halves of ``tab20``: 17 colours that
stay apart for readers with the common colour-vision deficiencies as well as tab10 does (Tableau's
design notes, https://www.tableau.com/blog/colors-upgrade-tableau-10-56782). Beyond 17 series the
rest are spread evenly over the ``turbo`` map, so no two series share a colour.
"""
from __future__ import annotations

import numpy as np

#: the raw (uncalibrated) sensor and the truth it is scored against, in every figure
RAW = "0.65"
TRUTH = "black"
#: a floor below this (m/s^2) measures a truth that does not move, not an error; a log axis down to it
#: squashes every trace (the value of :data:`accelcal.calib.report.NEGLIGIBLE`, which imports the plots)
NEGLIGIBLE = 1e-6
#: a floor or other reference level (tab10's grey, which the palette leaves out; drawn dash-dotted)
FLOOR = "#7f7f7f"

_TAB10 = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#bcbd22", "#17becf")
_TAB20_LIGHT = ("#aec7e8", "#ffbb78", "#98df8a", "#ff9896", "#c5b0d5", "#c49c94", "#f7b6d2", "#dbdb8d")
QUALITATIVE = _TAB10 + _TAB20_LIGHT


def palette(n: int, avoid=()) -> list[str]:
    """``n`` distinct colours (hex), none of them in ``avoid`` (colours already taken in the figure)."""
    taken = {str(c).lower() for c in avoid}
    out = [c for c in QUALITATIVE if c not in taken][:n]
    if len(out) < n:
        from matplotlib import colormaps
        from matplotlib.colors import to_hex

        extra = n - len(out)
        # the map's dark ends read as black; stay inside them
        for x in np.linspace(0.08, 0.92, extra):
            c = to_hex(colormaps["turbo"](float(x)))
            while c in taken or c in out:       # two samples that round to one hex: nudge
                x = min(0.999, x + 1e-3)
                c = to_hex(colormaps["turbo"](float(x)))
            out.append(c)
    return out


def legend_beside(ax, handles=None, labels=None, **kw):
    """A legend to the right of ``ax``, outside its data area (constrained layout makes room)."""
    kw = {"loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "borderaxespad": 0.0, "fontsize": 8,
          "frameon": False, **kw}
    if handles is None:
        return ax.legend(**kw)
    return ax.legend(handles, labels, **kw)


def legend_entries(fig) -> tuple[list, list[str]]:
    """Every labelled series of ``fig``'s axes, once per label (in drawing order), for one figure
    legend: a series that keeps its colour across panels is named once."""
    handles, labels = [], []
    for ax in fig.axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    return handles, labels


def overlap_widths(names) -> dict:
    """Line widths, widest first: series that coincide (two trainers stopped at one point) then show
    as a core line inside a halo of the other's colour instead of one hiding the other."""
    names = list(names)
    n = max(1, len(names) - 1)
    return {name: 0.8 + 1.4 * (len(names) - 1 - i) / n for i, name in enumerate(names)}


def rolling_rmse(err: np.ndarray, window: int) -> np.ndarray:
    """RMS of ``err`` over a centred window of ``window`` samples; NaN samples (rows a calibration
    left out) are skipped, a window without a finite sample is NaN."""
    e = np.asarray(err, dtype=float)
    ok = np.isfinite(e)
    sq = np.where(ok, e * e, 0.0)
    w = max(1, min(int(window), len(e)))
    c_sq = np.concatenate([[0.0], np.cumsum(sq)])
    c_n = np.concatenate([[0], np.cumsum(ok)])
    lo = np.clip(np.arange(len(e)) - w // 2, 0, len(e))
    hi = np.clip(lo + w, 0, len(e))
    n = c_n[hi] - c_n[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, np.sqrt(np.maximum(c_sq[hi] - c_sq[lo], 0.0) / np.maximum(n, 1)), np.nan)


def window_samples(t: np.ndarray, seconds: float = 1.0) -> int:
    """Samples in ``seconds`` at the median sample interval of ``t`` (at least 5)."""
    t = np.asarray(t, dtype=float)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    return max(5, int(round(seconds / dt))) if dt > 0 else 5


def log_positive(ax, values) -> None:
    """A log y axis framed on the positive, finite entries of ``values`` (arrays or numbers: RMSEs,
    ratios)."""
    parts = [np.ravel(np.asarray(x, dtype=float)) for x in values if x is not None]
    v = np.concatenate(parts) if parts else np.zeros(0)
    v = v[np.isfinite(v) & (v > 0)]
    ax.set_yscale("log")
    if len(v):
        ax.set_ylim(v.min() / 1.6, v.max() * 1.6)
