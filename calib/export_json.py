"""A calibration other tools can read: a model as one JSON document (``accelcal export MODEL --format json``).

Everything :meth:`accelcal.calib.model.CalibrationModel.predict` does, written out so that a few lines
of numpy (README "Exporting a calibration"; ``tests/test_export_json.py`` does it importing numpy
alone) reproduce ``accelcal apply``'s ``a_cal_<axis>`` to 1e-9 m/s^2:

* a map with a linear form (``linear``; a network without a hidden layer on the three current raw
  samples, which is what ``fir`` is with the default features; a plugin with ``affine``):
  ``a_cal = M (a_raw - b)``, i.e. ``C a_raw + d`` with ``M = C`` and ``b`` the minimum-norm solution of
  ``C b = -d`` (exact for three axes; with fewer the same map, b one of the offsets that give it).
  Its covariance where the model has one (``linear``: per output the OLS covariance of [C_j1, C_j2, C_j3, d_j],
  :func:`accelcal.calib.uncertainty.linear_cov`, and the residual sigma: ``a_cal_std_j = sqrt(sigma_j^2 +
  [a_raw, 1] Cov_j [a_raw, 1]^T)``); none of M, b themselves (b mixes the outputs, whose
  cross-covariance the per-output fits do not estimate).
* a network (``mlp``): its inputs (taps of the raw axes with their delays in samples, edge-padded; the
  temperature; the gyro's rates; the paper's white-noise input n(k) as numpy's generator draws it),
  the min-max normalization, every layer's W and b, the skip part, the envelope clamp and the linear
  continuation beyond the envelope, and the formula (:data:`NETWORK_FORWARD`).
* the offset-only axes of either: ``a_cal = a_raw - offset`` (less ``slope (temp - reference)`` where set).

The frame is the drive's: the columns ``a_raw_x/y/z`` as accelcal stores them (a simulated drive's
sensor frame; an imported real drive's forward-left-up, README "Importing a real drive").
"""
from __future__ import annotations

import numpy as np

from accelcal.core.errors import BadInput
from accelcal.core.vocab import AXES

from accelcal.calib.kinds import plugin_object
from accelcal.calib.plugin import call

FORMAT = "accelcal-calibration"
FORMAT_VERSION = 1

NETWORK_FORWARD = (
    "x: the inputs in the order of 'inputs' (row k of the drive; a delayed tap a_raw_<axis>(k-d) is the "
    "sample d rows earlier, the first sample repeated before row 0); z = 2 (x - x_lo) / (x_hi - x_lo) - 1; "
    "h_0 = clip(z, -1, 1) if clamp and there is a hidden layer, else z; h_l = tanh(W_l h_(l-1) + b_l) for "
    "every layer but the last; u = W_L h + b_L (+ S z with a skip part; z unclipped) (+ L (z - clip(z, -1, 1)) "
    "with an extension); a_cal = (u + 1) / 2 (y_hi - y_lo) + y_lo; then each offset-only axis is replaced "
    "by a_raw_<axis>(k) - offset (- slope (temp - reference) where given)")


def _affine_mb(C: np.ndarray, d: np.ndarray) -> dict:
    b = -np.linalg.pinv(C) @ d
    return {"formula": "a_cal = M (a_raw - b) = C a_raw + d", "inputs": [f"a_raw_{a}" for a in AXES],
            "M": C.tolist(), "b": b.tolist(), "C": C.tolist(), "d": d.tolist(),
            "units": {"M": "1 (m/s^2 per m/s^2)", "b": "m/s^2", "C": "1", "d": "m/s^2"},
            "b_note": "b is the minimum-norm solution of C b = -d (pinv): unique with three calibrated axes, one "
                      "of the offsets giving the same map with fewer"}


