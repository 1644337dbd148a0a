"""The model kinds: what a trained map does with the fields a model file stores.

A :class:`accelcal.calib.model.CalibrationModel` is a record (weights, normalization, feature spec,
training record, band); its ``kind`` names the map that reads it, one :class:`Kind` of
:data:`KINDS`. Everything that differs between maps is here and nowhere else: which inputs the map
reads, its prediction, its constant term (moved by the per-drive offsets), its predictive band
(:mod:`accelcal.calib.uncertainty` holds the formulas) and what a file of its kind must contain.
The calibration stages (:mod:`accelcal.calib.stages`) and the model ask a kind what it can do
(:attr:`Kind.calibrates`, :attr:`Kind.is_network`, :attr:`Kind.has_envelope`, ...) instead of
naming it.

A new kind of map (a trainer whose model is neither a network nor the linear calibration) is a
subclass of :class:`Kind` and one entry in :data:`KINDS`; its trainer builds a ``CalibrationModel``
with that ``kind``. The three kinds:

* ``mlp`` -- :class:`Network`: a network of :class:`accelcal.calib.network.MLP` on the call's
  feature matrix (lm, gn, gd, adam; ``fir`` is one without a hidden layer), normalized in and out.
* ``linear`` -- :class:`Linear`: bias + scale + misalignment on the three raw axes
  (:mod:`accelcal.calib.linear`), physical units.
* ``none`` -- :class:`Identity`: the raw output of the calibrated axes, for comparison; nothing is
  fitted, so it gets no offsets, band, online correction or rate check.
* ``plugin`` -- :class:`Plugin`: a plugin trainer's map (:mod:`accelcal.calib.plugin`), its prediction
  the plugin's own code, found again at load time by the target the file records.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
import torch

from accelcal.core.errors import BadInput
from accelcal.core.vocab import AXES

from accelcal.calib import envelope, uncertainty
from accelcal.calib.features import MinMax
from accelcal.calib.linear import apply_linear
from accelcal.calib.network import MLP
from accelcal.calib.plugin import call, checked_output
from accelcal.calib.registry import ENV, TRAINERS
from accelcal.calib.protocol import check_columns, drive_name

#: rows per forward pass of a network's prediction
CHUNK = 1 << 16


class Kind:
    """One kind of map. Methods take the model whose fields they read (a kind holds no state)."""

    name = ""
    #: something is fitted: per-drive offsets, offset-only axes, a band, the online correction and the
    #: sample-rate check apply (False: the raw output itself)
    calibrates = True
    #: a trained network (the training curves of :func:`accelcal.calib.plots.plot_report`)
    is_network = False
    #: its inputs have a training envelope (:mod:`accelcal.calib.envelope`; ``out_of_envelope_pct``)
    has_envelope = False
    #: its inputs are the call's feature matrix (so the temperature, where the features read it)
    reads_features = False

    def input_names(self, model) -> list[str]:
        """The names of the columns of :meth:`inputs`."""
        raise NotImplementedError

    def raw_input(self, axis: str) -> str:
        """The input column that is the raw output of ``axis`` (an offset-only axis is that less its offset)."""
        return f"a_raw_{axis}"

    def inputs(self, model, drive) -> np.ndarray:
        """The map's raw inputs for every row of ``drive``; columns checked."""
        cols = self.input_names(model)
        check_columns(drive, cols, where=drive_name(drive, 0))
        return np.stack([np.asarray(drive[c], dtype=np.float64) for c in cols], axis=1)

    def predict(self, model, X: np.ndarray) -> np.ndarray:
        """The map's output (n, n_out) m/s^2 for the inputs ``X`` of :meth:`inputs`."""
        raise NotImplementedError

    def shift_output(self, model, delta: np.ndarray) -> None:
        """Add ``delta`` (n_out,) m/s^2 to the map's constant term."""

    def std(self, model, X: np.ndarray) -> np.ndarray:
        """Predictive std (n, n_out) m/s^2 from the model's ``unc_cov`` / ``unc_sigma``."""
        raise NotImplementedError(f"a {self.name!r} model has no band")

    def envelope(self, model, X: np.ndarray) -> dict | None:
        """Share of the rows of ``X`` outside the training envelope; None without one."""
        return None

    def wants_extension(self, model) -> bool:
        """Whether it takes the linear continuation beyond the envelope (:mod:`accelcal.calib.envelope`)."""
        return False

    # -- the band (accelcal.calib.uncertainty) --------------------------------------------------
    def band_regressors(self, model, drive, part) -> np.ndarray:
        """The regressors of the leave-one-drive-out offsets on ``part`` (a block of ``drive``)."""
        raise NotImplementedError(f"a {self.name!r} model has no band")

    def fit_band(self, model, ctx, sigma: np.ndarray, within: np.ndarray) -> int:
        """Set ``unc_sigma`` (the residual std ``sigma`` m/s^2) and ``unc_cov`` (from the training rows of
        ``ctx`` and the within-drive std ``within``); return the covariance's rank."""
        raise NotImplementedError(f"a {self.name!r} model has no band")

    def offset_map_var(self, model, X: np.ndarray, lab: np.ndarray, sigma: np.ndarray,
                       raw3: Callable[[], np.ndarray] | None) -> np.ndarray:
        """(K, n_out): the variance the map's parameter error gives the fitted per-drive offsets
        (:func:`accelcal.calib.uncertainty.offset_map_var`)."""
        raise NotImplementedError(f"a {self.name!r} model has no per-drive offsets")

    # -- persistence -------------------------------------------------------------------------------
    def check_loaded(self, model, arrays: dict, where: str) -> None:
        """Validate what a file gave ``model`` for this kind and set the arrays it needs (BadInput)."""


