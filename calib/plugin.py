"""Plugin trainers: a calibration method of your own under accelcal's truth, floors and sweeps.

A plugin is an object with (README "Plugins"; ``examples/accelcal-plugin-median`` is one)::

    name    = "median-affine"        # --trainer NAME: lowercase letters, digits, '_' or '-'
    title   = "robust affine (...)"  # for people: --help, the paper's table
    inputs  = "raw"                  # "raw": a_raw_x, a_raw_y, a_raw_z (k); "features": the call's --features
    options = None                   # or a dataclass of its options (calibrate(options={name: {...}}))
    def fit(self, data: FitData[, options]) -> np.ndarray      # its parameters, 1-D float
    def predict(self, params, X) -> np.ndarray                 # (n, len(data.axes)) m/s^2 for inputs X
    def affine(self, params) -> (C, d)     # optional: a_cal = C x + d on the inputs (``accelcal export``)
    def check(self, params, n_in, n_out)   # optional: raise ValueError for parameters it cannot use

found by an entry point of the group ``accelcal.trainers`` (``NAME = "module:attr"``), by
``ACCELCAL_TRAINERS=module:attr`` or by ``--trainer module:attr`` (:mod:`accelcal.calib.registry`).
Its module needs numpy and this module only (no torch). An object that is an
:class:`accelcal.calib.trainer.Trainer` is taken as a built-in is (the full contract, torch and all).

Same contract as the built-ins: ``fit`` gets the training rows of the drives' calibration view
(:func:`accelcal.core.record.calib_view`: no truth column but the call's target, no realized unit
parameter) as :class:`FitData`, in physical units; its model is a ``kind="plugin"`` model
(:class:`accelcal.calib.kinds.Plugin`) that gets the per-drive offsets, the band (the residual scatter
on the validation blocks; a plugin's parameter covariance is not known to accelcal), the online
correction and the rows as every model does. The model file (.npz, no pickle) holds the parameters as
an array and ``info["plugin"]`` = {"target": "module:attr", "inputs", "shift"}; loading it imports the
target only when it is a known plugin (installed entry point, ``ACCELCAL_TRAINERS`` or this run's
``--trainer``), never a module a file names on its own.

Whatever a plugin does wrong is ONE line naming it (:class:`PluginError`, exit 2), never a traceback:
its module does not import, the attribute is missing, ``fit`` or ``predict`` raises, returns NaN or an
array of the wrong shape.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from accelcal.core.errors import BadInput

#: what ``inputs`` may be
INPUTS = ("raw", "features")


class PluginError(BadInput):
    """A plugin's failure: one line naming it (``entry``: its :class:`accelcal.calib.registry.Entry`)."""

    def __init__(self, entry, message: str):
        super().__init__(f"{entry.describe()}: {message}", field="--trainer")


@dataclass(frozen=True)
class FitData:
    """What a plugin's ``fit`` gets: the training (and validation) rows, physical units (m/s^2, degC,
    rad/s), chronological blocks of the calibration view of the training drives (no truth)."""

    trainer: str                      # the plugin's name
    axes: tuple[str, ...]             # the calibrated axes: the columns of ``targets`` and of predict's output
    reference: str                    # what the targets are (truth, kinematic, encoder)
    columns: tuple[str, ...]          # the input names, in the columns of ``X``
    X: np.ndarray                     # (n_train, n_in) inputs of the training rows
    targets: np.ndarray               # (n_train, n_out) the training target
    X_val: np.ndarray | None          # validation rows (None without): for early stopping
    targets_val: np.ndarray | None
    groups: np.ndarray | None         # (n_train,) power-up label of each training row; None: one power-up

    def within(self, a: np.ndarray) -> np.ndarray:
        """``a`` (training rows) less each power-up's mean plus the overall mean (Frisch-Waugh-Lovell, as
        the built-in closed forms fit; :mod:`accelcal.calib.drive_offsets`): fit the map on this to get the
        map of the joint fit with per-drive offsets, which accelcal then fits itself."""
        a = np.asarray(a, dtype=np.float64)
        if self.groups is None:
            return a
        out = a.copy()
        for g in np.unique(self.groups):
            rows = self.groups == g
            out[rows] -= a[rows].mean(axis=0)
        return out + a.mean(axis=0)


