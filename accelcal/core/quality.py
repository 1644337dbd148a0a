"""What a recording's time base and channels say about themselves, before anything trusts them.

A logger drops samples, jitters, stops for a while, writes milliseconds where seconds were meant,
clips at its range and sticks. Each of those passes a schema check and then corrupts a calibration
without a word: delayed inputs a_o(k-1) that span a gap, a sample rate read from a mean step, a
clipped z that "calibrates" perfectly. :func:`inspect` finds them; ``accelcal import`` reports each
per column and refuses what cannot be used; :func:`usable_rows` is what ``calibrate`` and ``apply``
keep; :func:`resample` puts a recording on a uniform grid when asked (``import --resample HZ``).

Thresholds (why these):

* a *gap* is a step above :data:`GAP_FACTOR` x the median step (a dropped sample doubles the step;
  +/-3 ms jitter at 100 Hz moves it by 0.3x); ``dropped`` counts the missing samples of all gaps,
  round(step / median) - 1 each;
* *jitter* is the standard deviation of the steps that are not gaps;
* a time column whose median step is between :data:`MS_STEP` (0.5) and 1000 is taken for
  milliseconds, above that for microseconds: no accelerometer logs at 2 Hz or slower;
* a channel is *saturated* where it sits at its largest |value| for at least :data:`SAT_RUN`
  consecutive samples (a clipped output repeats its rail; noise never repeats a float three times);
* a channel is *stuck* where it repeats one value for at least :data:`STUCK_S` seconds (and
  :data:`STUCK_MIN` samples); quantized noise of a real axis changes code within a few samples.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from accelcal.core.errors import BadInput

GAP_FACTOR = 1.5
MS_STEP = 0.5
SAT_RUN = 3
STUCK_S = 1.0
STUCK_MIN = 20
#: a resampled grid point is interpolated only between samples at most this many median steps apart
RESAMPLE_MAX_STEPS = 2.5
CHANNELS = ("a_raw_x", "a_raw_y", "a_raw_z", "w_raw_x", "w_raw_y", "w_raw_z", "a_enc", "temp")


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index runs where ``mask`` is true."""
    if not len(mask):
        return []
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def time_base(t: np.ndarray) -> dict:
    """Median step, rate, gaps (the 10 longest listed), dropped samples, jitter, and the unit guess."""
    t = np.asarray(t, dtype=np.float64)
    dt = np.diff(t)
    med = float(np.median(dt)) if len(dt) else float("nan")
    unit = "s" if not med >= MS_STEP else ("ms" if med < 1000.0 else "us")
    gap = dt > GAP_FACTOR * med
    idx = np.flatnonzero(gap)
    missing = np.maximum(np.rint(dt[idx] / med) - 1, 0).astype(np.int64)
    order = np.argsort(-dt[idx])[:10]
    gaps = [{"after_row": int(idx[k]), "start_s": float(t[idx[k]]), "end_s": float(t[idx[k] + 1]),
             "length_s": float(dt[idx[k]]), "missing": int(missing[k])} for k in order]
    steady = dt[~gap]
    # the nominal step: the slope of t against the row counter within each run between gaps, one slope
    # and an intercept per run (least squares); a median step moves with the jitter and the dropped
    # samples (measured: 99.71 Hz for a 100 Hz logger with +/-3 ms jitter and 1 % dropped)
    step = med
    if len(dt) > 2 and med > 0:
        run = np.concatenate([[0], np.cumsum(gap)])
        k = np.arange(len(t), dtype=np.float64)
        n_r = np.bincount(run).astype(np.float64)
        kc = k - (np.bincount(run, k) / n_r)[run]
        tc = t - (np.bincount(run, t) / n_r)[run]
        sxx, sxy = float(kc @ kc), float(kc @ tc)
        if sxx > 0:
            step = sxy / sxx
    return {"rows": int(len(t)), "median_step": med, "nominal_step": step,
            "rate_hz": 1.0 / step if step > 0 else None, "unit_guess": unit,
            "gaps": gaps, "n_gaps": int(gap.sum()), "dropped": int(missing.sum()),
            "longest_gap_s": float(dt[idx].max()) if len(idx) else 0.0,
            "jitter_ms": float(steady.std() * 1e3) if len(steady) > 1 else 0.0,
            "jitter_max_ms": float(np.abs(steady - med).max() * 1e3) if len(steady) else 0.0}


