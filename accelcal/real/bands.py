"""Band-by-band RMS of two drives' accelerometer output, side by side: is the simulator's sensor the
road's? (``accelcal compare``, issue 36 item 3.)

Per axis and band the RMS of the raw output (``a_raw_*``) and of the residual, raw minus the drive's
reference: ``f_ref_*`` (a real drive's fused-pose specific force), else ``f_band_*`` (a simulated
drive's band-limited truth: what a perfect unit outputs), else ``f_true_*``.

Method: a Welch PSD integrated over each band (Parseval), not zero-phase band-pass filters. The
bins of one PSD tile 0..Nyquist without overlap or gaps, so the seven bands' mean squares add up to
the signal's variance (a filter bank's skirts count a tone near an edge twice or not at all, and
its start-up transients pollute a one-minute record); the edges are sharp to one bin (0.125 Hz with
the default 8 s segments); and a drive of another rate is handled by its own PSD and its own
Nyquist. Welch, "The use of fast Fourier transform for the estimation of power spectra", IEEE
Trans. Audio Electroacoust. 15(2), 1967; Parseval for the one-sided density: the variance is the
integral of the PSD over 0..fs/2 (Bendat & Piersol, "Random Data", 4th ed., eq. 5.12, from memory).

Settings (:data:`SEGMENT_S`, :data:`OVERLAP`, :data:`WINDOW`): Hann segments of 8 s with 50 %
overlap, the drive's mean removed once over the whole record and no per-segment detrend (a
per-segment detrend would take a 0.2 Hz manoeuvre's power out of the lowest band). The mean is
reported on its own row (``mean``): the bands are of the signal about it, so the lowest band is
0 < f < 0.5 Hz and gravity on z does not swamp it. Bin ``k`` stands for the frequency cell
``[f_k - df/2, f_k + df/2]`` clipped to 0..Nyquist, and a band takes the fraction of each cell it
covers (an edge on a bin centre takes half of that bin).

Resolution: the lowest band (0-0.5 Hz) holds four bins of 0.125 Hz; a drive shorter than two
segments (16 s) has fewer than three averaged segments there and is refused (:func:`min_duration`).

Sampling: a drive whose sample interval varies by more than :data:`MAX_JITTER` (1 %) of its median is
first put on a uniform grid at the median step by linear interpolation (said in the result);
below that its rows are taken as uniform at the mean rate ((n - 1) / duration). The prototype real
drive's interval is quantized to 1/32768 s and varies by 0.64 %: it is not resampled. Linear
interpolation onto a grid that drifts through the samples' phases damps the top of the spectrum
(power by 1 - (1 - cos wT)/3 on average, a third at Nyquist: the mean of |(1 - u) + u e^{jwT}|^2 over
u uniform in [0, 1)), which is why a drive that does not need it is left alone.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
from scipy.signal import welch

from accelcal.core.errors import BadInput

AXES = ("x", "y", "z")
#: (lo, hi) Hz; None as the last band's hi: the drive's own Nyquist frequency
BANDS: tuple[tuple[float, float | None], ...] = (
    (0.0, 0.5), (0.5, 2.0), (2.0, 5.0), (5.0, 10.0), (10.0, 20.0), (20.0, 35.0), (35.0, None))
#: Welch segment length (s): 0.125 Hz bins, four in the lowest band
SEGMENT_S = 8.0
#: shortest segment accepted (--segment): 0.25 Hz bins, two in the lowest band
MIN_SEGMENT_S = 4.0
OVERLAP = 0.5
WINDOW = "hann"
#: most spread of the sample interval (relative to its median) taken as uniform sampling
MAX_JITTER = 0.01
#: references, in the order they are looked for, and what each is
REFERENCES = (("f_ref", "a real drive's fused-pose specific force"),
              ("f_band", "a simulated drive's band-limited truth, what a perfect unit outputs"),
              ("f_true", "instantaneous true specific force"))


def band_label(band: tuple[float, float | None]) -> str:
    """``(0.5, 2.0)`` -> ``"0.5-2"``, ``(35, None)`` -> ``"35-nyq"``."""
    lo, hi = band
    return f"{lo:g}-{'nyq' if hi is None else format(hi, 'g')}"


def min_duration(segment_s: float = SEGMENT_S) -> float:
    """Shortest drive compared: two segments, i.e. three half-overlapping ones averaged."""
    return 2.0 * segment_s


@dataclass(frozen=True)
class Resampled:
    """How a drive was put on a uniform grid."""
    jitter: float        # max |dt - median| / median of the original time column
    rows_in: int
    rows_out: int
    hz: float
    method: str = "linear interpolation onto a uniform grid at the median step"

    def to_dict(self) -> dict:
        return {"jitter": self.jitter, "rows_in": self.rows_in, "rows_out": self.rows_out, "hz": self.hz,
                "method": self.method}


@dataclass(frozen=True)
class DriveBands:
    """One drive's band RMS (m/s^2) per axis: ``raw[axis][i]`` for band ``i`` of :data:`BANDS` (None where
    the band is not wholly below this drive's Nyquist), ``residual`` likewise (None for an axis without a
    reference); its PSDs and the uniform series they came from."""
    name: str
    fs_hz: float
    duration_s: float
    reference: str | None                     # "f_ref", "f_band", "f_true" or None
    resampled: Resampled | None
    bands: tuple[tuple[float, float | None], ...]
    mean_raw: dict[str, float]
    mean_residual: dict[str, float | None]
    raw: dict[str, tuple[float | None, ...]]
    residual: dict[str, tuple[float | None, ...] | None]
    freq: np.ndarray = field(repr=False)
    psd_raw: dict[str, np.ndarray] = field(repr=False)
    psd_residual: dict[str, np.ndarray | None] = field(repr=False)
    t: np.ndarray = field(repr=False)
    series_raw: dict[str, np.ndarray] = field(repr=False)
    series_residual: dict[str, np.ndarray | None] = field(repr=False)

    @property
    def nyquist_hz(self) -> float:
        return 0.5 * self.fs_hz

    def edges(self, i: int) -> tuple[float, float] | None:
        """Band ``i``'s (lo, hi) for this drive, None where it does not lie below its Nyquist."""
        return band_edges(self.bands[i], self.nyquist_hz)


