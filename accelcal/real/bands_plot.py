"""The PSD overlay of ``accelcal compare --plot``: per axis both drives' raw PSDs, log-log, the bands
shaded alternately and each band's RMS ratio (B / A) written above it, so a reader sees at a glance
where the two drives agree and by how much they differ. House style: :mod:`accelcal.calib.plot_style`
(distinct colours, legend beside the data, positive quantities on log axes)."""
from __future__ import annotations

import numpy as np

from accelcal.calib.plot_style import palette
from accelcal.calib.plots import _pyplot, _save
from accelcal.real.bands import AXES, Comparison, band_label

#: the shade of every other band (light enough that the traces stay the first thing seen)
_SHADE = "#f0f0f0"


def _ratio_text(r) -> str:
    """B / A in at most 5 characters: "x4.1" when B is louder, "1/340" when quieter (a reader compares
    magnitudes, and 0.0029 is harder to read than 1/340)."""
    if r is None:
        return "-"
    if r >= 1:
        return f"x{r:.2g}" if r < 10 else f"x{r:.0f}"
    inv = 1.0 / r
    return f"1/{inv:.2g}" if inv < 10 else f"1/{inv:.0f}"


def plot_comparison(c: Comparison, path, *, label_a: str = "A", label_b: str = "B") -> None:
    """Write the overlay to ``path`` (atomic)."""
    plt = _pyplot()
    fig = comparison_figure(c, label_a=label_a, label_b=label_b)
    _save(fig, path)
    plt.close(fig)


def comparison_figure(c: Comparison, *, label_a: str = "A", label_b: str = "B"):
    """Three panels (x, y, z), one legend below them all (the same two drives in every panel)."""
    plt = _pyplot()
    col_a, col_b = palette(2)
    fig, axes = plt.subplots(3, 1, figsize=(10.0, 10.0), sharex=True, layout="constrained")
    f_max = max(c.a.nyquist_hz, c.b.nyquist_hz)
    f_min = min(c.a.freq[1], c.b.freq[1])
    handles, labels = [], []
    for ax, axis in zip(axes, AXES):
        for d, colour, label in ((c.a, col_a, label_a), (c.b, col_b, label_b)):
            f = d.freq[1:]                       # DC holds only the leakage of the removed mean
            h = ax.loglog(f, np.maximum(d.psd_raw[axis][1:], 1e-300), color=colour, lw=1.4)[0]
            if axis == AXES[0]:
                handles.append(h)
                labels.append(f"{label}: raw output a_raw_*")
            if d.psd_residual.get(axis) is not None:
                h = ax.loglog(f, np.maximum(d.psd_residual[axis][1:], 1e-300), color=colour, lw=0.8, ls="--")[0]
                if axis == AXES[0]:
                    handles.append(h)
                    labels.append(f"{label}: residual a_raw_* - {d.reference}_*")
        vals = np.concatenate([np.asarray(d.psd_raw[axis][1:]) for d in (c.a, c.b)])
        vals = vals[np.isfinite(vals) & (vals > 0)]
        lo, hi = (float(vals.min()), float(vals.max())) if len(vals) else (1e-12, 1.0)
        lo = max(lo, hi * 1e-9)                  # a quiet simulated band must not flatten the rest
        ax.set_ylim(lo / 3, hi * 300)            # two decades above the data for the ratios
        ax.set_xlim(f_min, f_max)
        for i, band in enumerate(c.bands):
            b_lo = max(band[0], f_min)
            b_hi = band[1] if band[1] is not None else f_max
            if i % 2 == 0:
                ax.axvspan(b_lo, b_hi, color=_SHADE, zorder=0, lw=0)
            r = c.ratio("raw", axis, i)
            # staggered heights: the top bands are narrow on a log axis and their labels would touch
            ax.text(np.sqrt(b_lo * b_hi), hi * (60 if i % 2 == 0 else 12), _ratio_text(r), ha="center",
                    va="center", fontsize=9, color="black" if r is not None and 0.5 <= r <= 2 else "#d62728")
        ax.set_ylabel(f"{axis}: PSD [(m/s^2)^2/Hz]")
        ax.grid(True, which="major", color="0.88", lw=0.5)
    # the band edges as the ticks: a reader finds "10-20 Hz" without counting decades
    edges = sorted({b[0] for b in c.bands if b[0] > 0} | {b[1] for b in c.bands if b[1] is not None})
    axes[-1].set_xticks(edges + [f_max], [f"{e:g}" for e in edges] + [f"{f_max:.3g}"])
    axes[-1].set_xticks([], minor=True)
    axes[-1].set_xlabel("frequency [Hz]; shaded and plain stripes: the bands "
                        + ", ".join(band_label(b) for b in c.bands) + " Hz (nyq: each drive's own Nyquist)")
    fig.suptitle("raw accelerometer PSD per axis, B against A; over each band the ratio of band RMS B / A\n"
                 "(black: within 0.5-2x, red: outside; x4 = B four times A, 1/40 = B a fortieth of A)", fontsize=10)
    fig.legend(handles, labels, loc="outside lower center", ncol=2, fontsize=8.5, frameon=False)
    return fig