def channel(v: np.ndarray, t: np.ndarray, med_step: float, rail: float | None = None) -> dict:
    """Saturated and stuck spans of one channel (rows and [t0, t1] of each span). ``rail``: the part's
    range where it is known (a simulated drive's spec), else the channel's own largest |value|."""
    v = np.asarray(v, dtype=np.float64)
    out = {"saturated_rows": 0, "saturated_level": None, "saturated_spans": [], "stuck_rows": 0, "stuck_spans": []}
    if not len(v):
        return out
    peak = float(np.abs(v).max())
    if rail is not None and peak < rail * (1.0 - 1e-9):
        peak = 0.0                      # never at the known rail
    elif rail is not None:
        peak = float(rail)
    # a constant channel is stuck, not clipped, unless it sits at the part's known rail (z of a car
    # on a +-0.6 g part: "perfectly" calibrated otherwise)
    if peak > 0 and (np.ptp(v) > 0 or rail is not None):
        at = np.abs(v) >= peak * (1.0 - 1e-9)
        runs = [(a, b) for a, b in _runs(at) if b - a >= SAT_RUN]
        if rail is None and runs:
            # without the range, a rail is a pile-up: a clipped output holds its extreme far more often than
            # the code just inside it, where a quantized smooth maximum tapers off
            below = np.abs(v)[~at]
            inner = float(below.max()) if len(below) else 0.0
            near = int((np.abs(v) >= inner * (1.0 - 1e-12)).sum()) - int(at.sum())
            if int(at.sum()) <= 3 * near + 2:
                runs = []
        if runs:
            out.update(saturated_rows=int(sum(b - a for a, b in runs)), saturated_level=peak,
                       saturated_spans=[[float(t[a]), float(t[b - 1])] for a, b in runs[:10]])
    same = np.concatenate([[False], np.diff(v) == 0])
    need = max(STUCK_MIN, int(np.ceil(STUCK_S / med_step))) if med_step > 0 else STUCK_MIN
    stuck = [(a - 1, b) for a, b in _runs(same) if b - a + 1 >= need]
    if stuck:
        out.update(stuck_rows=int(sum(b - a for a, b in stuck)),
                   stuck_spans=[[float(t[a]), float(t[b - 1])] for a, b in stuck[:10]])
    return out


@dataclass(frozen=True)
class Findings:
    time: dict
    channels: dict

    def lines(self, where: str) -> list[str]:
        """One line per finding, for stderr."""
        tb, out = self.time, []
        if tb["n_gaps"]:
            g = tb["gaps"][0]
            out.append(f"{where}: column 't': {tb['n_gaps']} gaps ({tb['dropped']} dropped samples), the longest "
                       f"{g['length_s']:.3f} s from t = {g['start_s']:.3f} to {g['end_s']:.3f} s")
        if tb["jitter_ms"] > 0.05 * tb["median_step"] * 1e3:
            out.append(f"{where}: column 't': step jitter {tb['jitter_ms']:.2f} ms (sd; max {tb['jitter_max_ms']:.2f} ms) "
                       f"on a {tb['median_step'] * 1e3:.3f} ms step")
        for c, f in self.channels.items():
            if f["saturated_rows"]:
                a, b = f["saturated_spans"][0]
                out.append(f"{where}: column {c!r}: {f['saturated_rows']} rows at its rail {f['saturated_level']:.6g} "
                           f"(clipped; first span t = {a:.3f}-{b:.3f} s)")
            if f["stuck_rows"]:
                a, b = f["stuck_spans"][0]
                out.append(f"{where}: column {c!r}: stuck for {f['stuck_rows']} rows (first span t = {a:.3f}-{b:.3f} s)")
        return out

    def to_dict(self) -> dict:
        return {"time": self.time, "channels": self.channels}