@dataclass(frozen=True)
class Comparison:
    """Two drives side by side; ``ratio`` is always B / A (A the first drive named)."""
    a: DriveBands
    b: DriveBands
    segment_s: float

    @property
    def bands(self):
        return self.a.bands

    def ratio(self, kind: str, axis: str, i: int) -> float | None:
        ra, rb = (_get(d, kind, axis, i) for d in (self.a, self.b))
        return None if ra is None or rb is None or ra <= 0 else rb / ra

    def to_dict(self) -> dict:
        """``{"a": {...}, "b": {...}, "ratio_is": "B / A", "bands": [...], "raw": {axis: {band: {rms_a, rms_b,
        ratio}}}, "residual": {...}, "mean": {...}}``."""
        labels = [band_label(b) for b in self.bands]
        out = {"ratio_is": "B / A", "bands": labels,
               "band_edges_hz": {"a": [self.a.edges(i) for i in range(len(labels))],
                                 "b": [self.b.edges(i) for i in range(len(labels))]},
               "method": method_dict(self.segment_s),
               "a": _drive_dict(self.a), "b": _drive_dict(self.b)}
        for kind in ("raw", "residual"):
            out[kind] = {ax: {lab: {"rms_a": _get(self.a, kind, ax, i), "rms_b": _get(self.b, kind, ax, i),
                                    "ratio": self.ratio(kind, ax, i)} for i, lab in enumerate(labels)}
                         for ax in AXES}
        out["mean"] = {ax: {"raw_a": self.a.mean_raw[ax], "raw_b": self.b.mean_raw[ax],
                            "residual_a": self.a.mean_residual[ax], "residual_b": self.b.mean_residual[ax]}
                       for ax in AXES}
        return out


