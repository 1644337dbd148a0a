"""A plugin's fit as a model: :class:`accelcal.calib.plugin.FitData` from the call's
:class:`accelcal.calib.trainer.FitContext`, the plugin's parameters checked, a ``kind="plugin"`` model
(:class:`accelcal.calib.kinds.Plugin`) whose prediction on the training rows is checked before anything
else reads it. Apart from :mod:`accelcal.calib.plugin` because this side imports the model (torch)."""
from __future__ import annotations

import numpy as np

from accelcal.calib.features import resolve
from accelcal.calib.model import CalibrationModel
from accelcal.calib.plugin import FitData, PluginTrainer, call, checked_params
from accelcal.calib.trainer import FitContext

#: the feature spec of a plugin reading the three raw axes (``inputs="raw"``): their current samples
RAW_SPEC = "x:0;y:0;z:0"


def fit_plugin(trainer: PluginTrainer, ctx: FitContext, options) -> CalibrationModel:
    """The plugin's model fitted on the call's rows (module docstring)."""
    obj, entry, inputs = trainer.obj, trainer.entry, trainer.inputs
    if inputs == "raw":
        spec = resolve(RAW_SPEC, ctx.axes).to_dict() | {"name": "raw"}
        X, X_val = ctx.raw3(), (None if ctx.val_raw3 is None else ctx.val_raw3())
    else:
        spec = ctx.feature_spec
        X, X_val = ctx.inputs, ctx.val_inputs
    columns = tuple(resolve(spec, ctx.axes).columns)
    data = FitData(trainer=entry.name, axes=tuple(ctx.axes), reference=ctx.reference, columns=columns,
                   X=_frozen(X), targets=_frozen(ctx.targets), X_val=_frozen(X_val),
                   targets_val=_frozen(ctx.val_targets if X_val is not None else None),
                   groups=None if ctx.groups is None else _frozen(ctx.groups))
    args = (data,) if options is None else (data, options)
    params = checked_params(call(entry, "fit", obj.fit, *args), entry)
    model = CalibrationModel(kind="plugin", trainer=entry.name, axes=tuple(ctx.axes), feature_spec=spec,
                             reference=ctx.reference, params=params, stop_reason="plugin",
                             info={"plugin": {"target": entry.target, "origin": entry.origin, "inputs": inputs,
                                              "title": obj.title, "shift": [0.0] * len(ctx.axes)}})
    model.predict_inputs(np.asarray(X))     # the plugin's predict checked (shape, finite) before any stage reads it
    return model


def _frozen(a):
    """A read-only copy: a plugin that writes into its data must not change what the next trainer sees."""
    if a is None:
        return None
    a = np.array(a, dtype=np.float64 if np.issubdtype(np.asarray(a).dtype, np.floating) else None, copy=True)
    a.setflags(write=False)
    return a
