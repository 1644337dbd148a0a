"""Scoring (and optionally fitting) in a reference's band: one zero-phase low-pass (band-pass where the
band's low edge is above 0) applied the same way to both sides of a comparison.

A fused pose's specific force (``f_ref``, :mod:`accelcal.real`) is good only in its band (``meta
["references"]["f_ref"]["band_hz"]``, e.g. [0, 2] Hz): above it the pose is smoothed and the raw
accelerometer carries the mount's vibration, which no reference here resolves. An error is therefore
measured on both signals band-limited by the SAME filter: ``RMS(LP(y) - LP(f_ref))``. The filter is
linear (padding included), so that is ``RMS(LP(y - f_ref))``: the in-band part of the error, and a
model that outputs ``f_ref`` exactly scores 0 whatever the filter's edges do.

The filter: a Butterworth of order :data:`ORDER` (``scipy.signal.butter``, second-order sections) at the
band's edges, run forward and backward (``scipy.signal.sosfiltfilt``, odd extension at the ends): zero
phase, magnitude |H(f)|^2, so -6.02 dB (gain 1/2) at each edge and an effective order 2 x ORDER
(Oppenheim & Schafer, *Discrete-Time Signal Processing*, 3rd ed., 2010, sec. 5.1 / problem 5.64 on
zero-phase forward-backward filtering; Gustafsson, IEEE Trans. Signal Processing 44(4), 1996, on its
initial conditions). The sample rate is the drive's nominal one (1 / median step of ``t``: a phone's
accelerometer is irregular-ish, 9.58 +/- 0.3 ms on comma2k19, which the filter treats as uniform).
Each contiguous run of rows is filtered on its own: no sample of one block reaches another. A run's ends
carry the filter's start-up transient (the odd extension at the ends does not continue out-of-band
vibration: a 25-37 Hz shake of 0.5 m/s^2 leaves 0.09 m/s^2 RMS in band over a 6 s run, 0.89 at the
edge), so a score is taken on each run's INTERIOR (:func:`interior`): the rows farther than
:func:`span_s` from either end, whose filtered value the run's own rows determine to 99.9 % of the
impulse response's energy.
"""
from __future__ import annotations

import math

import numpy as np
from scipy import signal

from accelcal.core.errors import BadInput

#: Butterworth order of one pass (the forward-backward filter's magnitude is its square)
ORDER = 4
#: fraction of the zero-phase impulse response's energy within :func:`span_s` of its centre
SPAN_ENERGY = 0.999
#: band assumed for ``f_ref`` when a drive's meta does not give ``references.f_ref.band_hz`` (Hz): the
#: prototype's pose was low-passed at 2 Hz (the comma2k19 pose is 20 Hz; above ~2 Hz its specific force is
#: the differentiated position's noise)
DEFAULT_F_REF_BAND = (0.0, 2.0)


def describe() -> str:
    """The filter in words (the report's header and ``info["band_filter"]``)."""
    return (f"zero-phase Butterworth, order {ORDER} run forward and backward (sosfiltfilt, |H|^2, -6 dB at the "
            "edges), the same filter on both sides")


def check_band(band, field: str = "band_hz") -> tuple[float, float]:
    """``(lo, hi)`` in Hz with 0 <= lo < hi, finite (hi may be inf: no low-pass); BadInput otherwise."""
    try:
        lo, hi = (float(v) for v in band)
    except (TypeError, ValueError):
        raise BadInput(f"must be two numbers [lo, hi] in Hz, got {band!r}", field=field) from None
    if not (math.isfinite(lo) and lo >= 0 and hi > lo and not math.isnan(hi)):
        raise BadInput(f"must be 0 <= lo < hi (Hz), got {band!r}", field=field)
    return lo, hi


def parse_band(text: str, field: str) -> tuple[float, float]:
    """``"0.05,2"`` -> (0.05, 2.0) (BadInput naming ``field`` otherwise)."""
    parts = str(text).replace(" ", "").split(",")
    if len(parts) != 2:
        raise BadInput(f"must be LO,HI in Hz (e.g. 0,2), got {text!r}", field=field)
    try:
        return check_band([float(p) for p in parts], field)
    except ValueError:
        raise BadInput(f"must be LO,HI in Hz (e.g. 0,2), got {text!r}", field=field) from None


