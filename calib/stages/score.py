"""Stage 5 of ``calibrate``: the rows, per trainer and axis, on the test rows (the keys are described in
:mod:`accelcal.calib.api`): errors against the truth, the band's coverage, the floors of the call's
``floor`` hook, and whether the test truth moved more than the noise (excitation)."""
from __future__ import annotations

import dataclasses

import numpy as np

from accelcal.calib import inband, metrics, uncertainty
from accelcal.calib.model import CalibrationModel
from accelcal.calib.protocol import Columns, drive_name
from accelcal.core.errors import BadInput
from accelcal.calib.report import FLOOR_KEYS, NEGLIGIBLE, OPTIONAL_FLOOR_KEYS, Floor
from accelcal.calib.stages.correct import method_for
from accelcal.calib.stages.prepare import Blocks, Prepared


def test_outputs(model: CalibrationModel, blocks: Blocks):
    """Predictions, predictive std (None without) and envelope summary (None without) on the test rows."""
    X = np.concatenate([model.inputs(d)[p.rows] for d, p in zip(blocks.test_drives, blocks.test_parts)], axis=0)
    return model.predict_inputs(X), model.std_inputs(X), model.envelope_inputs(X)


def score(name: str, model: CalibrationModel, pred: np.ndarray, std: np.ndarray | None, env: dict | None,
          seconds: float, prep: Prepared) -> list[dict]:
    """The model's rows (floors and excitation filled in later by :func:`finish`); the model records the
    truth it was trained on and scored against (``info["truth"]``)."""
    columns, te, axes = prep.columns, prep.blocks.te, prep.opts.axes
    model.info["truth"] = {"timing": columns.timing, "target": list(columns.target),
                           "scored_against": columns.scored_against}
    E, R = te["E"], te["raw"]
    if prep.score_band is not None:
        # against f_ref in its band: the truth, the output and the raw output through the same zero-phase
        # filter, each contiguous run of test rows on its own (accelcal.calib.inband)
        runs = inband.part_runs(prep.blocks.test_parts)
        E, pred, R = (inband.limit(v, runs, prep.score_band, prep.rate) for v in (E, pred, R))
        # scored on each run's interior: its ends hold the filter's start-up transient
        keep = inband.interior(runs, inband.trim_rows(prep.score_band, prep.rate), len(E))
        if not keep.any():
            raise BadInput(f"no test row is farther than the band filter's reach ({inband.span_s(prep.score_band, prep.rate):.2f} s) "
                           "from a test block's end: the test block is too short to score in the band",
                           source=drive_name(prep.blocks.test_drives[0], 0), field="rows")
        E, pred, R = E[keep], pred[keep], R[keep]
        std = None if std is None else std[keep]
        env = None if env is None else {**env, "rows": None if env.get("rows") is None else np.asarray(env["rows"])[keep]}
    cal = metrics.rmse(E, pred)
    raw = metrics.rmse(E, R)
    # the same in-band error less its mean over the test rows: what is left once the constant is not scored
    # (a mount's pitch, which a wheel reference cannot see, is a constant)
    ac = None if prep.score_band is None else ((pred - E).std(axis=0), (R - E).std(axis=0))
    mx = metrics.max_error(E, pred)
    cover = None if std is None else uncertainty.coverage(E, pred, std)
    rows = [{"trainer": name, "axis": a, "rmse": float(cal[k]), "raw_rmse": float(raw[k]),
             "reduction_pct": finite(metrics.reduction_pct(raw[k], cal[k])),
             "floor_static": None, "floor_filtered": None, "max_error": float(mx[k]),
             "iterations": int(model.iterations), "seconds": float(seconds), "stop_reason": model.stop_reason,
             "scored_against": columns.scored_against, "band_hz": band_json(prep.score_band),
             "out_of_envelope_pct": None if env is None else float(env["pct"]),
             "out_of_envelope_inputs": None if env is None else env["inputs"],
             "sigma_mean": None if std is None else finite(std[:, k].mean()),
             "coverage_2sigma": None if cover is None else finite(cover[k])} for k, a in enumerate(axes)]
    split = envelope_split(E, pred, None if env is None else env["rows"])
    # a residual network replaced by its own linear part (calib/linear_part.py): its row is that closed form's,
    # and the table says so (an LM row equal to fir's to every digit read as a tie of two methods)
    kept = (model.info.get("linear_part") or {}).get("chosen")
    for k, r in enumerate(rows):
        r["online"] = method_for(model, prep)
        r["rmse_ac"], r["raw_rmse_ac"] = (None, None) if ac is None else (float(ac[0][k]), float(ac[1][k]))
        r["model_kept"] = kept
        r["rmse_in_envelope"], r["rmse_out_of_envelope"] = split[0][k], split[1][k]
    return rows


def band_json(band) -> list | None:
    """A band as JSON: [lo, hi] Hz, hi None for no upper edge; None when not scored in a band."""
    return None if band is None else [float(band[0]), float(band[1]) if np.isfinite(band[1]) else None]


