"""The axes a call's training rows leave unexcited (part of :mod:`accelcal.calib.stages.prepare`).

An axis whose training target moves less than the noise (the ``unexcited`` test of the rows, on the
training rows: a straight cruise's y) identifies nothing but its offset: every model outputs that raw
axis less the mean offset of the training rows there (rows ``train_unexcited``,
``info["train_unexcited"]``, :attr:`accelcal.calib.model.CalibrationModel.offset_only`; its predictive
std is NaN, since the scale error it leaves is unknown).
"""
from __future__ import annotations

import numpy as np

from accelcal.calib import drive_offsets as _offsets
from accelcal.calib.features import FeatureSpec
from accelcal.calib.report import NEGLIGIBLE


def offset_only_axes(blocks, axes, spec: FeatureSpec, labels=None) -> tuple[dict | None, dict | None]:
    """({axis: offset}, {axis: [slope, reference]} or None) for each axis whose training target's
    spread about its mean is below the raw output's white-noise level (first differences, as
    the rows' excitation on the test rows, :mod:`accelcal.calib.stages.score`); ``blocks``: the call's
    :class:`accelcal.calib.stages.prepare.Blocks`.

    The offset is ``mean(raw - target)``. Where the features read the temperature, the axis's bias
    drift is identified although its scale is not: ``raw - target = offset + slope (temp - ref)`` by
    least squares, the slope from the variation within each training power-up when ``labels`` (the
    per-drive offsets' row labels) are given (Frisch-Waugh-Lovell, as the closed-form trainers fit),
    ``ref`` the training rows' mean temperature; an axis whose temperature never moves gets no slope.
    Motion on the other axes that leaks in through cross-axis terms and happens to correlate with the
    warm-up moves the slope (the axis has no cross-axis terms to take it: measured ~10 % on z of a
    straight drive of a 1 % cross-axis part that warms early in the drive)."""
    parts = [p for p in blocks.train_parts if len(p.t) > 1]
    if not parts:
        return None, None
    sq = sum((np.diff(p.raw, axis=0) ** 2).sum(axis=0) for p in parts)
    white = np.sqrt(sq / (2.0 * sum(len(p.t) - 1 for p in parts)))
    tr = blocks.tr
    spread = tr["T"].std(axis=0)
    flat = [k for k in range(len(axes)) if spread[k] < max(white[k], NEGLIGIBLE)]
    if not flat:
        return None, None
    d = tr["raw"] - tr["T"]
    out = {axes[k]: float(d[:, k].mean()) for k in flat}
    if not spec.temperature:
        return out, None
    col = spec.columns.index("temp")
    temp = np.concatenate([p.X[:, col] for p in blocks.train_parts], axis=0)
    ref = float(temp.mean())
    x = temp - ref
    w = _offsets.within(np.column_stack([x, d]), labels)
    w = w - w.mean(axis=0)
    xc, dc = w[:, 0], w[:, 1:]
    sxx = float(xc @ xc)
    if not sxx > 1e-12 * len(x):      # the temperature never moved within a power-up
        return out, None
    terms = {}
    for k in flat:
        slope = float(xc @ dc[:, k]) / sxx
        out[axes[k]] = float((d[:, k] - slope * x).mean())
        terms[axes[k]] = [slope, ref]
    return out, terms