def sos(band, rate: float) -> np.ndarray | None:
    """Second-order sections of one pass for ``band`` at ``rate`` Hz; None where the band is everything
    (lo 0 and hi at or above Nyquist)."""
    lo, hi = check_band(band)
    nyq = 0.5 * rate
    low = lo > 0
    high = hi < nyq
    if low and high:
        return signal.butter(ORDER, [lo, hi], btype="bandpass", fs=rate, output="sos")
    if high:
        return signal.butter(ORDER, hi, btype="lowpass", fs=rate, output="sos")
    if low:
        return signal.butter(ORDER, lo, btype="highpass", fs=rate, output="sos")
    return None


def limit(x: np.ndarray, runs, band, rate: float) -> np.ndarray:
    """``x`` (n, ...) band-limited along axis 0, each slice of ``runs`` (contiguous row ranges covering
    the rows to keep) filtered on its own (module docstring); rows outside every run are copied."""
    x = np.asarray(x, dtype=np.float64)
    s = sos(band, rate)
    out = x.copy()
    if s is None:
        return out
    pad = 3 * (2 * len(s) + 1)        # sosfiltfilt's default padlen
    for r in runs:
        seg = x[r]
        if len(seg) < 2:
            continue
        out[r] = signal.sosfiltfilt(s, seg, axis=0, padlen=min(pad, len(seg) - 1))
    return out


def span_s(band, rate: float, energy: float = SPAN_ENERGY) -> float:
    """Half-width (s) of the zero-phase filter's impulse response holding ``energy`` of its energy: how far
    a sample's filtered value reaches in time either way (the guard a cross-validation leaves between its
    test block and the training rows, :mod:`accelcal.calib.folds`). 0 for the identity."""
    s = sos(band, rate)
    if s is None:
        return 0.0
    lo = check_band(band)[0]
    # long enough for the slowest pole to ring out: 40 periods of the lowest edge in the band
    n = int(rate * 40.0 / max(lo if lo > 0 else check_band(band)[1], 1e-3)) | 1
    imp = np.zeros(n)
    imp[n // 2] = 1.0
    h = signal.sosfiltfilt(s, imp)
    e = h * h
    c = n // 2
    total = e.sum()
    acc = e[c]
    k = 0
    while acc < energy * total and k < c:
        k += 1
        acc += e[c - k] + e[c + k]
    return k / rate


def interior(runs, trim: int, n: int) -> np.ndarray:
    """Boolean mask over ``n`` rows: the rows of ``runs`` at least ``trim`` rows from their run's ends."""
    keep = np.zeros(n, dtype=bool)
    for r in runs:
        a, b = r.start + trim, r.stop - trim
        if b > a:
            keep[a:b] = True
    return keep


def trim_rows(band, rate: float) -> int:
    """The rows :func:`interior` leaves out at each end of a run: :func:`span_s` in rows, rounded up."""
    return int(math.ceil(span_s(band, rate) * rate - 1e-9))


def runs_of(rows) -> list[slice]:
    """Row indices (a slice, or a sorted index array) as contiguous slices, in order."""
    if isinstance(rows, slice):
        return [rows]
    rows = np.asarray(rows)
    if not len(rows):
        return []
    cut = np.flatnonzero(np.diff(rows) != 1) + 1
    return [slice(int(r[0]), int(r[-1]) + 1) for r in np.split(rows, cut) if len(r)]


def part_runs(parts) -> list[slice]:
    """The contiguous runs of the concatenation of ``parts`` (each with ``rows`` and ``t``): a run never
    crosses a part's end or a row left out within it."""
    out, at = [], 0
    for p in parts:
        n = len(p.t)
        for r in runs_of(p.rows) if n else ():
            start = at + _position(p.rows, r.start)
            out.append(slice(start, start + (r.stop - r.start)))
        at += n
    return out


def _position(rows, row: int) -> int:
    """Where drive row ``row`` sits within ``rows`` (a slice or a sorted index array)."""
    if isinstance(rows, slice):
        return row - rows.start
    return int(np.searchsorted(rows, row))
