"""Stage 2 of ``calibrate``: one trainer fitted on the shared context, then what every fitted map gets
beside its parameters: the sample rate it refuses other data at, a plain network's continuation beyond
the envelope, the offset-only axes, and its per-drive offsets (:mod:`accelcal.calib.drive_offsets`).
What a map can take is asked of its kind (:mod:`accelcal.calib.kinds`)."""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from accelcal.calib import drive_offsets as _offsets
from accelcal.calib import uncertainty
from accelcal.calib.model import CalibrationModel
from accelcal.calib.plugin import PluginTrainer
from accelcal.calib.plugin_model import fit_plugin
from accelcal.calib.protocol import RATE_RTOL
from accelcal.calib.stages.prepare import Prepared
from accelcal.calib.stop_reasons import STOP_REASONS
from accelcal.calib.trainer import Trainer


def fit(trainer: Trainer, prep: Prepared) -> tuple[CalibrationModel, float]:
    """The trainer's model, finished, and the trainer's own wall time (s)."""
    ctx = prep.ctx
    t0 = time.perf_counter()
    ctx_t, opts = replace(ctx, trainer=trainer.name), prep.trainer_options[trainer.name]
    # a plugin's fit is accelcal's wrapper around the plugin's own (accelcal.calib.plugin_model)
    model = fit_plugin(trainer, ctx_t, opts) if isinstance(trainer, PluginTrainer) else trainer.fit(ctx_t, opts)
    seconds = time.perf_counter() - t0
    if model.stop_reason not in STOP_REASONS:
        raise RuntimeError(f"trainer {trainer.name!r} stopped for {model.stop_reason!r}, which is not in "
                           "accelcal.calib.stop_reasons.STOP_REASONS")
    model.sample_rate_hz = prep.rate
    # the nominal rate (a recording's 1 / median step, or its --resample rate) and the tolerance
    # within which data of another rate is accepted (accelcal.calib.protocol.RATE_RTOL)
    model.info["sample_rate_rtol"] = RATE_RTOL
    # the units it was trained on: apply refuses another unit unless told (accelcal apply --allow-other-unit)
    model.info["units"] = [list(u) for u in prep.units]
    if model.map.wants_extension(model):
        model.extension = prep.extension
    if model.calibrates:
        model.offset_only = prep.offsets
        model.offset_temp = prep.offset_temp if model.map.reads_features else None
        if ctx.groups is not None:
            _fit_offsets(model, prep)
        if prep.opts.constant == "raw" or (prep.opts.fit_band is not None and prep.opts.fit_band[0] > 0):
            _raw_constant(model, prep)
    return model, seconds


def _raw_constant(model: CalibrationModel, prep: Prepared) -> None:
    """``constant="raw"``: the gains from the reference, the constant from the raw output. A reference whose DC
    is not the sensor's (the wheels do not see the mount's pitch or the road's grade: a_enc lacks g sin of
    both) would otherwise put its own DC into the output. Also always for a map fitted in a band without DC
    (``fit_band`` with a low edge above 0): its fitted constant is the intercept of zero-mean data, and
    through its gains it would pass the other axes' DC (z's 9.8 m/s^2) to every output. The constant is set
    so that the output's mean on the (unfiltered) training rows equals the raw axes' mean there;
    ``info["raw_constant"]`` the shift."""
    axes = prep.opts.axes
    parts = [p for p in prep.blocks.train_parts if len(p.t)]
    X = np.concatenate([model.inputs(prep.train[p.drive])[p.rows] for p in parts], axis=0)
    raw = np.concatenate([prep.train[p.drive].stack("a_raw")[p.rows][:, ["xyz".index(a) for a in axes]]
                          for p in parts], axis=0)
    shift = raw.mean(axis=0) - model.predict_inputs(X).mean(axis=0)
    model.shift_output(shift)
    model.info["raw_constant"] = {"shift": shift.tolist()}


def _fit_offsets(model: CalibrationModel, prep: Prepared) -> None:
    """The fitted per-drive offsets of ``model`` from its training residuals; the map's constant moves to
    their equal-weight gauge (:func:`accelcal.calib.drive_offsets.offsets`); ``info["drive_offsets"]``."""
    ctx, blocks, train, axes = prep.ctx, prep.blocks, prep.train, prep.opts.axes
    parts = [p for p in blocks.train_parts if len(p.t)]
    X = np.concatenate([model.inputs(train[p.drive])[p.rows] for p in parts], axis=0)
    fit = _offsets.offsets(blocks.tr["T"] - model.predict_inputs(X), ctx.groups)
    fit = _offsets.with_map_part(fit, uncertainty.offset_map_var(model, X, ctx.groups,
                                                                 fit.within * np.sqrt(fit.inflation), ctx.raw3))
    model.shift_output(fit.shift)
    if model.offset_only:     # y = raw - offset there: its constant is the offset
        model.offset_only = {a: v - float(fit.shift[axes.index(a)]) for a, v in model.offset_only.items()}
    model.info["drive_offsets"] = _offsets.summary(fit, train, blocks.train_parts, axes)