class _Features(Kind):
    """A map on the call's feature matrix (the network's, a plugin's): its inputs are the feature spec's."""

    reads_features = True

    def input_names(self, model) -> list[str]:
        return model.spec.columns

    def raw_input(self, axis: str) -> str:
        return f"a_raw_{axis}(k)"

    def inputs(self, model, drive) -> np.ndarray:
        spec = model.spec
        check_columns(drive, spec.required_columns(drive), where=drive_name(drive, 0))
        return spec.matrix(drive)


class Network(_Features):
    name = "mlp"
    is_network = True
    has_envelope = True

    def predict(self, model, X: np.ndarray) -> np.ndarray:
        net = MLP(tuple(model.sizes), skip=model.skip, clamp=model.clamp)
        Zn = model.x_norm.forward(X)
        Z = torch.as_tensor(Zn, dtype=torch.float64)
        p = torch.as_tensor(model.params, dtype=torch.float64)
        with torch.no_grad():
            out = [net.forward(p, Z[s:s + CHUNK]) for s in range(0, Z.shape[0], CHUNK)]
            y = torch.cat(out).numpy() if out else np.zeros((0, net.n_out))
        if model.extension is not None:
            y = envelope.extend(y, Zn, model.extension)
        return model.y_norm.inverse(y)

    def shift_output(self, model, delta: np.ndarray) -> None:
        # the output bias b_L, in normalized units
        n_out = model.sizes[-1]
        k = sum(a * b + b for a, b in zip(model.sizes[:-1], model.sizes[1:])) - n_out
        model.params = model.params.copy()
        model.params[k:k + n_out] += delta / (0.5 * (model.y_norm.hi - model.y_norm.lo))

    def std(self, model, X: np.ndarray) -> np.ndarray:
        net = uncertainty.free_net(model.sizes, model.skip, model.clamp)
        std = uncertainty.network_std(net, model.params, model.x_norm.forward(X), model.unc_cov, model.unc_sigma)
        return std * 0.5 * (model.y_norm.hi - model.y_norm.lo)

    def envelope(self, model, X: np.ndarray) -> dict | None:
        spec = model.spec
        return envelope.summary(model.x_norm.forward(X), envelope.checked_inputs(spec), spec.columns)

    def wants_extension(self, model) -> bool:
        # a plain network with hidden units: a residual one extrapolates along its fixed skip part
        return not model.skip and len(model.sizes) > 2

    def band_regressors(self, model, drive, part) -> np.ndarray:
        return model.x_norm.forward(part.X)

    def fit_band(self, model, ctx, sigma: np.ndarray, within: np.ndarray) -> int:
        scale = 0.5 * (model.y_norm.hi - model.y_norm.lo)
        model.unc_sigma = sigma / scale
        net = uncertainty.free_net(model.sizes, model.skip, model.clamp)
        Z = ctx.train.X.detach().cpu().numpy()
        model.unc_cov, rank = uncertainty.network_cov(net, model.params, Z, within / scale, ctx.groups)
        return rank

    def offset_map_var(self, model, X, lab, sigma, raw3=None) -> np.ndarray:
        return uncertainty.network_offset_var(model, X, lab, sigma)

    def check_loaded(self, model, arrays: dict, where: str) -> None:
        try:
            net = MLP(model.sizes, skip=model.skip, clamp=model.clamp)
        except ValueError as exc:
            raise BadInput(f"'sizes' {list(model.sizes)}: {exc}", source=where) from None
        if net.n_in != model.spec.n_inputs or net.n_out != len(model.axes):
            raise BadInput(f"'sizes' {list(model.sizes)} do not fit {model.spec.n_inputs} inputs and "
                           f"{len(model.axes)} outputs", source=where)
        if model.params.shape != (net.n_params,) or not np.isfinite(model.params).all():
            raise BadInput(f"'params' has shape {model.params.shape} (expected ({net.n_params},)) "
                           "or non-finite values", source=where)
        for nm, n in (("x", net.n_in), ("y", net.n_out)):
            lo, hi = arrays[f"{nm}_lo"], arrays[f"{nm}_hi"]
            if lo.shape != (n,) or hi.shape != (n,) or not (hi > lo).all():
                raise BadInput(f"'{nm}_lo'/'{nm}_hi' normalization is malformed", source=where)
        model.x_norm = MinMax(arrays["x_lo"], arrays["x_hi"])
        model.y_norm = MinMax(arrays["y_lo"], arrays["y_hi"])
        if "ext_L" in arrays:
            model.extension = array(arrays, "ext_L", (net.n_out, net.n_in), where)
        load_band(model, arrays, (net.n_params, net.n_params), where)


