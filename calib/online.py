"""The online protocol: a static map fitted on earlier power-ups, plus a causal estimate of the new
power-up's offset on the road (issue 26).

A drive is a power cycle. A map fitted on the training drives has removed their mean offset; the
test drive's own turn-on bias is new, a draw of 1-sigma ``sigma_to sqrt(1 + 1/K)`` about it (K
training power-ups; :func:`accelcal.calib.uncertainty.residual_sigma`), and no static map can know
it. A car estimates it on the road, causally, from what it has. :func:`correct` runs such an
estimator over the calibrated output of each test drive, row by row from the drive's start, and
subtracts the estimate:

* ``standstill`` -- zero-velocity updates at rest (:mod:`accelcal.calib.standstill`: z from
  |f| = g, x and y from the specific force of a level car at rest; between stops the estimate is
  held). Its prior is the map's: mean 0 on the calibrated axes (the map removed the training
  offsets) with the turn-on sigma above; the axes the map does not calibrate are the raw output,
  whose offset is unknown (:data:`RAW_PRIOR_SIGMA`), estimated too because |f| = g couples them.
* ``kalman`` -- an encoder-aided extended Kalman filter with bias, speed, grade and bank states
  (:mod:`accelcal.calib.bias_kalman`): the encoder's distance while driving, the gyro where the
  part has one, the road's grade and bank as random walks in distance. It knows what it cannot
  know: a constant x offset and a constant grade are one sum to the car's sensors, so on a steady
  climb its x estimate stays near the prior with the prior's sigma. The geometry it needs (encoder
  pulses per revolution and wheel radius, the sensor's lever arm, the encoder wheel's side) is what
  a user measures on the car; a simulated drive records it (``meta["encoder"]``, ``meta["vehicle"]``),
  a recording without it gets the defaults of :class:`accelcal.calib.bias_kalman.BiasKalmanConfig`.

The band then carries the estimator's own sigma in place of the between-power-up spread:
``var = var_static - sigma_between^2 + sigma_online^2`` per row (the static model's predictive
variance, :mod:`accelcal.calib.uncertainty`, less the offset spread it assumed).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from accelcal.core.errors import BadInput, did_you_mean
from accelcal.core.vocab import AXES

from accelcal.calib import bias_kalman, standstill
from accelcal.calib.signals import STANDARD_GRAVITY

#: the online estimators by name (``calibrate --online``); ``none`` is the offline protocol
METHODS = ("none", "standstill", "kalman")
#: 1-sigma prior of an uncalibrated raw axis's offset, m/s^2: 0.5 m/s^2 = 51 mg, above the zero-g
#: offset of every shipped preset (consumer 20 mg 3-sigma, sim/sensor/presets): wide, so the data decide
RAW_PRIOR_SIGMA = 0.5
#: the least per-sample noise handed to the standstill estimator, m/s^2 (1e-12: 0.1 pg, below every shipped
#: part's noise by orders): a model of a part without noise (the ``ideal`` preset trained on the truth) has a
#: validation scatter of 0 on an axis, which the estimator's weights cannot take (it refused it as bad input)
NOISE_FLOOR = 1e-12


def check_method(name: str) -> str:
    """An online method's name, or BadInput naming ``--online``."""
    if name not in METHODS:
        raise BadInput(f"online estimator {name!r}{did_you_mean(name, METHODS)} is not one of {', '.join(METHODS)}",
                       field="--online")
    return name


@dataclass(frozen=True)
class OnlineResult:
    """The corrected test outputs and what the estimator did."""

    pred: np.ndarray          # (n, n_out) calibrated output less the online offset estimate
    std: np.ndarray | None    # (n, n_out) predictive std with the estimator's sigma, or None
    bias: np.ndarray          # (n, n_out) the offset estimate per row
    sigma: np.ndarray         # (n, n_out) its 1-sigma
    info: dict


def per_axis(value, axes) -> np.ndarray:
    """The turn-on sigma: one non-negative finite number per calibrated axis from a number or a sequence."""
    v = np.atleast_1d(np.asarray(value, dtype=np.float64))
    if v.shape == (1,):
        v = np.repeat(v, len(axes))
    if v.shape != (len(axes),) or not np.isfinite(v).all() or (v < 0).any():
        raise BadInput(f"turn-on sigma {value!r} must be one number >= 0 or one per axis of {''.join(axes)!r}",
                       field="turn_on_sigma")
    return v


