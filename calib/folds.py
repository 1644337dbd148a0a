"""Blocked cross-validation over time: one drive, K contiguous blocks, each the test block of one fit.

One real minute gives one 15 % test block under the chronological split (:mod:`accelcal.calib.protocol`):
one number per trainer and axis, no spread. Here the drive is cut into ``K`` contiguous blocks of
(nearly) equal length; fold ``i`` tests on block ``i`` and fits on the other blocks, less a GUARD of
``guard`` rows on each side of the test block that no fit sees (neither training nor validation). The
validation rows (LM's early stopping) are the chronologically last :data:`VAL_FRACTION` of a fold's
fitting rows. A random split would score interpolation between neighbouring, correlated samples
(Roberts et al., "Cross-validation strategies for data with temporal, spatial, hierarchical, or
phylogenetic structure", Ecography 40, 2017: blocked CV with a buffer between test and training blocks).

The guard is the longest span over which one row's model input, training target or scored value reads
other rows (:func:`guard_rows`): the model's causal taps (``max_delay`` samples), the zero-phase band
filter's reach (:func:`accelcal.calib.inband.span_s`: the half-width holding 99.9 % of its impulse
response's energy; 0.61 s for [0, 2] Hz at 104 Hz), which bounds a reference smoothed to that band
(the pose's f_ref), and the wheel encoder's smoothing derivative (:data:`ENCODER_SPAN_S`) with ``a_enc``
as the target. No training row's input or target then depends on a test row, and the test score (each
test block filtered on its own, :mod:`accelcal.calib.inband`) reads no training row.

Per trainer and axis the K test RMSEs are summarized by their mean and a two-sided 95 % Student-t
interval over the folds, mean +/- t(0.975, K - 1) s / sqrt(K), s the folds' sample standard deviation
(Student 1908; e.g. Montgomery & Runger, *Applied Statistics and Probability for Engineers*, eq. 8-16).
The folds' errors are not independent (they share the fits' training rows), so the interval is a spread
of the blocks, not a sampling guarantee (Bengio & Grandvalet, JMLR 5, 2004: no unbiased estimator of
the K-fold variance exists). ``rmse_minus_raw`` is the same summary of each fold's calibrated RMSE
less raw's on the same rows: "below raw" is a paired statement.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from scipy import stats

from accelcal.core.errors import BadInput

from accelcal.calib import inband
from accelcal.calib.features import resolve
from accelcal.calib.protocol import drive_name, parse_axes, sample_rate, truth_columns
from accelcal.calib.report import CalibrationReport

#: folds of the cross-validation when a single real drive (scored against f_ref) is given without --test
DEFAULT_FOLDS = 5
#: the fraction of a fold's fitting rows (the last ones) held for validation, as the default 70/15 split
VAL_FRACTION = 0.15
#: seconds: how far the wheel encoder's acceleration reads either way (the smoothing derivative's window,
#: 0.5 s in ``accelcal.sim.sensor.encoder``, half of it each side; the calibration layer does not import the
#: simulator, and a real drive's ``a_enc`` comes through the same differentiator)
ENCODER_SPAN_S = 0.25
#: the keys of a fold row summarized over the folds
SUMMARIZED = ("rmse", "raw_rmse", "rmse_ac", "raw_rmse_ac")


@dataclass(frozen=True)
class Fold:
    """One fold's rows of the drive (sorted row indices)."""

    index: int
    train: np.ndarray
    val: np.ndarray
    test: np.ndarray


def check_folds(k, n: int, where: str) -> int:
    """``k`` as the folds of a drive of ``n`` rows: 2 <= k <= n; BadInput naming ``--folds`` otherwise."""
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)):
        raise BadInput(f"must be a whole number of folds >= 2, got {k!r}", source=where, field="--folds")
    if k < 2:
        raise BadInput(f"{k} fold{'s' if k != 1 else ''}: a cross-validation needs at least 2 (each block is tested by "
                       "a fit on the others); --folds off for the single chronological split", source=where,
                       field="--folds")
    if k > n:
        raise BadInput(f"{k} folds of a drive of {n} rows: at most one fold per row", source=where, field="--folds")
    return int(k)


def block_edges(n: int, k: int) -> np.ndarray:
    """The K + 1 edges of K contiguous blocks of ``n`` rows, lengths differing by at most one."""
    return np.array([0, *np.cumsum([len(b) for b in np.array_split(np.arange(n), k)])], dtype=np.int64)