def inspect(columns: dict) -> Findings:
    t = np.asarray(columns["t"], dtype=np.float64)
    tb = time_base(t)
    chans = {c: channel(columns[c], t, tb["median_step"]) for c in CHANNELS if c in columns}
    return Findings(tb, chans)


def refuse_unusable(findings: Findings, where: str) -> None:
    """BadInput (exit 2) naming the column and span for what no calibration can use: a time column in
    milliseconds or microseconds (``--time-unit``), a raw axis clipped over most of its rows. A stuck
    channel is reported, not refused (a short constant log is a test fixture as often as a fault)."""
    tb = findings.time
    if tb["unit_guess"] != "s":
        raise BadInput(f"column 't' steps by a median {tb['median_step']:.6g}: {tb['unit_guess']}, not seconds? "
                       f"pass --time-unit {tb['unit_guess']} (or --time-unit s to keep it)", source=where,
                       field="column 't'")
    n = max(tb["rows"], 1)
    for c in ("a_raw_x", "a_raw_y", "a_raw_z"):
        f = findings.channels.get(c)
        if f is None:
            continue
        for kind in ("saturated",):
            if f[f"{kind}_rows"] > 0.5 * n:
                a, b = f[f"{kind}_spans"][0]
                raise BadInput(f"column {c!r} is {kind} over {f[f'{kind}_rows']} of its {n} rows (from t = {a:.3f} "
                               f"to {b:.3f} s): nothing there to calibrate", source=where, field=f"column {c!r}")


def usable_rows(columns, max_delay: int = 0, channels=("a_raw_x", "a_raw_y", "a_raw_z"),
                rail: float | None = None) -> np.ndarray:
    """Boolean per row: not saturated on any of ``channels`` (at ``rail`` where the range is known),
    and no gap among the ``max_delay`` steps before it (a delayed input a_o(k - d) there is a sample
    from before the gap)."""
    t = np.asarray(columns["t"], dtype=np.float64)
    n = len(t)
    ok = np.ones(n, dtype=bool)
    if n < 2:
        return ok
    dt = np.diff(t)
    gap = np.flatnonzero(dt > GAP_FACTOR * np.median(dt))     # a gap between row i and i + 1
    for i in gap:
        ok[i + 1:i + 1 + max_delay] = False
    med = float(np.median(dt))
    for c in channels:
        if c in columns:
            f = channel(columns[c], t, med, rail)
            if f["saturated_rows"]:
                level = f["saturated_level"]
                v = np.abs(np.asarray(columns[c], dtype=np.float64))
                ok &= ~(v >= level * (1.0 - 1e-9))
    return ok


def resample(columns: dict, hz: float, integer_columns=("enc_counts",)) -> tuple[dict, dict]:
    """``columns`` on the uniform grid k / hz (linear interpolation, numpy.interp), grid points kept only
    between samples at most :data:`RESAMPLE_MAX_STEPS` nominal steps apart (no rows invented in a gap);
    counters rounded down (a count is an event that has happened). Returns the columns and a report."""
    if not (np.isfinite(hz) and hz > 0):
        raise BadInput(f"--resample {hz!r} must be a positive rate in Hz", field="--resample")
    t = np.asarray(columns["t"], dtype=np.float64)
    step = 1.0 / hz
    grid = np.arange(np.ceil(t[0] * hz), np.floor(t[-1] * hz) + 1) * step
    j = np.clip(np.searchsorted(t, grid, side="right"), 1, len(t) - 1)
    span = t[j] - t[j - 1]
    med = float(np.median(np.diff(t)))
    keep = span <= RESAMPLE_MAX_STEPS * max(med, step)
    grid = grid[keep]
    out = {"t": grid}
    for c, v in columns.items():
        if c == "t":
            continue
        y = np.interp(grid, t, np.asarray(v, dtype=np.float64))
        out[c] = np.floor(y).astype(np.int64) if c in integer_columns else y
    report = {"hz": float(hz), "method": "linear interpolation (numpy.interp) onto k / hz; none across gaps "
                                         f"longer than {RESAMPLE_MAX_STEPS} steps; counters rounded down",
              "rows_in": int(len(t)), "rows_out": int(len(grid)), "grid_points_in_gaps": int((~keep).sum())}
    return out, report
