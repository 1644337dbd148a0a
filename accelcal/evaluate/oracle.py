"""The floors: what is left of a simulated drive's error once its unit's TRUE parameters are known.

A drive made by the simulator carries the drawn sensor unit in ``meta["sensor"]``
(:meth:`accelcal.sim.sensor.unit.SensorUnit.to_dict`), read here through the truth part of its
record (:attr:`accelcal.core.record.DriveRecord.truth`), which the calibrator never gets. Both floors
are scored against the truth the calibrators are scored against: the truth columns
:func:`accelcal.calib.api.calibrate` passes in (:func:`accelcal.calib.protocol.truth_columns`:
``f_band``, ``a_band``, or with ``timing="instant"`` ``f_true``, ``a_kin``), on the same test rows.
The true turn-on beside a calibration's fitted per-drive offsets is this layer's too
(:func:`add_true_turn_on`).

* ``floor_static``: every deterministic error term of the unit undone sample by sample with its
  true parameters (:func:`accelcal.sim.sensor.chain.oracle_correct`, :func:`oracle_estimate`); noise,
  bias instability, vibration and quantization are left. Against a truth without gravity
  (``a_band``, ``a_kin``) the true gravity part ``f - a`` of each sample (``f_band - a_band``,
  ``f_true - a_kin``) is subtracted from the estimate too.
* ``floor_filtered``: the best linear time-invariant filter of those corrected samples, given
  hindsight: a least-squares FIR over all three corrected axes with NON-CAUSAL taps ``-W..+W``
  (``W`` = ``window_s`` of samples, :data:`WINDOW_S` by default) plus a constant, fitted on the
  scored rows themselves against the truth. The static estimate is one such filter (tap 0 of its
  own axis = 1), so ``floor_filtered <= floor_static``. A calibrator sees the raw output, not the
  true parameters, is causal and is fitted on other rows: one that scores below ``floor_filtered``
  means the floor is wrong, never that the calibrator is that good. It is a bound, not what a
  calibrator can reach: fitted with hindsight, it learns the test block's own signal, so where
  the truth barely moves (a car cruising straight) it falls to the truth's own spread, near 0.

* ``floor_blind``: ``floor_static`` with one thing not known: the test drive's own turn-on bias.
  Its unit's true parameters with the TRAINING drives' mean turn-on bias in place of its own
  (:func:`blind_unit`): what any calibration fitted on earlier power-ups can do about the offset
  without an online estimate of the new one. A yardstick for the bias, not a floor: it corrects
  sample by sample, so a fit that averages drift can land a little under it. Where the raw output
  beats it, the unit's fixed offset happens to be smaller than its turn-on change, and no
  calibration from those power-ups can beat raw on that axis (rows ``raw_beats_floor_blind``).
  None without training drives of the same unit.

The taps read the drive's own samples around the scored rows (in a drive cut into blocks, the
validation rows before the test block) and never another drive's: at a drive's ends the
corrected output is held at its first / last value. All the test drives of a call share one
filter (their designs are stacked, not concatenated in time). The fit is a QR factorization
accumulated over row chunks and a least-squares solve of the small triangular system
(``numpy.linalg.lstsq``, rank-revealing), never the normal equations: neighbouring taps of a
low-passed signal are nearly collinear, and forming ``A^T A`` would square that condition
number. The regressors are centred first so that the constant does not fight the offset of the
gravity axis.

A recording has no unit behind it, and no floor. :class:`OracleFloor` is the ``floor`` hook of
:func:`accelcal.calib.api.calibrate`; :data:`oracle_floor` is the one for simulated drives.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from accelcal.core.vocab import AXES

from accelcal.calib.protocol import column_prefix
from accelcal.sim.sensor.chain import branch_of, oracle_correct
from accelcal.sim.sensor.unit import SensorUnit

#: Half-width of the non-causal FIR window of ``floor_filtered``, in seconds (taps -W..+W): many
#: times the group delay of every preset's filters (at most ~15 ms) and 6x the 8 causal taps of the
#: ``full`` features. The floor has no natural width: it keeps falling as the window widens (the
#: in-sample fit gains coefficients and averages more noise). Measured on the last 18 s of a
#: dynamic 120 s slalom, consumer part: static 0.0056-0.0063 m/s^2; filtered x/y/z 0.0021/0.0032/
#: 0.0026 at 0.1 s, 0.0018/0.0030/0.0023 at 0.25 s, 0.0011/0.0029/0.0017 at 0.5 s.
WINDOW_S = 0.25
#: Least scored rows per fitted coefficient: below it the window narrows (the in-sample fit of
#: p coefficients on N rows of white noise comes out sqrt(1 - p/N) below the noise: 0.94 at 8).
MIN_ROWS_PER_COEF = 8
#: Truth prefixes without gravity -> the specific force of the same timing.
GRAVITY_FREE = {"a_band": "f_band", "a_kin": "f_true"}
SPECIFIC_FORCE = ("f_band", "f_true")
_CHUNK = 8192

#: ``estimate(drive, rows) -> (n, 3) | None``: a per-sample estimate of the specific force (nominal
#: frame) from what no calibrator knows.
Estimate = Callable[[object, slice], "np.ndarray | None"]


def unit_of(drive) -> dict | None:
    """The drive's simulated unit as ``SensorUnit.from_dict`` reads it (its record's truth part:
    spec and realized parameters), None for a recording or a calibrator's view."""
    truth = drive.record.truth
    return None if truth is None else truth.unit_dict()