def correct_model(method: str, model, pred, std, spans, gravity: float, new_offset=None):
    """:func:`correct` for a fitted model (:class:`accelcal.calib.model.CalibrationModel`): the prior is
    the new power-up's offset spread (sigma_to sqrt(1 + 1/K) per axis: ``new_offset``, else the one
    its band assumed, stored with it), the noise its within-drive validation scatter; BadInput
    naming ``--online`` for a model without that state (one fitted without the turn-on prior, or
    without uncertainty)."""
    unc = model.info.get("uncertainty") or {}
    prior = new_offset if new_offset is not None else (unc.get("between_drives") if unc.get("between_from")
                                                       == "datasheet turn-on" else None)
    if prior is None or std is None:
        raise BadInput(f"model of trainer {model.trainer!r} carries no turn-on prior for the online estimator "
                       "(calibrate it with --turn-on-sigma and its uncertainty)", field="--online")
    return correct(method, pred, std, model.axes, spans, prior_sigma=prior, between_sigma=unc.get("between_drives"),
                   noise_sigma=unc.get("within_std"), gravity=gravity)


def kalman_config(drive, gravity: float) -> bias_kalman.BiasKalmanConfig:
    """The filter's geometry from what the drive's metadata says of the car (module docstring)."""
    rec = drive.record
    enc, veh = rec.encoder or {}, rec.vehicle or {}
    # no vertical pseudo-measurement: it takes the crests and dips of a hilly road for offset
    # (benchmarks/online.py, country-road consumer 0 -> 1, z: 0.0114 m/s^2 offline, 0.0603 with it)
    kw: dict = {"gravity_m_s2": float(gravity), "use_vertical": False}
    if "ppr" in enc and "radius" in enc:
        kw.update(encoder_ppr=int(enc["ppr"]), wheel_radius_m=float(enc["radius"]))
    if "lever_arm" in veh:
        kw["lever_arm_m"] = tuple(float(v) for v in veh["lever_arm"])
    if "rl_wheel_y" in (veh.get("params") or {}):
        kw["wheel_y_m"] = float(veh["params"]["rl_wheel_y"])
    return bias_kalman.BiasKalmanConfig(**kw)


def correct(method: str, pred: np.ndarray, std: np.ndarray | None, axes, spans, *, prior_sigma,
            between_sigma=None, noise_sigma=None, gravity: float = STANDARD_GRAVITY) -> OnlineResult:
    """Run ``method`` over each test part's calibrated output (module docstring).

    ``pred`` / ``std``: the static model's output and predictive std on the test rows, the
    ``spans`` ``[(drive, rows slice), ...]`` stacked in order (each estimated from its first row on). ``prior_sigma``: the
    new power-up's offset spread per calibrated axis (m/s^2, required: without the part's turn-on
    repeatability nothing says how far to trust the map's offset). ``between_sigma``: the spread the
    static band assumed (removed from it), ``noise_sigma``: the per-sample noise per calibrated axis
    (the model's within-drive validation scatter), ``gravity``: local g, m/s^2.
    """
    check_method(method)
    idx = [AXES.index(a) for a in axes]
    prior = np.full(3, RAW_PRIOR_SIGMA)
    prior[idx] = np.broadcast_to(np.asarray(prior_sigma, dtype=np.float64), (len(axes),))
    noise = None
    if noise_sigma is not None:
        # the uncalibrated axes get the calibrated ones' mean: one part, one noise level to first order
        nz = np.broadcast_to(np.asarray(noise_sigma, dtype=np.float64), (len(axes),))
        noise = np.full(3, float(np.mean(nz)))
        noise[idx] = nz
        noise = np.maximum(noise, NOISE_FLOOR)
    cfg = standstill.StandstillConfig(gravity=float(gravity))
    bias, sigma, used = [], [], []
    start = 0
    for i, (d, rows) in enumerate(spans):
        t = np.asarray(d["t"], dtype=np.float64)[rows]
        n = len(t)
        a3 = np.array(d.stack("a_raw")[rows], dtype=np.float64)
        a3[:, idx] = pred[start:start + n]
        counts = np.asarray(d["enc_counts"])[rows] if "enc_counts" in d else None
        w = d.stack("w_raw")[rows] if all(f"w_raw_{a}" in d for a in AXES) else None
        if method == "kalman":
            if counts is None:
                raise BadInput(f"the kalman estimator needs the wheel encoder's counts, and drive {i} has no "
                               "enc_counts column (try --online standstill)", field="--online")
            est = bias_kalman.estimate(t, a3, enc_counts=counts, w=w, prior_bias=0.0, prior_bias_sigma=prior,
                                       config=kalman_config(d, gravity))
            b_est, s_est = est.bias, est.bias_sigma
            used.append({"rows": n, "final_sigma": s_est[-1, idx].tolist() if n else None,
                         "final_grade": float(est.grade[-1]) if n else None,
                         "corr_bx_grade": float(est.corr_bx_grade[-1]) if n else None})
        else:
            est = standstill.estimate(a3, t, enc_counts=counts, w_raw=w, prior_mean=0.0, prior_sigma=prior,
                                      noise_sigma=noise, config=cfg)
            b_est, s_est = est.bias, est.sigma
            used.append({"rows": n, "standstill_rows": int(est.standstill.sum()),
                         "updates": int(est.updates[-1]) if n else 0,
                         "final_sigma": s_est[-1, idx].tolist() if n else None})
        bias.append(b_est[:, idx])
        sigma.append(s_est[:, idx])
        start += n
    b = np.concatenate(bias) if bias else np.zeros((0, len(axes)))
    s = np.concatenate(sigma) if sigma else np.zeros((0, len(axes)))
    out_std = None
    if std is not None:
        between = np.zeros(len(axes)) if between_sigma is None else np.asarray(between_sigma, dtype=np.float64)
        out_std = np.sqrt(np.maximum(std ** 2 - between ** 2, 0.0) + s ** 2)
    info = {"method": method, "prior_sigma": prior[idx].tolist(), "gravity": float(gravity), "drives": used}
    return OnlineResult(pred - b, out_std, b, s, info)


