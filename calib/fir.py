"""``fir``: least squares on exactly the network's inputs -- the network's linear part trained alone.

The ``linear`` baseline sees the three current raw samples and a constant; the network sees the
call's whole feature set (delayed taps of every axis, temperature, angular rates, the paper's
white-noise input). A gain of the network over ``linear`` is then partly the inputs, not the
network. ``fir`` takes the network's own inputs (the same :class:`accelcal.calib.features.FeatureSpec`,
the same training rows and normalization) and fits the affine map ``y = S x + b`` to them by least
squares: a linear FIR filter over the taps, plus the other inputs. Whatever the network gains over
``fir`` is what its hidden units contribute.

The fit is the residual network's fixed skip part (:func:`accelcal.calib.network.init_output_lsq`
with ``skip=True``: the same solve on the same rows), so with features other than ``paper`` the
network at 0 epochs predicts exactly what ``fir`` does; with ``paper`` (n(k), a_o(k), a_o(k-1) of
each axis), whose plain network has no skip part, it is the affine fit on those inputs. The model is a network without a hidden
layer, ``sizes = (n_in, n_out)``: :class:`accelcal.calib.network.MLP`'s output layer IS the affine
map, so it saves, loads and applies as any ``mlp`` model.
"""
from __future__ import annotations

import numpy as np
import torch

from accelcal.calib.model import CalibrationModel
from accelcal.calib.linear_part import fir_params
from accelcal.calib.network import MLP
from accelcal.calib.trainer import FitContext, Trainer


def fit_fir(ctx: FitContext, options: None) -> CalibrationModel:
    net = MLP((ctx.net.n_in, ctx.net.n_out))
    params = fir_params(ctx.within(ctx.train.X), ctx.within(ctx.train.T)).detach().cpu().numpy().astype(np.float64)
    if not np.isfinite(params).all():
        raise RuntimeError("the fir least-squares fit is not finite")
    return CalibrationModel(kind="mlp", trainer=ctx.trainer, axes=ctx.axes, feature_spec=ctx.feature_spec,
                            reference=ctx.reference, sizes=net.sizes, params=params, x_norm=ctx.x_norm,
                            y_norm=ctx.y_norm, stop_reason="closed_form")


TRAINER = Trainer("fir", "linear FIR on the network's inputs (least squares)", fit_fir)