def oracle_estimate(drive, rows: slice | None = None) -> np.ndarray | None:
    """Raw output corrected with the true sensor parameters, (n, 3) in the nominal sensor frame,
    or None when the drive carries no simulated unit (or no temperature to correct with). The
    temperature is the die's, ``temp_true``, what the tempcos saw; a drive written before the
    sensor's reading existed has only ``temp``, and there it is the die temperature."""
    return _estimate(unit_of(drive), drive, rows)


def _estimate(unit_d: dict | None, drive, rows: slice | None) -> np.ndarray | None:
    """:func:`oracle_estimate` with the unit ``unit_d`` (a drive's own, or :func:`blind_unit`'s)."""
    col = "temp_true" if "temp_true" in drive else "temp"
    if not isinstance(unit_d, dict) or col not in drive:
        return None
    unit = SensorUnit.from_dict(unit_d)
    sl = rows if rows is not None else slice(None)
    a_raw = drive.stack("a_raw")[sl]
    temp = np.asarray(drive[col])
    # the hysteresis branch has memory: from the whole drive, then the rows'
    branch = branch_of(unit, temp)
    return np.asarray(oracle_correct(unit, a_raw, temp[sl], None if branch is None else branch[sl]),
                      dtype=np.float64)


def blind_unit(test_unit: dict, train_units: Sequence[dict]) -> dict | None:
    """``test_unit`` (a drive's unit, :func:`unit_of`) with the mean turn-on bias of ``train_units`` in
    place of its own, or None when a training drive carries no unit or another unit (other
    realized fixed parameters: a cross-unit test has no blind floor to speak of)."""
    if not train_units or not isinstance(test_unit, dict) or any(not isinstance(u, dict) for u in train_units):
        return None
    fixed = {k: v for k, v in test_unit.get("realized", {}).items() if k != "turn_on"}
    if any({k: v for k, v in u.get("realized", {}).items() if k != "turn_on"} != fixed for u in train_units):
        return None
    blind = copy.deepcopy(test_unit)
    blind["realized"]["turn_on"] = np.mean([u["realized"]["turn_on"] for u in train_units], axis=0).tolist()
    return blind


def blind_estimate(train: Sequence) -> Estimate:
    """The :func:`oracle_estimate` of a test drive whose unit has the training drives' mean turn-on
    bias (:func:`blind_unit`): the static estimate behind ``floor_blind``."""
    units = [unit_of(d) for d in train]

    def estimate(drive, rows: slice | None = None) -> np.ndarray | None:
        blind = blind_unit(unit_of(drive), units)
        return None if blind is None else _estimate(blind, drive, rows)

    return estimate


