"""A recorded stream on its own clock, and its alignment onto the accelerometer's rows.

A real log is several streams, each sampled when its sensor or bus delivered (the CAN frames of a car
at irregular steps from under 1 ms to 26 ms, a GNSS fix every 100 ms, a pose per video frame). A drive
file has one row per accelerometer sample, so every other stream is brought onto those instants:

* a ``smooth`` stream (a speed, a pose, a gyro) by linear interpolation between the two samples around
  the row: a quantity that moves continuously is read between its samples;
* a ``causal`` stream (a GNSS fix: an event that arrives) by the last sample at or before the row
  (zero-order hold): a row never sees a sample newer than itself.

Nothing is invented across a gap: a smooth stream whose two samples around a row are more than
:data:`GAP_STEPS` times its median step apart gives that row no value (the row is masked), and a causal
stream gives none to a row before its first sample, nor one held for longer than that past its last.
Inside a causal stream's span a long hold is kept (its age is a column) and reported. Why 5x: the
CAN streams of the example segment step by up to 2.4x their median (26 ms against 11 ms) without a
lost frame, the GNSS fixes by up to 2x; 5x is twice the largest step a healthy stream shows there,
and short enough that a linear interpolation over it on a 100 Hz IMU-rate quantity misses little.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from accelcal.core.errors import BadInput

ALIGNMENTS = ("smooth", "causal")
#: a step longer than this many times the stream's median step is a gap nothing is interpolated across
GAP_STEPS = 5.0
#: the largest share of a stream's rows that may be non-finite and still be masked (reported), not refused
MAX_NONFINITE_FRACTION = 0.05
#: the fewest samples a stream may have (a line needs two points; a median step needs a few steps)
MIN_SAMPLES = 3


@dataclass(frozen=True)
class Stream:
    """One stream: ``t`` (s, one clock for every stream of a log) and ``values`` (n, k), one named
    column per value column; ``alignment`` says how it is aligned; ``source`` names it in messages."""

    name: str
    t: np.ndarray
    values: np.ndarray
    columns: tuple[str, ...]
    alignment: str = "smooth"
    source: str = ""
    #: the time array's name in messages (a comma2k19 pose's is ``frame_times``)
    t_field: str = "t"

    @property
    def where(self) -> str:
        return self.source or self.name

    def validate(self) -> "Stream":
        """BadInput naming the stream for what no alignment can use: a time column that is not 1-D, not
        finite or not strictly increasing; values of another length or shape than the columns say;
        fewer than :data:`MIN_SAMPLES` samples. Non-finite *values* are left to :func:`drop_nonfinite`."""
        w = self.where
        if self.alignment not in ALIGNMENTS:
            raise BadInput(f"stream alignment {self.alignment!r} is not one of {', '.join(ALIGNMENTS)}", source=w,
                           field="alignment")
        t, v = self.t, self.values
        if not (isinstance(t, np.ndarray) and np.issubdtype(t.dtype, np.number)) or t.ndim != 1:
            raise BadInput(f"{self.t_field} is not a 1-D numeric array (shape {getattr(t, 'shape', None)}, "
                           f"dtype {getattr(t, 'dtype', type(t).__name__)})", source=w, field=self.t_field)
        if not (isinstance(v, np.ndarray) and np.issubdtype(v.dtype, np.number)):
            raise BadInput(f"values are not numeric (dtype {getattr(v, 'dtype', type(v).__name__)})",
                           source=w, field="value")
        k = len(self.columns)
        if v.ndim != 2 or v.shape[1] != k:
            raise BadInput(f"values have shape {v.shape}, expected (n, {k}) for {', '.join(self.columns)}",
                           source=w, field="value")
        if len(t) != len(v):
            raise BadInput(f"{len(t)} times but {len(v)} values: the stream's t and value differ in length",
                           source=w, field=self.t_field)
        if len(t) < MIN_SAMPLES:
            raise BadInput(f"{len(t)} samples: a stream needs at least {MIN_SAMPLES}", source=w, field=self.t_field)
        bad = ~np.isfinite(t)
        if bad.any():
            i = int(np.argmax(bad))
            raise BadInput(f"{self.t_field} is not finite at sample {i} ({float(t[i])!r})", source=w, field=self.t_field)
        dt = np.diff(t)
        if (dt <= 0).any():
            i = int(np.argmax(dt <= 0))
            raise BadInput(f"{self.t_field} is not strictly increasing at sample {i + 1} ({float(t[i])!r} -> "
                           f"{float(t[i + 1])!r})", source=w, field=self.t_field)
        return self

    @property
    def median_step(self) -> float:
        return float(np.median(np.diff(self.t)))

    def shifted(self, dt: float) -> "Stream":
        """The stream with every time ``dt`` earlier (a bus latency taken out)."""
        return Stream(self.name, self.t - dt, self.values, self.columns, self.alignment, self.source, self.t_field)


def drop_nonfinite(s: Stream, max_fraction: float = MAX_NONFINITE_FRACTION) -> tuple[Stream, dict | None]:
    """The stream without its samples that have a non-finite value, and a finding (None if none):
    a few NaN rows of a logger are masked (the alignment then bridges them only where the hole is no
    gap) and reported; more than ``max_fraction`` of the rows refused (BadInput naming the stream)."""
    bad = ~np.isfinite(s.values).all(axis=1)
    n_bad = int(bad.sum())
    if not n_bad:
        return s, None
    i = int(np.argmax(bad))
    if n_bad > max_fraction * len(bad) or len(bad) - n_bad < MIN_SAMPLES:
        raise BadInput(f"{n_bad} of its {len(bad)} samples have a non-finite value (first at sample {i}, t = "
                       f"{float(s.t[i]):.6g}): more than {100 * max_fraction:g} % is no stream to interpolate",
                       source=s.where, field="value")
    out = Stream(s.name, s.t[~bad], s.values[~bad], s.columns, s.alignment, s.source, s.t_field)
    return out, {"stream": s.name, "nonfinite_samples": n_bad, "first_t": float(s.t[i]),
                 "text": f"{s.where}: {n_bad} samples with a non-finite value masked (first at t = "
                         f"{float(s.t[i]):.3f} s); rows are interpolated across them only where the hole is "
                         f"shorter than {GAP_STEPS:g} median steps"}


@dataclass(frozen=True)
class Aligned:
    """A stream on the rows: ``values`` (rows, k), ``ok`` (rows,) where a value exists (no gap, inside
    the span), and for a causal stream the held sample's index (-1 before the first) and age (s)."""

    stream: Stream
    values: np.ndarray
    ok: np.ndarray
    held: np.ndarray | None = None
    age: np.ndarray | None = None
    gaps: tuple = ()

    def column(self, name: str) -> np.ndarray:
        return self.values[:, self.stream.columns.index(name)]