def make_folds(n: int, k: int, guard: int, val_fraction: float = VAL_FRACTION) -> list[Fold]:
    """The K folds of a drive of ``n`` rows (module docstring): test block i, fitting rows the other blocks
    less ``guard`` rows each side of it, the last ``val_fraction`` of those the validation rows."""
    edges = block_edges(n, k)
    rows = np.arange(n)
    out = []
    for i in range(k):
        a, b = int(edges[i]), int(edges[i + 1])
        fit = rows[(rows < a - guard) | (rows >= b + guard)]
        n_val = int(round(val_fraction * len(fit)))
        out.append(Fold(i, fit[:len(fit) - n_val], fit[len(fit) - n_val:], rows[a:b]))
    return out


def guard_rows(spec, columns, rate: float, band) -> tuple[int, float]:
    """(rows, seconds) of the guard each side of a test block (module docstring)."""
    spans = [spec.max_delay / rate]
    if band is not None:
        spans.append(inband.span_s(band, rate))
    if "a_enc" in columns.target or any(c.startswith("a_enc") for c in columns.target):
        spans.append(ENCODER_SPAN_S)
    seconds = max(spans)
    return int(math.ceil(seconds * rate - 1e-9)), seconds


def ci95(values) -> tuple[float, list[float] | None]:
    """(mean, [lo, hi]) of the two-sided 95 % Student-t interval over ``values`` (module docstring);
    the interval None with fewer than two finite values."""
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], dtype=np.float64)
    if len(v) == 0:
        return float("nan"), None
    m = float(v.mean())
    if len(v) < 2:
        return m, None
    half = float(stats.t.ppf(0.975, len(v) - 1) * v.std(ddof=1) / math.sqrt(len(v)))
    return m, [m - half, m + half]


def calibrate_folds(train, folds: int, calibrate, **kwargs) -> CalibrationReport:
    """The blocked cross-validation of ``calibrate`` (:func:`accelcal.calib.api.calibrate`, passed in: this
    module sits below the API) on the ONE drive ``train``: K calls with ``split`` set, one per fold, and
    a report whose rows summarize the folds (:func:`summary_rows`); ``info["folds"]`` holds the rows of
    every fold, the guard and each fold's rows."""
    t_start = time.perf_counter()
    if len(train) != 1 or kwargs.get("test"):
        where = drive_name(train[0], 0) if train else "DRIVE"
        raise BadInput("a blocked cross-validation cuts ONE drive; give one drive and no --test (or --folds off)",
                       source=where, field="--folds")
    drive = train[0]
    where = drive_name(drive, 0)
    k = check_folds(folds, drive.n, where)
    axes = parse_axes(kwargs.get("axes", ("x",)))
    columns = truth_columns(kwargs.get("reference", "truth"), axes, kwargs.get("timing", "band"), [drive],
                            level=kwargs.get("level", "none"))
    rate = sample_rate(drive)
    if rate is None:
        raise BadInput("the drive has no sample rate (a column t with two rows)", source=where, field="t")
    spec = resolve(kwargs.get("features", "paper"), axes, kwargs.get("seed", 0))
    band = kwargs.get("score_band") or columns.band_hz
    guard, guard_s = guard_rows(spec, columns, rate, band)
    cut = make_folds(drive.n, k, guard)
    reports = []
    for f in cut:
        if len(f.train) == 0:
            raise BadInput(f"fold {f.index + 1} of {k} has no training row once the {guard}-row guard is left out "
                           "(drive too short for that many folds)", source=where, field="--folds")
        reports.append(calibrate(train, split=(f.train, f.val, f.test), **kwargs))
    rows = summary_rows([r.rows for r in reports])
    first = reports[0]
    info = dict(first.info)
    info.update({"n_train": None, "n_val": None, "n_test": int(drive.n), "test_drives": "folds",
                 "folds": {"k": k, "guard_rows": guard, "guard_s": guard_s, "val_fraction": VAL_FRACTION,
                           "ci": "two-sided 95 % Student-t over the folds: mean +/- t(0.975, K-1) s / sqrt(K)",
                           "blocks": [[int(f.test[0]), int(f.test[-1]) + 1] for f in cut],
                           "n_train": [int(r.info["n_train"]) for r in reports],
                           "n_val": [int(r.info["n_val"]) for r in reports],
                           "n_test": [int(r.info["n_test"]) for r in reports],
                           "rows": [r.rows for r in reports]},
                 "wall_s": time.perf_counter() - t_start})
    return CalibrationReport(rows, reports[-1].models, first.axes, first.reference, first.feature_spec, {}, info)