def check_object(obj, entry) -> str:
    """The plugin object's ``inputs``; PluginError naming what it lacks."""
    for attr in ("fit", "predict"):
        if not callable(getattr(obj, attr, None)):
            raise PluginError(entry, f"its object has no method {attr!r} (see `accelcal calibrate --help`, "
                                     "README \"Plugins\")")
    if not isinstance(getattr(obj, "title", None), str):
        raise PluginError(entry, "its object has no title (a str attribute 'title')")
    inputs = getattr(obj, "inputs", "raw")
    if inputs not in INPUTS:
        raise PluginError(entry, f"inputs is {inputs!r}, expected one of {', '.join(INPUTS)}")
    return inputs


def checked_params(params, entry) -> np.ndarray:
    """``fit``'s return as a finite 1-D float64 array; PluginError otherwise."""
    try:
        p = np.asarray(params, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise PluginError(entry, f"fit returned {type(params).__name__}, not an array of numbers ({exc})") from None
    if p.ndim != 1 or p.size == 0:
        raise PluginError(entry, f"fit returned parameters of shape {p.shape}, expected a non-empty 1-D array")
    if not np.isfinite(p).all():
        raise PluginError(entry, f"fit returned {int((~np.isfinite(p)).sum())} non-finite parameter(s) (NaN or inf)")
    return p


def checked_output(y, n: int, n_out: int, entry) -> np.ndarray:
    """``predict``'s return as a finite (n, n_out) float64 array; PluginError otherwise."""
    try:
        y = np.asarray(y, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise PluginError(entry, f"predict returned {type(y).__name__}, not an array of numbers ({exc})") from None
    if y.shape != (n, n_out):
        raise PluginError(entry, f"predict returned shape {y.shape}, expected ({n}, {n_out})")
    if not np.isfinite(y).all():
        raise PluginError(entry, f"predict returned {int((~np.isfinite(y)).sum())} non-finite value(s) (NaN or inf)")
    return y


def call(entry, what: str, fn, *args):
    """``fn(*args)``; whatever the plugin raises is a PluginError naming it and ``what``."""
    try:
        return fn(*args)
    except BadInput:
        raise
    except Exception as exc:   # the plugin's own code: any failure is its failure, one line
        text = str(exc).strip().splitlines()
        raise PluginError(entry, f"{what} raised {type(exc).__name__}: {text[0] if text else '(no message)'}") from None


@dataclass(frozen=True)
class PluginTrainer:
    """A plugin as ``calibrate`` sees a trainer (the fields of :class:`accelcal.calib.trainer.Trainer`); its
    fit is :func:`accelcal.calib.plugin_model.fit_plugin`, which the fit stage calls for it (this module
    imports no model: the model's kinds find a plugin through the registry, which imports this one)."""

    name: str
    title: str
    obj: object                   # the plugin's own object
    entry: object                 # its accelcal.calib.registry.Entry
    inputs: str                   # "raw" or "features"
    options: type | None = None
    shared_network: bool = False

    def make_options(self, given):
        """The options object for ``given`` overrides (BadInput naming the plugin when they do not fit)."""
        if self.options is None:
            if given:
                raise PluginError(self.entry, "it takes no options")
            return None
        try:
            return self.options(**dict(given or {}))
        except (TypeError, ValueError) as exc:
            raise PluginError(self.entry, f"options: {exc}") from None


def as_trainer(obj, entry):
    """The trainer of the plugin object ``obj`` (its entry ``entry``): ``obj`` itself when it is a full
    :class:`accelcal.calib.trainer.Trainer` (it has ``fit``, ``make_options`` and ``shared_network``),
    else a :class:`PluginTrainer`."""
    if all(hasattr(obj, a) for a in ("fit", "make_options", "shared_network", "title")) and not callable(
            getattr(obj, "predict", None)):
        return obj
    inputs = check_object(obj, entry)
    return PluginTrainer(entry.name, obj.title, obj, entry, inputs, options=getattr(obj, "options", None))