class Linear(Kind):
    name = "linear"

    def input_names(self, model) -> list[str]:
        return [f"a_raw_{a}" for a in AXES]

    def predict(self, model, X: np.ndarray) -> np.ndarray:
        return apply_linear(model.coef, X)

    def shift_output(self, model, delta: np.ndarray) -> None:
        model.coef = model.coef.copy()
        model.coef[:, 3] += delta

    def std(self, model, X: np.ndarray) -> np.ndarray:
        return uncertainty.linear_std(X, model.unc_cov, model.unc_sigma)

    def band_regressors(self, model, drive, part) -> np.ndarray:
        return model.inputs(drive)[part.rows]

    def fit_band(self, model, ctx, sigma: np.ndarray, within: np.ndarray) -> int:
        model.unc_sigma = sigma
        model.unc_cov, rank = uncertainty.linear_cov(ctx.within(ctx.raw3()), within)
        return rank

    def offset_map_var(self, model, X, lab, sigma, raw3=None) -> np.ndarray:
        return uncertainty.linear_offset_var(raw3(), lab, sigma)

    def check_loaded(self, model, arrays: dict, where: str) -> None:
        n = len(model.axes)
        if model.coef.shape != (n, 4) or not np.isfinite(model.coef).all():
            raise BadInput(f"'coef' has shape {model.coef.shape}, expected ({n}, 4)", source=where)
        load_band(model, arrays, (n, 4, 4), where)


class Identity(Kind):
    name = "none"
    calibrates = False

    def input_names(self, model) -> list[str]:
        return [f"a_raw_{a}" for a in model.axes]

    def predict(self, model, X: np.ndarray) -> np.ndarray:
        return X