def method_dict(segment_s: float) -> dict:
    return {"psd": "Welch (scipy.signal.welch), one-sided density", "window": WINDOW, "segment_s": segment_s,
            "overlap": OVERLAP, "detrend": "the record's mean removed once (reported as 'mean'); none per segment",
            "band_rms": "sqrt of the PSD integrated over the band (Parseval), partial edge bins by their fraction",
            "resample_above_jitter": MAX_JITTER}


def _drive_dict(d: DriveBands) -> dict:
    return {"name": d.name, "fs_hz": d.fs_hz, "nyquist_hz": d.nyquist_hz, "duration_s": d.duration_s,
            "reference": None if d.reference is None else f"{d.reference}_*",
            "resampled": None if d.resampled is None else d.resampled.to_dict()}


def _get(d: DriveBands, kind: str, axis: str, i: int) -> float | None:
    rows = (d.raw if kind == "raw" else d.residual).get(axis)
    return None if rows is None else rows[i]


def band_edges(band: tuple[float, float | None], nyquist: float) -> tuple[float, float] | None:
    lo, hi = band
    hi = nyquist if hi is None else hi
    return (lo, hi) if hi <= nyquist and hi > lo else None


def band_power(freq: np.ndarray, psd: np.ndarray, lo: float, hi: float, nyquist: float) -> float:
    """The integral of a one-sided PSD over [lo, hi]: each bin's power ``psd[k] * df`` times the fraction
    of its cell ``[f_k - df/2, f_k + df/2]`` clipped to 0..Nyquist that lies inside the band. scipy's
    one-sided density leaves the DC bin (and an even segment's Nyquist bin) undoubled: its power is that of
    the half cell inside 0..Nyquist, which is all of its clipped cell, so one rule holds for every bin."""
    df = float(freq[1] - freq[0])
    cell_lo = np.maximum(freq - 0.5 * df, 0.0)
    cell_hi = np.minimum(freq + 0.5 * df, nyquist)
    overlap = np.clip(np.minimum(cell_hi, hi) - np.maximum(cell_lo, lo), 0.0, None)
    return float(np.sum(psd * df * overlap / (cell_hi - cell_lo)))


def welch_psd(x: np.ndarray, fs: float, segment_s: float = SEGMENT_S) -> tuple[np.ndarray, np.ndarray]:
    """(frequencies, one-sided PSD in units^2/Hz) of ``x`` about its mean (:data:`WINDOW`, :data:`OVERLAP`)."""
    nperseg = int(round(segment_s * fs))
    x = np.asarray(x, dtype=np.float64)
    return welch(x - x.mean(), fs=fs, window=WINDOW, nperseg=nperseg, noverlap=int(nperseg * OVERLAP),
                 detrend=False, scaling="density", return_onesided=True)


def uniform(t: np.ndarray, columns: Mapping[str, np.ndarray], where: str = "drive"
            ) -> tuple[np.ndarray, dict[str, np.ndarray], float, Resampled | None]:
    """(t, columns, fs, how it was resampled or None): the drive's rows as they are where the interval
    varies by at most :data:`MAX_JITTER` (fs = (n - 1) / duration), else linearly interpolated onto a
    grid at the median step over the same span."""
    t = np.asarray(t, dtype=np.float64)
    dt = np.diff(t)
    med = float(np.median(dt))
    if not (med > 0 and np.isfinite(med)):
        raise BadInput(f"the median sample interval is {med!r} s", source=where, field="column t")
    jitter = float(np.max(np.abs(dt - med))) / med
    cols = {k: np.asarray(v, dtype=np.float64) for k, v in columns.items()}
    if jitter <= MAX_JITTER:
        return t, cols, (len(t) - 1) / float(t[-1] - t[0]), None
    n = int(math.floor((t[-1] - t[0]) / med + 1e-9)) + 1
    grid = t[0] + med * np.arange(n)
    out = {k: np.interp(grid, t, v) for k, v in cols.items()}
    return grid, out, 1.0 / med, Resampled(jitter, len(t), n, 1.0 / med)


