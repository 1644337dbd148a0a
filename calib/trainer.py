"""What a trainer is: a name, a title, its options, and ``fit(context, options) -> CalibrationModel``.

:func:`accelcal.calib.api.calibrate` prepares the data once per call (features, chronological
blocks, normalization on the training block, ONE network and ONE set of initial weights) and
hands every requested trainer the same :class:`FitContext`; the trainer returns a
:class:`accelcal.calib.model.CalibrationModel`, and ``calibrate`` evaluates all of them on the
same test rows. Adding a trainer is one module that defines a :class:`Trainer` and one entry
in :mod:`accelcal.calib.registry`; nothing else names trainers. A trainer whose map is neither a
network nor the linear calibration declares its map as a kind of :mod:`accelcal.calib.kinds`
(inputs, prediction, band, what its file holds) and returns a model of that ``kind``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np
import torch

from accelcal.core.errors import BadInput

from accelcal.calib import drive_offsets, linear_part
from accelcal.calib.features import MinMax, resolve
from accelcal.calib.lsq import Problem, TrainResult
from accelcal.calib.model import CalibrationModel
from accelcal.calib.network import MLP

@dataclass(frozen=True)
class FitContext:
    """What one trainer gets from ``calibrate``: the training (and validation) rows, and the
    network and initial weights every ``shared_network`` trainer starts from, so that the
    trainers differ in the training algorithm only."""

    trainer: str                  # the name of the trainer being fitted (stamped on its model)
    axes: tuple[str, ...]
    reference: str
    feature_spec: dict            # the call's features (the network's inputs)
    net: MLP
    p0: torch.Tensor              # the shared initial weights
    train: Problem                # training rows, inputs and targets normalized to [-1, 1]
    val: Problem | None           # validation rows (early stopping), or None without any
    x_norm: MinMax
    y_norm: MinMax
    targets: np.ndarray           # (n_train, n_out) training reference in m/s^2, not normalized
    raw3: Callable[[], np.ndarray]  # (n_train, 3) raw output of the training rows, built on first call
    groups: np.ndarray | None = None  # (n_train,) power-up label of each training row, None: one power-up
    # the same rows in physical units, for the plugins (accelcal.calib.plugin.FitData): the training rows'
    # inputs, the validation rows' inputs and target, and the validation rows' raw output
    inputs: np.ndarray | None = None
    val_inputs: np.ndarray | None = None
    val_targets: np.ndarray | None = None
    val_raw3: Callable[[], np.ndarray] | None = None

    def within(self, a):
        """``a`` (training rows first) less each power-up's mean plus the overall mean: the closed-form
        trainers fit on it to get the map of the joint fit with per-drive offsets (Frisch-Waugh-Lovell,
        :mod:`accelcal.calib.drive_offsets` eq. 1); ``a`` itself with one power-up."""
        return drive_offsets.within(a, self.groups)

    def network_model(self, result: TrainResult) -> CalibrationModel:
        """The trained shared network as a model (``kind="mlp"``)."""
        params = result.params.detach().cpu().numpy().astype(np.float64)
        if not np.isfinite(params).all():
            raise RuntimeError(f"trainer {self.trainer!r} returned non-finite weights")
        sizes, skip, info = self.net.sizes, self.net.skip, {"options": result.info.get("options"),
                                                            "solve_fallbacks": result.info.get("solve_fallbacks")}
        if self.net.skip and self.net.fixed_skip and len(self.net.sizes) > 2:
            # a residual network is kept only where it beats its own linear part on the validation rows
            linear = linear_part.fir_params(self.within(self.train.X), self.within(self.train.T)).detach().cpu().numpy()
            use_linear, info["linear_part"] = linear_part.choose(self.net, params, linear, self.val)
            if use_linear:
                sizes, skip, params = (self.net.n_in, self.net.n_out), False, linear.astype(np.float64)
        return CalibrationModel(kind="mlp", trainer=self.trainer, axes=self.axes, feature_spec=self.feature_spec,
                                reference=self.reference, sizes=sizes, skip=skip,
                                clamp=self.net.clamp, params=params, x_norm=self.x_norm, y_norm=self.y_norm,
                                record=result.record, stop_reason=result.stop_reason,
                                iterations=result.iterations, best_iteration=result.best_iteration, info=info)

    def linear_model(self, coef: np.ndarray, stop_reason: str = "closed_form") -> CalibrationModel:
        """A linear calibration of the three raw axes (``kind="linear"``): ``coef`` (n_out, 4),
        row j = [C_j1, C_j2, C_j3, d_j] (:func:`accelcal.calib.linear.apply_linear`)."""
        spec = resolve("x:0;y:0;z:0", self.axes).to_dict() | {"name": "linear"}
        return CalibrationModel(kind="linear", trainer=self.trainer, axes=self.axes, feature_spec=spec,
                                reference=self.reference, coef=np.asarray(coef, dtype=np.float64),
                                stop_reason=stop_reason)


@dataclass(frozen=True)
class Trainer:
    """One calibration method as ``calibrate`` sees it."""

    name: str                     # ``--trainer NAME``, the rows' and the model's ``trainer``
    title: str                    # for people: ``--trainer`` help, the paper's table
    fit: Callable[[FitContext, Any], CalibrationModel]   # (context, options or None) -> model
    options: type | None = None   # dataclass of its options (``options={name: {...}}``); None: none
    shared_network: bool = False  # trains the shared network from the shared initial weights

    def make_options(self, given: Mapping | None):
        """The options object for ``given`` overrides (BadInput naming the trainer when they do not fit)."""
        if self.options is None:
            if given:
                raise BadInput(f"trainer {self.name!r} takes no options", field="options")
            return None
        try:
            return self.options(**dict(given or {}))
        except (TypeError, ValueError) as exc:
            raise BadInput(f"options for trainer {self.name!r}: {exc}", field="options") from None