class Plugin(_Features):
    """A plugin trainer's map (:mod:`accelcal.calib.plugin`): the plugin's ``predict(params, X)`` on its
    inputs (the three raw axes or the call's features, physical units) plus ``info["plugin"]["shift"]``,
    the constant the per-drive offsets move. Its band is the residual scatter alone: accelcal knows no
    covariance of a plugin's parameters (``unc_cov`` is empty; their error is left out of the per-drive
    offsets' variance too). The file names the plugin by its target; loading imports it only when it is
    a known plugin (:meth:`accelcal.calib.registry.Registry.by_target`)."""

    name = "plugin"

    def predict(self, model, X: np.ndarray) -> np.ndarray:
        obj, entry = plugin_object(model)
        y = call(entry, "predict", obj.predict, model.params.copy(), np.array(X, dtype=np.float64))
        y = checked_output(y, len(X), len(model.axes), entry)
        return y + np.asarray(model.info["plugin"]["shift"], dtype=np.float64)

    def shift_output(self, model, delta: np.ndarray) -> None:
        plug = dict(model.info["plugin"])
        plug["shift"] = [float(a + b) for a, b in zip(plug["shift"], delta)]
        model.info = {**model.info, "plugin": plug}

    def std(self, model, X: np.ndarray) -> np.ndarray:
        return np.broadcast_to(np.asarray(model.unc_sigma, dtype=np.float64), (len(X), len(model.axes))).copy()

    def band_regressors(self, model, drive, part) -> np.ndarray:
        return model.inputs(drive)[part.rows]

    def fit_band(self, model, ctx, sigma: np.ndarray, within: np.ndarray) -> int:
        model.unc_sigma = np.asarray(sigma, dtype=np.float64)
        model.unc_cov = np.zeros((len(model.axes), 0))
        return 0

    def offset_map_var(self, model, X, lab, sigma, raw3=None) -> np.ndarray:
        return np.zeros((int(lab.max()) + 1, len(model.axes)))

    def check_loaded(self, model, arrays: dict, where: str) -> None:
        plug = model.info.get("plugin")
        n = len(model.axes)
        if not (isinstance(plug, dict) and isinstance(plug.get("target"), str) and isinstance(plug.get("shift"), list)
                and len(plug["shift"]) == n and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                    and np.isfinite(v) for v in plug["shift"])):
            raise BadInput(f"'info.plugin' is {plug!r}, expected {{target: 'module:attr', shift: [{n} numbers]}}",
                           source=where)
        if model.params.ndim != 1 or not model.params.size or not np.isfinite(model.params).all():
            raise BadInput(f"'params' has shape {model.params.shape} or non-finite values", source=where)
        obj, entry = plugin_object(model, where)
        check = getattr(obj, "check", None)
        if callable(check):
            call(entry, "check", check, model.params.copy(), model.spec.n_inputs, n)
        load_band(model, arrays, (n, 0), where)


def plugin_object(model, where: str | None = None):
    """(the plugin object, its registry entry) of a ``plugin`` model; BadInput naming the file when its
    target is not a known plugin (a file never makes accelcal import a module of its own choosing)."""
    target = model.info["plugin"]["target"]
    entry = TRAINERS.by_target(target)
    if entry is None:
        raise BadInput(f"the model was made by plugin trainer {model.trainer!r} ({target}), which is not a known "
                       f"plugin here: install its package (entry point group 'accelcal.trainers') or set "
                       f"{ENV}={target}", source=where or "model")
    if entry.name != model.trainer:
        raise BadInput(f"the model was made by plugin trainer {model.trainer!r}, but {target} is now "
                       f"{entry.describe()}", source=where or "model")
    return entry.load_object(), entry


#: name (a model's ``kind``, its file's ``meta["kind"]``) -> Kind, in the order of the file format's list
KINDS: dict[str, Kind] = {k.name: k for k in (Network(), Linear(), Identity(), Plugin())}


def kind_of(name: str) -> Kind:
    """The Kind called ``name``; KeyError naming the known ones."""
    try:
        return KINDS[name]
    except KeyError:
        raise KeyError(f"unknown model kind {name!r} (known: {', '.join(KINDS)})") from None


def load_band(model, arrays: dict, cov_shape: tuple, where: str) -> None:
    """Both band arrays (``unc_cov``, ``unc_sigma``) or neither; shapes and values checked."""
    have = [k for k in ("unc_cov", "unc_sigma") if k in arrays]
    if not have:
        return
    if len(have) == 1:
        raise BadInput(f"model file has {have[0]!r} without its partner", source=where)
    model.unc_cov = array(arrays, "unc_cov", cov_shape, where)
    model.unc_sigma = array(arrays, "unc_sigma", (len(model.axes),), where)
    if (model.unc_sigma < 0).any():
        raise BadInput("'unc_sigma' has a negative standard deviation", source=where)


def array(arrays: dict, name: str, shape: tuple, where: str) -> np.ndarray:
    """``arrays[name]`` as float64 of ``shape`` with finite values (BadInput otherwise)."""
    a = np.asarray(arrays[name])
    if a.shape != tuple(shape) or not np.issubdtype(a.dtype, np.floating) or not np.isfinite(a).all():
        raise BadInput(f"{name!r} has shape {a.shape} (expected {tuple(shape)}) or non-finite values", source=where)
    return a.astype(np.float64)
