"""What a recording's time base and channels say about themselves, before anything trusts them.

A logger drops samples, jitters, stops for a while, writes milliseconds where seconds were meant,
clips at its range and sticks. Each of those passes a schema check and then corrupts a calibration
without a word: delayed inputs a_o(k-1) that span a gap, a sample rate read from a mean step, a
clipped z that "calibrates" perfectly. :func:`inspect` finds them; ``accelcal import`` reports each
per column and refuses what cannot be used; :func:`usable_rows` is what ``calibrate`` and ``apply``
keep; :func:`resample` puts a recording on a uniform grid when asked (``import --resample HZ``).

Thresholds (why these):

* a *gap* is a step above :data:`GAP_FACTOR` x the median step that also moves the samples after it off
  the grid of the samples before it by at least one step (:func:`gaps`): ``dropped`` counts the missing
  samples of all gaps, the rounded shift in steps each (round(step / median) - 1 on an unjittered clock).
  A step stretched by timestamp jitter alone (+/-3 ms on each instant of a 100 Hz log makes 1.4 % of the
  steps longer than 15 ms) shifts nothing after it: it is *jitter*, not a dropped sample;
* *jitter* is the standard deviation of the steps that are not gaps (|step - median| below that);
* the implied sample rate (1 / the nominal step, in the unit given) must lie in :data:`RATE_HZ`
  (0.5 Hz .. 40 kHz: no MEMS accelerometer's output data rate is outside it, while a unit off by 1000x
  from 100 Hz lands at 0.1 Hz or 100 kHz);
* a recording has at least :data:`MIN_ROWS` rows (:func:`refuse_unusable`);
* no acceleration beyond :data:`RANGE_MULTIPLE` x the part's declared range, or :data:`ACCEL_BOUND_G` g
  where no range is declared (:func:`refuse_implausible`): refused, not masked, naming column, row
  and value;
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
from accelcal.core.units import G0

GAP_FACTOR = 1.5
#: samples on each side of a long step whose grid positions are compared (:func:`gaps`; a median of 8
#: shrugs off one other dropped sample or a jittered instant among them)
GAP_WINDOW = 8
MS_STEP = 0.5
#: implied sample rates (Hz) a recording may have: MEMS accelerometers log between a few Hz and some
#: tens of kHz; a time unit off by 1000x from a 100 Hz log lands outside (0.1 Hz or 100 kHz)
RATE_HZ = (0.5, 40e3)
#: the fewest rows a recording may have: calibrate's chronological split (70/15/15 %) then leaves 15
#: rows in the validation and the test block, more than the 4 coefficients per axis of a linear fit,
#: and the stuck-channel check (:data:`STUCK_MIN`, 20 consecutive samples) can see a stuck span
MIN_ROWS = 100
#: physical plausibility (:func:`refuse_implausible`): no accelerometer outputs more than this many
#: g (shock-rated MEMS parts span +-200 to +-500 g), and none more than RANGE_MULTIPLE x its own
#: declared full scale (a part clips at its range; 10x leaves room for a spec that understates it)
ACCEL_BOUND_G = 1000.0
RANGE_MULTIPLE = 10.0
#: the same for angular rates (rad/s; about 57,000 deg/s, 28x the common +-2000 deg/s gyro range) and
#: temperatures (degC: absolute zero up to far beyond any part's rating)
RATE_BOUND = 1000.0
TEMP_BOUNDS = (-273.15, 1000.0)
#: --resample refuses a rate above this many times the recording's, and a grid of more rows than this
RESAMPLE_MAX_UP = 100.0
RESAMPLE_MAX_ROWS = 100_000_000
#: anti-alias low-pass before a --resample below the recording's rate: Butterworth of this order at
#: this fraction of the new rate (zero phase, applied forward and back: -6 dB at 0.35 HZ, about -50 dB
#: at the new Nyquist frequency HZ / 2)
AA_ORDER = 8
AA_CUTOFF = 0.35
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


def _nominal_step(t: np.ndarray, dt: np.ndarray, med: float, gap: np.ndarray) -> float:
    """The slope of t against the row counter within each run between long steps, one slope and an
    intercept per run (least squares); a median step moves with the jitter and the dropped samples
    (measured: 99.71 Hz for a 100 Hz logger with +/-3 ms jitter and 1 % dropped)."""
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
    return step


def gaps(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(rows i after which the log has a gap, the samples missing in each, the nominal step).

    A long step (above :data:`GAP_FACTOR` x the median) is a gap only where the samples after it sit
    off the grid of those before it: the median of t_j - j step over :data:`GAP_WINDOW` samples on each
    side, their difference in steps rounded, is the count of missing samples. Timestamp jitter
    stretches one step and shortens the next, and shifts nothing. Long steps closer together than the
    window (a jittered step beside a dropped sample) are one cluster, compared across as a whole: its
    missing samples go to its steps by their own rounded excess, longest first (so none is counted twice)."""
    t = np.asarray(t, dtype=np.float64)
    dt = np.diff(t)
    if not len(dt):
        return np.zeros(0, np.int64), np.zeros(0, np.int64), float("nan")
    med = float(np.median(dt))
    long_ = dt > GAP_FACTOR * med
    step = _nominal_step(t, dt, med, long_)
    idx = np.flatnonzero(long_)
    if not (step > 0) or not len(idx):
        return idx, np.zeros(len(idx), np.int64), step
    w = GAP_WINDOW
    # each sample's offset from the grid, NaN-padded so that every window has w entries near the ends
    phase = np.concatenate([np.full(w, np.nan), t - np.arange(len(t), dtype=np.float64) * step, np.full(w, np.nan)])
    win = np.lib.stride_tricks.sliding_window_view(phase, w)
    cluster = np.concatenate([[0], np.cumsum(np.diff(idx) >= w)])
    first = idx[np.r_[True, cluster[1:] != cluster[:-1]]]
    last = idx[np.r_[cluster[1:] != cluster[:-1], True]]
    shift = np.nanmedian(win[last + w + 1], axis=1) - np.nanmedian(win[first + 1], axis=1)
    total = np.maximum(np.rint(shift / step), 0).astype(np.int64)
    missing = np.maximum(np.rint(dt[idx] / step) - 1, 0).astype(np.int64)
    lone = first == last
    missing[lone[cluster]] = total[cluster][lone[cluster]]
    for c in np.flatnonzero(~lone):
        k = np.flatnonzero(cluster == c)
        left, out = int(total[c]), np.zeros(len(k), np.int64)
        for j in k[np.argsort(-dt[idx[k]], kind="stable")]:
            out[j - k[0]] = take = min(int(missing[j]), left)
            left -= take
        if left:                                     # jitter shortened the steps: the rest to the longest
            out[int(np.argmax(dt[idx[k]]))] += left
        missing[k] = out
    real = missing >= 1
    return idx[real], missing[real], step