def _with_offset_only(model, C: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """C, d with each offset-only axis as a_raw - offset (a map on the three raw axes only)."""
    C, d = C.copy(), d.copy()
    for a, off in (model.offset_only or {}).items():
        k = model.axes.index(a)
        C[k] = 0.0
        C[k, AXES.index(a)] = 1.0
        d[k] = -off
    return C, d


def _inputs(spec) -> list[dict]:
    out = []
    if spec.noise:
        out.append({"name": "n(k)", "kind": "noise", "seed": int(spec.noise_seed),
                    "how": "numpy.random.default_rng(numpy.random.SeedSequence(seed)).standard_normal(rows), over "
                           "all the rows of the drive from row 0 (the paper's white-noise input)"})
    for a in AXES:
        for k in spec.taps.get(a, ()):
            out.append({"name": f"a_raw_{a}(k-{k})" if k else f"a_raw_{a}(k)", "kind": "tap", "column": f"a_raw_{a}",
                        "delay": int(k), "unit": "m/s^2"})
    if spec.temperature:
        out.append({"name": "temp", "kind": "column", "column": "temp", "unit": "degC"})
    if spec.gyro:
        out += [{"name": f"w_{a}", "kind": "column", "column": f"w_raw_{a}", "unit": "rad/s"} for a in AXES]
    return out


def _is_current_raw(spec) -> bool:
    return [c for c in spec.columns] == [f"a_raw_{a}(k)" for a in AXES]


def _layers(model):
    sizes, p, k, out = model.sizes, np.asarray(model.params), 0, []
    for i, o in zip(sizes[:-1], sizes[1:]):
        W = p[k:k + o * i].reshape(o, i)
        k += o * i
        out.append({"W": W.tolist(), "b": p[k:k + o].tolist()})
        k += o
    S = p[k:k + sizes[-1] * sizes[0]].reshape(sizes[-1], sizes[0]) if model.skip else None
    return out, S


def _network_affine(model) -> tuple[np.ndarray, np.ndarray] | None:
    """C, d of a network without a hidden layer on the three current raw samples (the default ``fir``)."""
    if len(model.sizes) != 2 or not _is_current_raw(model.spec) or model.extension is not None:
        return None
    layers, S = _layers(model)
    W = np.asarray(layers[0]["W"]) + (S if S is not None else 0.0)
    b = np.asarray(layers[0]["b"])
    sx = 2.0 / (model.x_norm.hi - model.x_norm.lo)
    sy = 0.5 * (model.y_norm.hi - model.y_norm.lo)
    # u = W (sx (x - lo) - 1) + b;  y = (u + 1) sy + y_lo
    C = sy[:, None] * W * sx[None, :]
    d = sy * (b - W @ (sx * model.x_norm.lo + 1.0) + 1.0) + model.y_norm.lo
    return C, d


def to_json(model) -> dict:
    """The JSON document of ``model`` (module docstring); BadInput naming the model's kind or plugin for
    a map the document cannot express."""
    kind = model.kind
    doc = {"format": FORMAT, "format_version": FORMAT_VERSION, "software_version": model.version,
           "trainer": model.trainer, "kind": kind, "axes": list(model.axes),
           "outputs": [f"a_cal_{a}" for a in model.axes], "reference": model.reference,
           "sample_rate_hz": model.sample_rate_hz,
           "units": {"a_raw": "m/s^2", "a_cal": "m/s^2", "temp": "degC", "w_raw": "rad/s"},
           "convention": {
               "frame": "the drive's a_raw_x/y/z columns as accelcal stores them: the sensor's own axes for a "
                        "simulated drive, forward-left-up (FLU) for an imported real drive; a_cal is in the same "
                        "frame, axis by axis",
               "inputs": "one row per sample of the drive, in time order; specific force (reads about +g on the "
                         "up axis at rest)",
               "online": "without `accelcal apply --online` (a causal offset estimate is a run-time filter, not "
                         "part of the calibration)"},
           "linear": None, "network": None, "covariance": None,
           "offset_only": {a: {"offset": v, **({"temp_slope": model.offset_temp[a][0],
                                                "temp_reference": model.offset_temp[a][1]}
                                               if (model.offset_temp or {}).get(a) else {})}
                           for a, v in (model.offset_only or {}).items()} or None}
    sigma = None if model.unc_sigma is None else np.asarray(model.unc_sigma, dtype=np.float64)
    part = _PARTS.get(kind)
    if part is None:
        raise BadInput(f"a model of kind {kind!r} has no JSON form", field="--format")
    part(model, doc, sigma)
    return doc


def _doc_none(model, doc: dict, sigma) -> None:
    """The ``none`` kind's part of the document (:func:`to_json`)."""
    doc["linear"] = _affine_mb(np.eye(3)[[AXES.index(a) for a in model.axes]], np.zeros(len(model.axes)))
    doc["covariance"] = {"value": None, "reason": "nothing is fitted (the raw output)"}


def _doc_linear(model, doc: dict, sigma) -> None:
    """The ``linear`` kind's part of the document (:func:`to_json`)."""
    C, d = _with_offset_only(model, model.coef[:, :3], model.coef[:, 3])
    doc["linear"] = _affine_mb(C, d)
    if model.unc_cov is None:
        doc["covariance"] = {"value": None, "reason": "the model was fitted without its band"}
    else:
        doc["covariance"] = {
            "of": "[C_j1, C_j2, C_j3, d_j] per output j, in the order of 'axes'", "unit": "(1 or m/s^2)^2",
            "per_output": np.asarray(model.unc_cov).tolist(), "residual_sigma": sigma.tolist(),
            "sigma_unit": "m/s^2",
            "predictive_std": "a_cal_std_j = sqrt(sigma_j^2 + [a_raw, 1] Cov_j [a_raw, 1]^T) (offset-only "
                              "axes: none, their scale error is unknown)",
            "how": "OLS sigma_j^2 (A^T A)^+ on A = [a_raw, 1] of the training rows less their power-up's mean "
                   "(Seber & Wild 1989, sec. 2.1.3); sigma_j the residual scatter on the validation blocks "
                   "plus the between-drive offset spread (accelcal.calib.uncertainty)",
            "not_given": "the covariance of M and b: b mixes the outputs, whose cross-covariance the "
                         "per-output fits do not estimate"}


def _doc_mlp(model, doc: dict, sigma) -> None:
    """The ``mlp`` kind's part of the document (:func:`to_json`)."""
    layers, S = _layers(model)
    spec = model.spec
    doc["network"] = {
        "inputs": _inputs(spec), "x_lo": model.x_norm.lo.tolist(), "x_hi": model.x_norm.hi.tolist(),
        "y_lo": model.y_norm.lo.tolist(), "y_hi": model.y_norm.hi.tolist(), "layers": layers,
        "activation": "tanh (hidden layers), identity (output)", "skip": None if S is None else S.tolist(),
        "clamp": bool(model.clamp and len(model.sizes) > 2),
        "extension": None if model.extension is None else np.asarray(model.extension).tolist(),
        "forward": NETWORK_FORWARD, "sizes": list(model.sizes)}
    aff = _network_affine(model)
    if aff is not None:
        doc["linear"] = _affine_mb(*_with_offset_only(model, *aff))
    if model.unc_cov is None:
        doc["covariance"] = {"value": None, "reason": "the model was fitted without its band"}
    else:
        scale = 0.5 * (model.y_norm.hi - model.y_norm.lo)
        doc["covariance"] = {
            "of": "the network's parameter vector: every layer's W (row-major) then b, then S", "unit":
            "normalized (inputs and outputs in [-1, 1])", "params": np.asarray(model.unc_cov).tolist(),
            "residual_sigma": (sigma * scale).tolist(), "sigma_unit": "m/s^2",
            "predictive_std": "a_cal_std_j = (y_hi_j - y_lo_j) / 2 sqrt((sigma_j / ((y_hi_j - y_lo_j) / 2))^2 "
                              "+ g_j^T Cov g_j), g_j = d u_j / d params at z (the skip weights free)",
            "how": "the delta method, Cov = (J^T W J)^+ over the training rows (MacKay 1992 eq. 27; Seber & "
                   "Wild 1989 eq. 5.3), pseudo-inverse cut at 1e-10 of the largest eigenvalue "
                   "(accelcal.calib.uncertainty)"}


def _doc_plugin(model, doc: dict, sigma) -> None:
    """The ``plugin`` kind's part of the document (:func:`to_json`)."""
    obj, entry = plugin_object(model)
    affine = getattr(obj, "affine", None)
    if not callable(affine) or model.spec.columns != [f"a_raw_{a}(k)" for a in AXES]:
        raise BadInput(f"{entry.describe()} has no linear form (an 'affine(params)' method on the three raw "
                       "axes) and the JSON cannot express its own code", field="--format")
    C, d = call(entry, "affine", affine, model.params.copy())
    C = np.asarray(C, dtype=np.float64)
    d = np.asarray(d, dtype=np.float64) + np.asarray(model.info["plugin"]["shift"], dtype=np.float64)
    if C.shape != (len(model.axes), 3) or d.shape != (len(model.axes),) or not np.isfinite(C).all() \
            or not np.isfinite(d).all():
        raise BadInput(f"{entry.describe()}: affine returned C {C.shape}, d {d.shape} (expected "
                       f"({len(model.axes)}, 3), ({len(model.axes)},), finite)", field="--trainer")
    doc["linear"] = _affine_mb(*_with_offset_only(model, C, d))
    doc["plugin"] = {"target": entry.target, "title": getattr(obj, "title", None)}
    doc["covariance"] = {"value": None, "residual_sigma": None if sigma is None else sigma.tolist(),
                         "reason": "accelcal knows no covariance of a plugin's parameters: its band is the "
                                   "residual scatter alone, a_cal_std_j = residual_sigma_j"}


#: each kind's part of the document, by the name accelcal.calib.kinds gives it
_PARTS = {"none": _doc_none, "linear": _doc_linear, "mlp": _doc_mlp, "plugin": _doc_plugin}
