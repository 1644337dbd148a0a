"""The two trainers without a network: ``linear`` (the classical bias + scale + misalignment
calibration by least squares, :mod:`accelcal.calib.linear`) and ``none`` (the raw output,
to show what calibration gains).

They live apart from :mod:`accelcal.calib.linear` because the model format
(:mod:`accelcal.calib.model`) applies a linear calibration, and a trainer builds a model.
"""
from __future__ import annotations

from accelcal.calib.features import resolve
from accelcal.calib.linear import fit_linear
from accelcal.calib.model import CalibrationModel
from accelcal.calib.trainer import FitContext, Trainer


def fit_linear_calibration(ctx: FitContext, options: None) -> CalibrationModel:
    return ctx.linear_model(fit_linear(ctx.within(ctx.raw3()), ctx.within(ctx.targets)))


def fit_none(ctx: FitContext, options: None) -> CalibrationModel:
    spec = resolve(";".join(f"{a}:0" for a in ctx.axes), ctx.axes).to_dict() | {"name": "none"}
    return CalibrationModel(kind="none", trainer=ctx.trainer, axes=ctx.axes, feature_spec=spec,
                            reference=ctx.reference, stop_reason="identity")


LINEAR_TRAINER = Trainer("linear", "linear (bias+scale+misalignment)", fit_linear_calibration)
NONE_TRAINER = Trainer("none", "no calibration", fit_none)