def envelope_split(E: np.ndarray, pred: np.ndarray, outside: np.ndarray | None) -> tuple[list, list]:
    """Per axis the RMSE on the test rows inside the training envelope and on those outside it (None where
    a side has no row, or the model has no envelope): what leaving the envelope did to the error."""
    n_out = pred.shape[1]
    if outside is None:
        return [None] * n_out, [None] * n_out
    sides = []
    for m in (~outside, outside):
        sides.append([float(v) for v in metrics.rmse(E[m], pred[m])] if m.any() else [None] * n_out)
    return sides[0], sides[1]


def finish(rows: list[dict], prep: Prepared) -> dict | None:
    """Every row's floors (the call's ``floor`` hook), excitation, ``train_unexcited`` and ``same_drive``;
    returns what the hook gave (None without it)."""
    axes = prep.opts.axes
    hook = prep.opts.floor
    # the floors read the true parameters: the hook gets the drives as given, not the calibrator's views
    truth_blocks = dataclasses.replace(prep.blocks, test_drives=list(prep.truth_test or prep.truth_train))
    found = floors(hook, truth_blocks, prep.columns, prep.truth_train) if hook is not None else None
    for r in rows:
        for k in (*FLOOR_KEYS, *OPTIONAL_FLOOR_KEYS):
            r[k] = None if found is None or found.get(k) is None else found[k][axes.index(r["axis"])]
        r["raw_beats_floor_blind"] = (None if r["floor_blind"] is None or r["raw_rmse"] is None
                                      else bool(r["raw_rmse"] < r["floor_blind"]))
        # below the best non-causal linear filter of the TRUE parameters: the calibrator has learned
        # the drive's signal (a manoeuvre's few acceleration levels), not the sensor
        ff = r["floor_filtered"]
        r["beats_floor"] = None if ff is None or not ff > NEGLIGIBLE else bool(r["rmse"] < ff)
    excitation(rows, prep.blocks, axes)
    for r in rows:
        r["train_unexcited"] = bool(prep.offsets and r["axis"] in prep.offsets)
        r["same_drive"] = bool(prep.same)
    return found


def excitation(rows: list[dict], blocks: Blocks, axes) -> None:
    """``truth_rms``, ``noise_rms``, ``noise_source`` and ``unexcited`` of every row (module docstring of
    :mod:`accelcal.calib.api`)."""
    te = blocks.te
    truth_rms = te["E"].std(axis=0)
    parts = [p for p in blocks.test_parts if len(p.t) > 1]
    sq = sum((np.diff(p.raw, axis=0) ** 2).sum(axis=0) for p in parts)
    n = sum(len(p.t) - 1 for p in parts)
    white = np.sqrt(sq / (2.0 * n)) if n else np.full(len(axes), np.nan)
    for r in rows:
        k = axes.index(r["axis"])
        fs = r.get("floor_static")
        use_floor = fs is not None and fs > NEGLIGIBLE
        noise = float(fs) if use_floor else finite(white[k])
        r["truth_rms"] = float(truth_rms[k])
        r["noise_rms"] = noise
        r["noise_source"] = "floor_static" if use_floor else "raw_diff"
        r["unexcited"] = bool(noise is not None and r["truth_rms"] < max(noise, NEGLIGIBLE))


def finite(v) -> float | None:
    """JSON-safe number: None where the value is undefined (e.g. reduction vs a zero raw RMSE)."""
    v = float(v)
    return v if np.isfinite(v) else None


def _runs(rows) -> list[slice]:
    """``rows`` (a slice, or row indices where some were left out) as contiguous slices: the floors'
    filters run over contiguous rows."""
    if isinstance(rows, slice):
        return [rows]
    rows = np.asarray(rows)
    cut = np.flatnonzero(np.diff(rows) != 1) + 1
    return [slice(int(r[0]), int(r[-1]) + 1) for r in np.split(rows, cut) if len(r)]


def floors(floor: Floor, blocks: Blocks, columns: Columns, train) -> dict | None:
    """The hook's floors over the test rows (one float per calibrated axis), or None if it has none."""
    keep = [(d, sl) for d, p in zip(blocks.test_drives, blocks.test_parts) if len(p.t) for sl in _runs(p.rows)]
    if not keep:
        return None
    found = floor([d for d, _ in keep], [r for _, r in keep], list(columns.truth), train=train)
    if found is None or any(found.get(k) is None for k in FLOOR_KEYS):
        return None
    out = dict(found)
    for k in (*FLOOR_KEYS, *OPTIONAL_FLOOR_KEYS):
        if k not in FLOOR_KEYS and found.get(k) is None:
            out[k] = None
            continue
        vals = [float(v) for v in found[k]]
        if len(vals) != len(columns.truth):
            raise ValueError(f"floor hook gave {len(vals)} {k} values for {len(columns.truth)} truth columns")
        out[k] = [finite(v) for v in vals]
    return out