def time_base(t: np.ndarray) -> dict:
    """Median step, rate, gaps (the 10 longest listed), dropped samples, jitter, and the unit guess."""
    t = np.asarray(t, dtype=np.float64)
    dt = np.diff(t)
    med = float(np.median(dt)) if len(dt) else float("nan")
    unit = "s" if not med >= MS_STEP else ("ms" if med < 1000.0 else "us")
    idx, missing, _ = gaps(t)
    gap = np.zeros(len(dt), dtype=bool)
    gap[idx] = True
    order = np.argsort(-dt[idx])[:10]
    gap_list = [{"after_row": int(idx[k]), "start_s": float(t[idx[k]]), "end_s": float(t[idx[k] + 1]),
             "length_s": float(dt[idx[k]]), "missing": int(missing[k])} for k in order]
    steady = dt[~gap]
    step = _nominal_step(t, dt, med, gap)     # within the runs between the gaps found
    return {"rows": int(len(t)), "median_step": med, "nominal_step": step,
            "rate_hz": 1.0 / step if step > 0 else None, "unit_guess": unit,
            "gaps": gap_list, "n_gaps": int(gap.sum()), "dropped": int(missing.sum()),
            "jitter_long_steps": int(((dt > GAP_FACTOR * med) & ~gap).sum()),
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
            long_ = tb.get("jitter_long_steps", 0)
            out.append(f"{where}: column 't': step jitter {tb['jitter_ms']:.2f} ms (sd; max {tb['jitter_max_ms']:.2f} ms) "
                       f"on a {tb['median_step'] * 1e3:.3f} ms step"
                       + (f"; {long_} steps longer than {GAP_FACTOR:g}x the median are jitter, not dropped samples "
                          "(the samples after them stay on the grid)" if long_ else ""))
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


def inspect(columns: dict, channels=CHANNELS) -> Findings:
    """The time base of ``columns["t"]`` and the saturated and stuck spans of each of ``channels`` there
    (a real drive's import passes each stream's own columns: every stream is checked on its own clock)."""
    t = np.asarray(columns["t"], dtype=np.float64)
    tb = time_base(t)
    chans = {c: channel(columns[c], t, tb["median_step"]) for c in channels if c in columns}
    return Findings(tb, chans)


def refuse_unusable(findings: Findings, where: str) -> None:
    """BadInput (exit 2) naming the column and span for what no calibration can use: a time column in
    milliseconds or microseconds (``--time-unit``), a raw axis clipped over most of its rows. A stuck
    channel is reported, not refused (a short constant log is a test fixture as often as a fault)."""
    tb = findings.time
    if tb["rows"] < MIN_ROWS:
        raise BadInput(f"{tb['rows']} rows: a recording needs at least {MIN_ROWS} (calibrate's 70/15/15 % split "
                       "must leave validation and test rows, and the channel checks need 20 consecutive samples)",
                       source=where, field="rows")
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


def refuse_rate(findings: Findings, where: str, unit: str) -> None:
    """BadInput naming the implied sample rate when it lies outside :data:`RATE_HZ` (a time column in
    another unit than ``unit``, the one given or assumed)."""
    rate = findings.time["rate_hz"]
    lo, hi = RATE_HZ
    if rate is not None and lo <= rate <= hi:
        return
    said = f"--time-unit {unit}" if unit != "s" else "seconds"
    shown = "no rate" if rate is None else f"{rate:.6g} Hz"
    raise BadInput(f"column 't' read in {said} implies a sample rate of {shown} (median step "
                   f"{findings.time['median_step']:.6g} s), outside the {lo:g} Hz to {hi:g} Hz an accelerometer logs "
                   "at: is the time column in another unit? (--time-unit s|ms|us)", source=where,
                   field="--time-unit" if unit != "s" else "column 't'")


def bounds(column: str, range_g: float | None = None) -> tuple[float, float, str] | None:
    """(low, high, why) of the values an instrument can produce in ``column``, None for a column without
    a physical bound here (time, position, counts). ``range_g``: the part's declared full scale."""
    if column.startswith("a_raw_") and range_g is not None and np.isfinite(range_g) and range_g > 0:
        b = RANGE_MULTIPLE * range_g * G0
        return -b, b, f"m/s^2: {RANGE_MULTIPLE:g}x the part's declared range of {range_g:g} g"
    if column.startswith(("a_raw_", "f_true_", "f_band_", "a_kin_", "a_band_")) or column in ("a_enc", "a_enc_level"):
        b = ACCEL_BOUND_G * G0
        return -b, b, f"m/s^2: {ACCEL_BOUND_G:g} g, beyond any accelerometer's output"
    if column.startswith(("w_raw_", "w_true_")):
        return -RATE_BOUND, RATE_BOUND, "rad/s: beyond any gyroscope's output"
    if column in ("temp", "temp_true"):
        return TEMP_BOUNDS[0], TEMP_BOUNDS[1], "degC: from absolute zero to beyond any part's rating"
    return None


def refuse_implausible(columns: dict, where: str, range_g: float | None = None) -> None:
    """BadInput naming column, row and value of the first cell beyond :func:`bounds` (and how many cells
    of that column are): a value no accelerometer produces is refused, never masked, so no inf or
    overflow reaches a fit or a table. Values compared in float64 (no overflow: a comparison only)."""
    for c, v in columns.items():
        b = bounds(c, range_g)
        if b is None:
            continue
        v = np.asarray(v)
        if not np.issubdtype(v.dtype, np.number):
            continue
        bad = (v < b[0]) | (v > b[1])
        if bad.any():
            i = int(np.argmax(bad))
            n_bad = int(bad.sum())
            more = f"; {n_bad} cells of the column are outside it" if n_bad > 1 else ""
            raise BadInput(f"row {i}: value {float(v[i]):.6g} is outside [{b[0]:.6g}, {b[1]:.6g}] "
                           f"({b[2]}{more}): not a physical reading, refused (a scale or unit error?)",
                           source=where, field=f"column {c!r}")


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
    for i in gaps(t)[0]:                                       # a gap between row i and i + 1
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
    t = np.asarray(columns["t"], dtype=np.float64)
    check_resample(t, hz)
    idx, _, nominal = gaps(t)
    rate_in = 1.0 / nominal
    step = 1.0 / hz
    grid = np.arange(np.ceil(t[0] * hz), np.floor(t[-1] * hz) + 1) * step
    j = np.clip(np.searchsorted(t, grid, side="right"), 1, len(t) - 1)
    span = t[j] - t[j - 1]
    med = float(np.median(np.diff(t)))
    keep = span <= RESAMPLE_MAX_STEPS * max(med, step)
    grid = grid[keep]
    # below the recording's rate, what lies above the new Nyquist frequency would fold into the band:
    # low-pass first, within each run between gaps (the samples taken as uniform at the nominal rate)
    down = hz < rate_in * (1.0 - 1e-3)
    sos = _anti_alias(hz, rate_in) if down else None
    out = {"t": grid}
    for c, v in columns.items():
        if c == "t":
            continue
        y = np.asarray(v, dtype=np.float64)
        if sos is not None and c not in integer_columns:
            y = _filter_runs(sos, y, idx)
        y = np.interp(grid, t, y)
        out[c] = np.floor(y).astype(np.int64) if c in integer_columns else y
    aa = (f"anti-aliased first (zero-phase Butterworth low-pass, order {AA_ORDER}, scipy.signal.sosfiltfilt, "
          f"cutoff {AA_CUTOFF:g} x {hz:g} Hz, within each run between gaps; counters not filtered); "
          if down else "")
    report = {"hz": float(hz), "method": "linear interpolation (numpy.interp) onto k / hz; " + aa + "none across gaps "
                                         f"longer than {RESAMPLE_MAX_STEPS} steps; counters rounded down",
              "rows_in": int(len(t)), "rows_out": int(len(grid)), "grid_points_in_gaps": int((~keep).sum()),
              "anti_alias": None if not down else {"filter": "butter", "order": AA_ORDER,
                                                   "cutoff_hz": AA_CUTOFF * float(hz), "rate_in_hz": rate_in}}
    return out, report


def check_resample(t: np.ndarray, hz: float) -> None:
    """BadInput naming --resample for a rate that is not a positive number, above :data:`RESAMPLE_MAX_UP`
    x the recording's or :data:`RATE_HZ`'s top, or a grid of more than :data:`RESAMPLE_MAX_ROWS` rows;
    before anything is allocated."""
    if not (np.isfinite(hz) and hz > 0):
        raise BadInput(f"--resample {hz!r} must be a positive rate in Hz", field="--resample")
    t = np.asarray(t, dtype=np.float64)
    med = float(np.median(np.diff(t)))
    rate = 1.0 / med
    if hz > RESAMPLE_MAX_UP * rate or hz > RATE_HZ[1]:
        raise BadInput(f"{hz:g} Hz is above {RESAMPLE_MAX_UP:g}x the recording's {rate:.6g} Hz or {RATE_HZ[1]:g} Hz "
                       "(an interpolated grid adds rows, not information): give a rate near the recording's",
                       field="--resample")
    rows = (t[-1] - t[0]) * hz
    if rows > RESAMPLE_MAX_ROWS:
        raise BadInput(f"{hz:g} Hz over the recording's {t[-1] - t[0]:.6g} s makes {rows:.3g} rows, more "
                       f"than {RESAMPLE_MAX_ROWS:.0e}", field="--resample")


def _anti_alias(hz: float, rate_in: float):
    from scipy.signal import butter     # 1.0 s of CPU at import (tests/test_layers.py): only a downsampling --resample needs it

    return butter(AA_ORDER, min(AA_CUTOFF * hz / (0.5 * rate_in), 0.99), output="sos")


def _filter_runs(sos, y: np.ndarray, gap_idx: np.ndarray) -> np.ndarray:
    """``y`` low-passed forward and back within each run between the gaps (a filter across a gap would
    smear the samples on one side into the other)."""
    from scipy.signal import sosfiltfilt

    out = y.copy()
    edges = [0, *(int(i) + 1 for i in gap_idx), len(y)]
    for a, b in zip(edges[:-1], edges[1:]):
        if b - a > 1:
            out[a:b] = sosfiltfilt(sos, y[a:b], padlen=min(3 * (2 * len(sos) + 1), b - a - 1))
    return out