def stream_gaps(s: Stream, gap_steps: float = GAP_STEPS) -> list[dict]:
    """Steps of ``s`` longer than ``gap_steps`` x its median: [{after_sample, start_s, end_s, length_s}]."""
    dt = np.diff(s.t)
    thr = gap_steps * float(np.median(dt))
    idx = np.flatnonzero(dt > thr)
    return [{"after_sample": int(i), "start_s": float(s.t[i]), "end_s": float(s.t[i + 1]),
             "length_s": float(dt[i])} for i in idx]


def align(s: Stream, rows: np.ndarray, gap_steps: float = GAP_STEPS) -> Aligned:
    """``s`` on the instants ``rows`` (s, strictly increasing, the stream's clock): module docstring."""
    rows = np.asarray(rows, dtype=np.float64)
    t, v = s.t, np.asarray(s.values, dtype=np.float64)
    thr = gap_steps * s.median_step
    gaps = tuple(stream_gaps(s, gap_steps))
    if s.alignment == "causal":
        j = np.searchsorted(t, rows, side="right") - 1          # t[j] <= row: never a later sample
        ok = (j >= 0) & (rows <= t[-1] + thr)
        jj = np.clip(j, 0, len(t) - 1)
        age = np.where(j >= 0, rows - t[jj], np.inf)
        return Aligned(s, np.where(ok[:, None], v[jj], np.nan), ok, j, age, gaps)
    r = np.clip(np.searchsorted(t, rows, side="left"), 1, len(t) - 1)
    lo, hi = t[r - 1], t[r]
    inside = (rows >= t[0]) & (rows <= t[-1])
    ok = inside & (hi - lo <= thr)
    w = np.clip((rows - lo) / (hi - lo), 0.0, 1.0)[:, None]
    out = v[r - 1] * (1.0 - w) + v[r] * w       # w is exactly 0 or 1 on a sample: the sample itself
    return Aligned(s, np.where(ok[:, None], out, np.nan), ok, gaps=gaps)


def common_rows(aligned: dict[str, Aligned], n: int) -> tuple[np.ndarray, dict]:
    """The rows every aligned stream has a value on: trimmed at the ends to the span they all cover,
    and inside that span the rows a smooth stream's gap leaves without a value dropped. Returns the
    boolean keep mask and a report (rows in, trimmed at the start and end, dropped inside, per stream)."""
    ok_all = np.ones(n, dtype=bool)
    for a in aligned.values():
        ok_all &= a.ok
    if not ok_all.any():
        worst = min(aligned.values(), key=lambda a: int(a.ok.sum()))
        s = worst.stream
        raise BadInput(f"no accelerometer row falls inside its span (t = {float(s.t[0]):.3f} to "
                       f"{float(s.t[-1]):.3f} s) without a gap: the streams do not overlap", source=s.where,
                       field="t")
    first, last = int(np.argmax(ok_all)), int(n - 1 - np.argmax(ok_all[::-1]))
    keep = np.zeros(n, dtype=bool)
    keep[first:last + 1] = ok_all[first:last + 1]
    inner = {name: int((~a.ok[first:last + 1]).sum()) for name, a in aligned.items()}
    report = {"rows_in": int(n), "trimmed_start": first, "trimmed_end": int(n - 1 - last),
              "dropped_inside": int((~keep[first:last + 1]).sum()),
              "dropped_inside_by_stream": {k: v for k, v in inner.items() if v},
              "rows_kept": int(keep.sum()), "gap_steps": GAP_STEPS}
    return keep, report