def true_turn_on(train: Sequence, offsets: dict) -> np.ndarray | None:
    """(K, n_out) the training power-ups' drawn turn-on biases (each drive's record, raw axes) less
    their equal-weight mean, in the order of ``offsets`` (a model's ``info["drive_offsets"]``,
    :func:`accelcal.calib.drive_offsets.summary`: its ``members`` index ``train``, the drives the
    calibration was given); None where a drive does not know it (a recording). A fitted offset is of
    the calibrated output: o_d ~ -(C (b_d - mean b)) with C the inverse of the unit's scale and
    misalignment, i.e. -(b_d - mean b) to the unit's scale error (~1 %)."""
    out = []
    for members in offsets["members"]:
        truth = train[members[0]].record.truth
        b = None if truth is None else truth.turn_on()
        if b is None:
            return None
        out.append([float(b[AXES.index(a)]) for a in offsets["axes"]])
    b = np.asarray(out)
    return b - b.mean(0)


def add_true_turn_on(report, train: Sequence):
    """``report`` (a :class:`accelcal.calib.report.CalibrationReport` of ``calibrate(train, ...)``) with
    the true turn-on differences beside every model's fitted offsets (``info["drive_offsets"]
    ["turn_on_true"]``, :func:`true_turn_on`; None for recordings): what the calibrator cannot know,
    added where the command, the benchmarks and RESULTS.md show it. Edits the info dicts in place."""
    for model in report.models.values():
        fit = model.info.get("drive_offsets")
        if fit is not None and "members" in fit:
            truth = true_turn_on(train, fit)
            fit["turn_on_true"] = None if truth is None else truth.tolist()
    return report


def in_truth_units(drive, rows: slice, est: np.ndarray, prefix: str) -> np.ndarray | None:
    """The (n, 3) specific-force estimate as an estimate of the truth ``prefix`` on ``rows``: itself
    for a specific force, minus the true gravity part ``f - a`` of each sample for an acceleration
    without gravity; None for a truth the unit does not estimate (e.g. ``a_enc``)."""
    if prefix in SPECIFIC_FORCE:
        return est
    f = GRAVITY_FREE.get(prefix)
    if f is None or any(f"{c}_{a}" not in drive for c in (f, prefix) for a in AXES):
        return None
    gravity = np.stack([np.asarray(drive[f"{f}_{a}"], dtype=np.float64)[rows]
                        - np.asarray(drive[f"{prefix}_{a}"], dtype=np.float64)[rows] for a in AXES], axis=1)
    return est - gravity


def taps(drive, window_s: float) -> int:
    """``W``: the window's half-width in samples at the drive's sample rate."""
    t = np.asarray(drive["t"], dtype=np.float64)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    return max(0, int(round(window_s / dt))) if dt > 0 else 0


def floors(drives: Sequence, rows: Sequence[slice], truth: Sequence[str], *, estimate: Estimate = oracle_estimate,
           window_s: float = WINDOW_S, blind: Estimate | None = None) -> dict | None:
    """``floor_static`` and ``floor_filtered`` (lists, one per ``truth`` column) over ``rows`` of
    ``drives`` (module docstring), with the window used (``window_s``, ``taps``), the fitted
    ``coefficients`` and the scored ``rows``; None if a drive has no estimate. With ``blind`` (the
    static estimate without the test drive's turn-on, :func:`blind_estimate`), ``floor_blind`` too
    (a list, or None where a drive has no blind estimate)."""
    prefix = column_prefix(truth[0])
    if any(column_prefix(c) != prefix or c[-1] not in AXES for c in truth):
        return None
    idx = [AXES.index(c[-1]) for c in truth]
    scored = [(d, range(*sl.indices(d.n))) for d, sl in zip(drives, rows)]
    scored = [(d, r) for d, r in scored if len(r)]
    if not scored:
        return None
    n_rows = sum(len(r) for _, r in scored)
    w = taps(scored[0][0], window_s)
    while w > 0 and n_rows < MIN_ROWS_PER_COEF * (3 * (2 * w + 1) + 1):
        w -= 1
    parts = []
    for d, r in scored:
        lo, hi = max(0, r.start - w), min(d.n, r.stop + w)
        est = estimate(d, slice(lo, hi))
        est = None if est is None else in_truth_units(d, slice(lo, hi), est, prefix)
        if est is None or any(c not in d for c in truth):
            return None
        # hold the first / last corrected sample at the drive's ends: taps never reach another drive
        ext = np.pad(est, ((w - (r.start - lo), w - (hi - r.stop)), (0, 0)), mode="edge")
        y = np.stack([np.asarray(d[c], dtype=np.float64)[r.start:r.stop] for c in truth], axis=1)
        parts.append((ext, y))
    static = np.concatenate([ext[w:len(ext) - w][:, idx] for ext, _ in parts])
    y_all = np.concatenate([y for _, y in parts])
    floor_static = np.sqrt(np.mean((y_all - static) ** 2, axis=0))
    # centring changes no fitted value (the constant absorbs it), only the conditioning
    x_mean = np.concatenate([ext[w:len(ext) - w] for ext, _ in parts]).mean(axis=0)
    y_mean = y_all.mean(axis=0)
    parts = [(ext - x_mean, y - y_mean) for ext, y in parts]
    coef = _fit(parts, w)
    sse = np.zeros(len(truth))
    for a, y in _designs(parts, w):
        e = y - a @ coef
        sse += np.einsum("ij,ij->j", e, e)
    return {"floor_static": [float(v) for v in floor_static],
            "floor_filtered": [float(v) for v in np.sqrt(sse / n_rows)],
            "floor_blind": None if blind is None else _static_rmse(scored, truth, idx, prefix, blind),
            "window_s": float(window_s), "taps": int(w), "coefficients": int(coef.shape[0]), "rows": int(n_rows)}