def pick_reference(columns: Mapping[str, np.ndarray]) -> str | None:
    """The first of :data:`REFERENCES` whose three axes the drive has."""
    for prefix, _ in REFERENCES:
        if all(f"{prefix}_{a}" in columns for a in AXES):
            return prefix
    return None


def drive_bands(columns: Mapping[str, np.ndarray], name: str = "drive", *, segment_s: float = SEGMENT_S,
                bands=BANDS) -> DriveBands:
    """One drive's band RMS per axis of the raw output and of the raw output minus its reference.

    ``columns``: ``t``, ``a_raw_x/y/z`` and optionally a reference's three axes (:func:`pick_reference`).
    BadInput (naming ``name``) for a drive without the raw axes or shorter than :func:`min_duration`."""
    missing = [c for c in ("t", *(f"a_raw_{a}" for a in AXES)) if c not in columns]
    if missing:
        raise BadInput(f"column {missing[0]!r} is missing: compare needs t and a_raw_x/y/z", source=name,
                       field=f"column {missing[0]}")
    if not (np.isfinite(segment_s) and segment_s >= MIN_SEGMENT_S):
        raise BadInput(f"{segment_s!r} s is too short a segment: at least {MIN_SEGMENT_S:g} s, so that the "
                       f"0-{bands[0][1]:g} Hz band holds two bins", field="--segment")
    t = np.asarray(columns["t"], dtype=np.float64)
    duration = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    if duration < min_duration(segment_s):
        raise BadInput(f"the drive lasts {duration:.3g} s; band RMS down to 0-{bands[0][1]:g} Hz needs at least "
                       f"{min_duration(segment_s):g} s (two {segment_s:g} s Welch segments)", source=name,
                       field="column t")
    ref = pick_reference(columns)
    wanted = {f"a_raw_{a}": columns[f"a_raw_{a}"] for a in AXES}
    if ref is not None:
        wanted.update({f"{ref}_{a}": columns[f"{ref}_{a}"] for a in AXES})
    tu, cols, fs, resampled = uniform(t, wanted, name)
    raw, res, psd_raw, psd_res, mean_raw, mean_res, s_raw, s_res = {}, {}, {}, {}, {}, {}, {}, {}
    freq = None
    for a in AXES:
        x = cols[f"a_raw_{a}"]
        s_raw[a], mean_raw[a] = x, float(x.mean())
        freq, psd_raw[a] = welch_psd(x, fs, segment_s)
        raw[a] = _band_rms(freq, psd_raw[a], fs, bands)
        if ref is None:
            s_res[a] = psd_res[a] = res[a] = mean_res[a] = None
            continue
        e = x - cols[f"{ref}_{a}"]
        s_res[a], mean_res[a] = e, float(e.mean())
        _, psd_res[a] = welch_psd(e, fs, segment_s)
        res[a] = _band_rms(freq, psd_res[a], fs, bands)
    return DriveBands(name=name, fs_hz=float(fs), duration_s=duration, reference=ref, resampled=resampled,
                      bands=tuple(bands), mean_raw=mean_raw, mean_residual=mean_res, raw=raw, residual=res,
                      freq=freq, psd_raw=psd_raw, psd_residual=psd_res, t=tu, series_raw=s_raw,
                      series_residual=s_res)


def _band_rms(freq, psd, fs, bands) -> tuple[float | None, ...]:
    out = []
    for band in bands:
        e = band_edges(band, 0.5 * fs)
        out.append(None if e is None else math.sqrt(max(band_power(freq, psd, e[0], e[1], 0.5 * fs), 0.0)))
    return tuple(out)


def compare(a: Mapping[str, np.ndarray], b: Mapping[str, np.ndarray], *, name_a: str = "A", name_b: str = "B",
            segment_s: float = SEGMENT_S) -> Comparison:
    """Both drives' band RMS; ``Comparison.ratio`` is B / A."""
    return Comparison(drive_bands(a, name_a, segment_s=segment_s), drive_bands(b, name_b, segment_s=segment_s),
                      segment_s)