def rescore(report, test_drives, method: str, gravity: float = STANDARD_GRAVITY):
    """``report`` (a :class:`accelcal.calib.report.CalibrationReport` scored on whole separate
    ``test_drives``) under the online protocol ``method``, without retraining: every model with a
    band and the turn-on prior gets its test output corrected (:func:`correct_model`) and its rows
    rescored on the same rows against the same truth (floors, raw and excitation are the offline
    rows'; ``online`` says which protocol). Lets ``demo`` and ``paper`` put both protocols side by side."""
    check_method(method)
    te_truth = np.asarray(report.test["truth"])
    if sum(d.n for d in test_drives) != len(te_truth):
        raise ValueError("rescore needs the report of calibrate(..., test=test_drives): all their rows")
    spans = [(d, slice(None)) for d in test_drives]
    rows, preds, used = [], {}, None
    for name, model in report.models.items():
        mine = [dict(r) for r in report.rows if r["trainer"] == name]
        if method == "none" or not model.calibrates or model.unc_sigma is None:
            preds[name] = report.test["predictions"][name]
            rows += [{**r, "online": "none"} for r in mine]
            continue
        outs = [model.predict_with_std(d) for d in test_drives]
        pred = np.concatenate([o[0] for o in outs])
        std = np.concatenate([o[1] for o in outs])
        res = correct_model(method, model, pred, std, spans, gravity)
        preds[name], used = res.pred, res.info["drives"]
        err = te_truth - res.pred
        # an axis without a band (NaN std: an offset-only axis, calib/stages/unexcited.py) has no coverage,
        # as the offline rows say (accelcal.calib.uncertainty.coverage, not imported here: it pulls torch into
        # `accelcal demo --help`, which reads this module); |err| <= 2 NaN counted every row outside and
        # printed a coverage of 0.0 (issue 37)
        inside = np.abs(err) <= 2.0 * res.std
        cover = inside.mean(axis=0) if len(inside) else np.full(err.shape[1], np.nan)
        cover[np.isnan(res.std).any(axis=0)] = np.nan
        for k, r in enumerate(mine):
            rmse = float(np.sqrt(np.mean(err[:, k] ** 2)))
            raw = r["raw_rmse"]
            r.update(rmse=rmse, max_error=float(np.max(np.abs(err[:, k]))), online=method,
                     reduction_pct=None if not raw else 100.0 * (1.0 - rmse / raw),
                     sigma_mean=_finite(res.std[:, k].mean()), coverage_2sigma=_finite(cover[k]))
        rows += mine
    test = {**report.test, "predictions": preds}
    return type(report)(rows, report.models, report.axes, report.reference, report.feature_spec, test,
                        {**report.info, "online": method, "online_drives": used})


def _finite(v) -> float | None:
    """A row's number, None where it is undefined (NaN: no band on that axis), as the offline rows have it."""
    v = float(v)
    return v if np.isfinite(v) else None