def _static_rmse(scored, truth: Sequence[str], idx: list[int], prefix: str, estimate: Estimate) -> list[float] | None:
    """RMSE per truth column of a per-sample static estimate over the scored rows, or None."""
    err, n = np.zeros(len(truth)), 0
    for d, r in scored:
        sl = slice(r.start, r.stop)
        est = estimate(d, sl)
        est = None if est is None else in_truth_units(d, sl, est, prefix)
        if est is None:
            return None
        y = np.stack([np.asarray(d[c], dtype=np.float64)[sl] for c in truth], axis=1)
        err += np.sum((y - est[:, idx]) ** 2, axis=0)
        n += len(y)
    return [float(v) for v in np.sqrt(err / n)]


def _designs(parts, w: int):
    """(design, target) chunks: columns axis-major, lag -W..+W within an axis, then the constant."""
    width = 2 * w + 1
    for ext, y in parts:
        for s in range(0, len(y), _CHUNK):
            e = min(len(y), s + _CHUNK)
            win = sliding_window_view(ext[s:e + width - 1], width, axis=0)   # (rows, 3, width)
            a = np.empty((e - s, 3 * width + 1))
            a[:, :-1] = win.reshape(e - s, -1)
            a[:, -1] = 1.0
            yield a, y[s:e]


def _fit(parts, w: int) -> np.ndarray:
    """Least-squares coefficients (p, k): R of the QR factorization of [A | Y], accumulated chunk by
    chunk (memory bounded by the chunk, whatever the number of rows), then R x = Q^T Y solved by
    ``lstsq`` (an SVD: a rank-deficient design, e.g. a noise-free constant axis, gets the
    minimum-norm solution instead of a blow-up)."""
    p = 3 * (2 * w + 1) + 1
    r = None
    for a, y in _designs(parts, w):
        block = np.hstack([a, y])
        r = np.linalg.qr(block if r is None else np.vstack([r, block]), mode="r")
    return np.linalg.lstsq(r[:p, :p], r[:p, p:], rcond=None)[0]


@dataclass(frozen=True)
class OracleFloor:
    """The ``floor`` hook of :func:`accelcal.calib.api.calibrate`: ``(drives, rows, truth, train=) ->
    {"floor_static", "floor_filtered", "floor_blind", ...} | None`` from a per-sample static
    ``estimate`` (the simulated unit's inverse by default; any other, e.g. a synthetic drive's known
    one, which has no blind variant: ``floor_blind`` is then None)."""

    estimate: Estimate = oracle_estimate
    window_s: float = WINDOW_S

    def __call__(self, drives: Sequence, rows: Sequence[slice], truth: Sequence[str], *,
                 train: Sequence | None = None) -> dict | None:
        blind = blind_estimate(train) if train and self.estimate is oracle_estimate else None
        return floors(drives, rows, truth, estimate=self.estimate, window_s=self.window_s, blind=blind)


#: The floors of simulated drives (their unit in the record's truth part).
oracle_floor = OracleFloor()