def summary_rows(per_fold: list[list[dict]]) -> list[dict]:
    """One row per (trainer, axis) of the first fold: ``rmse_folds``, ``rmse_mean``, ``rmse_ci95`` and the
    same of ``raw_rmse`` and of ``rmse_minus_raw``; ``rmse`` / ``raw_rmse`` the means (so a reader of the
    plain keys gets them); the keys every fold's row agrees on kept."""
    out = []
    for j, r0 in enumerate(per_fold[0]):
        rs = [p[j] for p in per_fold]
        if any((r["trainer"], r["axis"]) != (r0["trainer"], r0["axis"]) for r in rs):
            raise ValueError("the folds differ in their trainers or axes")
        row = {key: r0[key] for key in r0 if all(_same(r.get(key), r0[key]) for r in rs)}
        for key in SUMMARIZED:
            vals = [r.get(key) for r in rs]
            if any(v is None for v in vals):
                continue
            m, ci = ci95(vals)
            row[f"{key}_folds"], row[f"{key}_mean"], row[f"{key}_ci95"] = vals, m, ci
            row[key] = m
        diff = [r["rmse"] - r["raw_rmse"] for r in rs]
        row["rmse_minus_raw_folds"] = diff
        row["rmse_minus_raw_mean"], row["rmse_minus_raw_ci95"] = ci95(diff)
        ci = row["rmse_minus_raw_ci95"]
        row["below_raw"] = None if ci is None else bool(ci[1] < 0)
        row["reduction_pct"] = (100.0 * (1.0 - row["rmse_mean"] / row["raw_rmse_mean"])
                                if row["raw_rmse_mean"] > 0 else None)
        row["seconds"] = float(sum(r["seconds"] for r in rs))
        row["n_folds"] = len(rs)
        out.append(row)
    return out


def _f(v) -> str:
    return f"{'-':>8}" if v is None else f"{v:8.4f}"


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    return a == b


def table(report: CalibrationReport) -> str:
    """The folds' table: per trainer and axis the mean test RMSE over the folds and its 95 % CI, raw's,
    and the paired difference (``BELOW-RAW`` where its CI lies below 0), under a header naming the truth,
    the band, the folds and the guard."""
    info = report.info
    fo = info["folds"]
    band = info.get("band_hz")
    truth = f"scored against: {info.get('scored_against')} ({', '.join(info.get('truth_columns', []))})"
    if band:
        truth += (f" in [{band[0]:g}, {'inf' if band[1] is None else format(band[1], 'g')}] Hz: output, raw and "
                  f"reference through the same filter ({info.get('band_filter')})")
    lines = [f"reference: {report.reference}   features: {report.feature_spec.get('name')}   target: "
             f"{', '.join(info.get('target_columns', []))}   (m/s^2)", truth,
             f"blocked cross-validation: {fo['k']} contiguous blocks of the drive's {info['n_test']} rows, each the test block of "
             f"one fit; guard {fo['guard_rows']} rows ({fo['guard_s']:.2f} s) each side unseen by that fit; "
             f"95 % CI: {fo['ci']}"]
    if info.get("fit_band_hz"):
        fb = info["fit_band_hz"]
        lines.append(f"fitted in [{fb[0]:g}, {fb[1]:g}] Hz: the training regressor and target band-limited by the "
                     "same filter before the fit")
    if info.get("constant") == "raw":
        lines.append("constant from the raw output: the gains fitted to the reference, the output's mean on the training "
                     "rows the raw output's (the reference's DC is not the sensor's)")
    if info.get("truth_note"):
        lines.append(f"note: {info['truth_note']}")
    if band:
        lines.append("rmse_ac, raw_ac: the same in-band error less its mean over each test block (the constant not scored)")
    lines.append(f"{'trainer':<8} {'axis':<4} {'rmse':>8} {'95% CI':>19} {'raw':>8} {'95% CI':>19} "
                 f"{'cal-raw':>8} {'95% CI':>19} {'rmse_ac':>8} {'raw_ac':>8}  folds (rmse)")

    def ci(v):
        return f"{'-':>19}" if v is None else f"[{v[0]:8.4f},{v[1]:8.4f}]".rjust(19)

    for r in report.rows:
        folds = " ".join(f"{v:.4f}" for v in r["rmse_folds"])
        flag = "  BELOW-RAW" if r.get("below_raw") and r["trainer"] != "none" else ""
        lines.append(f"{r['trainer']:<8} {r['axis']:<4} {r['rmse_mean']:8.4f} {ci(r['rmse_ci95'])} "
                     f"{r['raw_rmse_mean']:8.4f} {ci(r['raw_rmse_ci95'])} {r['rmse_minus_raw_mean']:+8.4f} "
                     f"{ci(r['rmse_minus_raw_ci95'])} {_f(r.get('rmse_ac_mean'))} {_f(r.get('raw_rmse_ac_mean'))}"
                     f"  {folds}{flag}")
    return "\n".join(lines)
