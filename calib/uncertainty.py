"""Uncertainty of the calibrated output: a per-sample standard deviation for every model.

A calibration y(x; p) fitted by least squares has, to first order in the parameter error
(the delta method; Seber & Wild, Nonlinear Regression, 1989, sec. 5.1 (eq. 5.3) and
sec. 2.1.3 for the linear case; MacKay 1992, "A practical Bayesian framework for
backpropagation networks", eq. 27 for the network's error bars), the predictive variance

    var y_j(x) = sigma_j^2 + g_j(x)^T Cov(p) g_j(x),      Cov(p) = (J^T W J)^+,

with J the Jacobian of the outputs over the training rows, W = diag(1 / sigma_j^2) per
output, and g_j(x) = d y_j / d p at x. Here:

* ``sigma_j`` is the residual scatter measured on the VALIDATION rows (the chronological block
  after each training block, which the weights were not fitted to), not the training residuals,
  which overfitting makes optimistic. With validation blocks from K >= 2 drives (power cycles)
  it is the within-drive scatter plus the mean square of the leave-one-drive-out offsets
  (:func:`residual_sigma`, :func:`held_out_offsets`): a new drive brings a new turn-on bias,
  which the validation rows of a training drive (same power cycle as its training rows) do not
  show, and a fit that has seen a drive absorbs part of its offset (measured: consumer unit 7,
  highway + slalom + brake, z: in-sample validation offsets 0.0035-0.0054 m/s^2, held-out
  0.0042-0.0137). With one training drive that spread cannot be estimated
  (``info["between_drives"]`` is None) and the band covers that drive's own offsets only.
* networks (``mlp`` models: lm, gn, gd, adam and ``fir``, a network without a hidden layer): J
  is the exact Jacobian of :class:`accelcal.calib.network.MLP`, taken with the skip weights free
  (a residual network's fixed linear part is a least-squares estimate too). For ``fir`` the
  formula is exactly the OLS prediction variance sigma^2 (1 + x~^T (X~^T X~)^-1 x~) (x~ = [x, 1]).
  The pseudo-inverse drops eigenvalues below :data:`RCOND` times the largest (a network's J^T J
  is rank deficient: tanh units trade places, a fixed skip's columns are collinear with units in
  their linear range); everything is in normalized units and scaled by the output normalization.
* ``linear`` (bias + scale + misalignment on the three raw axes): the OLS formula on [a_raw, 1],
  physical units.

What it covers: the noise-level scatter of the residuals as seen on the validation blocks (noise,
quantization, unmodelled errors of the size seen there), the between-drive spread of the offset
when K >= 2, and the parameter uncertainty of the fit. What it does not: a turn-on bias or drift
larger than any the training drives showed (one training drive: none at all), inputs outside the
training envelope (:mod:`accelcal.calib.envelope`; beyond it the extension's slope is taken as
exact), errors correlated in time (the residuals are treated as independent, which understates
the parameter part, not the sigma part), and a different sensor unit.
"""
from __future__ import annotations

import numpy as np
import torch

from accelcal.calib import drive_offsets
from accelcal.calib.network import MLP

#: Relative eigenvalue cut-off of the pseudo-inverse (module docstring).
RCOND = 1e-10
CHUNK = 4096


def residual_sigma(parts, held_out=None, between_prior=None) -> tuple[np.ndarray, dict]:
    """Per-output residual std for a NEW drive (module docstring) and its components.

    ``parts``: the model's validation residuals, one (n_d, n_out) array per training drive.
    ``held_out``: (K, n_out) mean residuals of leave-one-drive-out least-squares fits on the
    validation block of the drive left out (:func:`held_out_offsets`), or None. The variance is
    the within-drive scatter about each drive's mean plus the mean square of ``held_out``
    (what a drive the fit has not seen is off by); without it (one training drive) the mean
    square of the model's own per-drive means, which the fit has partly absorbed.
    ``between_prior``: (n_out,) variance of a new drive's offset known beforehand (the datasheet's
    turn-on repeatability, ``calibrate(turn_on_sigma=)``); it replaces the held-out estimate."""
    parts = [np.asarray(r, dtype=np.float64) for r in parts if len(r)]
    if not parts:
        raise ValueError("no residuals to estimate a scatter from")
    means = np.stack([r.mean(axis=0) for r in parts])              # (K, n_out)
    n = sum(len(r) for r in parts)
    within = sum(((r - m) ** 2).sum(axis=0) for r, m in zip(parts, means)) / n
    own = (means ** 2).mean(axis=0)
    # the mean, not a median: a held-out drive whose manoeuvres the others do not span (a slalom's
    # lateral range after highway + brake: 0.047 m/s^2 on y where the turn-on spread is 0.004)
    # is large, but new drives are off by that too (tried: the median made the band cover 0.43-0.75
    # of a new highway drive's x and y, consumer unit 9, against 0.72-1.00 with the mean)
    between = None if held_out is None or len(held_out) < 2 else (np.asarray(held_out) ** 2).mean(axis=0)
    estimated = between
    if between_prior is not None:
        # the datasheet's turn-on repeatability, sigma_to^2 (1 + 1/K) (calibrate's ``turn_on_sigma``):
        # a known variance beats one estimated from K = 3 drives (chi-square with ~3 degrees of
        # freedom: measured per-axis estimates 0.0067-0.028 m/s^2 where the prior gives 0.011)
        between = np.asarray(between_prior, dtype=np.float64)
    var = within + (own if between is None else between)
    info = {"n_drives": len(parts), "n_rows": int(n), "within_std": np.sqrt(within).tolist(),
            "own_offset_rms": np.sqrt(own).tolist(),
            "between_drives": None if between is None else np.sqrt(between).tolist(),
            "between_from": None if between is None else ("datasheet turn-on" if between_prior is not None
                                                          else "held-out drives"),
            "between_estimated": None if estimated is None else np.sqrt(estimated).tolist()}
    return np.sqrt(var), info


def held_out_offsets(train, val) -> np.ndarray | None:
    """Leave-one-drive-out offsets: for each drive d with a validation block, the affine least-squares
    fit of the targets on the regressors of the OTHER drives' training rows, and its mean residual
    on d's validation block. ``train`` / ``val``: per drive (A (n, q), T (n, n_out)). None with fewer
    than two drives. A new power cycle's turn-on bias is what this sees and the model's own
    validation residuals do not: a fit that has seen a drive absorbs part of its offset."""
    k = len(train)
    if k < 2:
        return None
    out = []
    for d in range(k):
        Av, Tv = val[d]
        if not len(Av):
            continue
        A = np.concatenate([train[i][0] for i in range(k) if i != d])
        T = np.concatenate([train[i][1] for i in range(k) if i != d])
        A1 = np.concatenate([A, np.ones((len(A), 1))], axis=1)
        coef, *_ = np.linalg.lstsq(A1, T, rcond=None)
        out.append((Tv - np.concatenate([Av, np.ones((len(Av), 1))], axis=1) @ coef).mean(axis=0))
    return np.stack(out) if len(out) >= 2 else None


#: the smallest residual std (normalized units) a band weights by: 1e-12 of the [-1, 1] target range
SIGMA_FLOOR = 1e-12


def _jacobians(net: MLP, p: np.ndarray, Z: np.ndarray):
    """Per chunk of rows of ``Z``: d y / d p as (P, c, n_out)."""
    pt = torch.as_tensor(p, dtype=torch.float64)
    for s in range(0, len(Z), CHUNK):
        x = torch.as_tensor(Z[s:s + CHUNK], dtype=torch.float64)
        _, JT = net.forward_jacobian_t(pt, x)
        yield JT.view(net.n_params, x.shape[0], net.n_out).numpy()


def free_net(sizes, skip: bool, clamp: bool) -> MLP:
    """The network with every parameter free (a fixed skip counts as estimated)."""
    return MLP(tuple(int(s) for s in sizes), skip=bool(skip), clamp=bool(clamp))


def network_cov(net: MLP, p: np.ndarray, Z: np.ndarray, sigma: np.ndarray,
                groups: np.ndarray | None = None) -> tuple[np.ndarray, int]:
    """Cov(p) = (J^T W J)^+ over the normalized training inputs ``Z``; and its rank. With per-drive
    offsets (``groups``, the rows' power-up labels) J is the projected M J of
    :mod:`accelcal.calib.drive_offsets` (eq. 2): the map's parameters given free offsets."""
    P = net.n_params
    A = np.zeros((P, P))
    # sigma is in normalized output units (targets in [-1, 1]): below SIGMA_FLOOR it is rounding (an ideal part
    # trained on the truth fits to ~1e-17), and weights of 1/1e-300 overflowed J^T W J to inf, then eigh failed
    # (tests/test_poison_matrix.py, benchmarks/defaults.py)
    w = 1.0 / np.maximum(np.asarray(sigma, dtype=np.float64), SIGMA_FLOOR)
    K = 0 if groups is None else int(groups.max()) + 1
    S = np.zeros((P, K, net.n_out))
    s = 0
    for G in _jacobians(net, p, Z):
        c = G.shape[1]
        for j in range(net.n_out):
            Gj = G[:, :, j] * w[j]
            A += Gj @ Gj.T
            if K:
                S[:, :, j] += _group_sums(Gj, groups[s:s + c], K)
        s += c
    if K:
        n_d = torch.as_tensor(np.bincount(groups, minlength=K).astype(np.float64))
        A = drive_offsets.project_sums(torch.as_tensor(A), None, None, torch.as_tensor(S), None, n_d)[0].numpy()
    return _pinv_spd(A)


def _group_sums(G: np.ndarray, lab: np.ndarray, K: int) -> np.ndarray:
    """(P, K): the columns of ``G`` (P, c) summed per label ``lab`` (c,) in 0..K-1, as one product with the
    rows' one-hot indicator (``np.add.at`` does the same sums one element at a time: 2.3 s of a 13 s demo)."""
    return G @ (lab[:, None] == np.arange(K)).astype(G.dtype)


def _pinv_spd(A: np.ndarray) -> tuple[np.ndarray, int]:
    lam, V = np.linalg.eigh(0.5 * (A + A.T))
    keep = lam > RCOND * max(float(lam.max()), 1e-300)
    inv = np.where(keep, 1.0 / np.where(keep, lam, 1.0), 0.0)
    return (V * inv) @ V.T, int(keep.sum())


def network_std(net: MLP, p: np.ndarray, Z: np.ndarray, cov: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """Predictive std (n, n_out) at normalized inputs ``Z``, normalized output units."""
    out = []
    for G in _jacobians(net, p, Z):
        v = np.stack([np.einsum("pc,pc->c", G[:, :, j], cov @ G[:, :, j]) for j in range(net.n_out)], axis=1)
        out.append(v)
    var = (np.concatenate(out, axis=0) if out else np.zeros((0, net.n_out))) + np.asarray(sigma) ** 2
    return np.sqrt(np.maximum(var, 0.0))


def design(raw3: np.ndarray) -> np.ndarray:
    """[a_raw_x, a_raw_y, a_raw_z, 1]: the linear calibration's regressors."""
    return np.concatenate([raw3, np.ones((raw3.shape[0], 1))], axis=1)


def linear_cov(raw3: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, int]:
    """Per output sigma_j^2 (A^T A)^+ (n_out, 4, 4) for the training regressors A (physical units)."""
    A = design(raw3)
    C, rank = _pinv_spd(A.T @ A)
    return np.stack([s * s * C for s in np.asarray(sigma, dtype=np.float64)]), rank


def linear_std(raw3: np.ndarray, cov: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    A = design(raw3)
    var = np.stack([np.einsum("np,pq,nq->n", A, cov[j], A) for j in range(len(sigma))], axis=1)
    return np.sqrt(np.maximum(var + np.asarray(sigma) ** 2, 0.0))


def offset_map_var(model, X: np.ndarray, lab: np.ndarray, sigma: np.ndarray, raw3=None) -> np.ndarray:
    """(K, n_out): the variance the map's parameter error gives the fitted per-drive offsets
    o_d = mean_d(t - y) - mean_e mean_e(t - y) (:mod:`accelcal.calib.drive_offsets`): to first order
    c_d^T Cov(p) c_d with c_d = mean_d dy/dp - mean_e mean_e dy/dp (the delta method, Seber & Wild
    eq. 5.3) and Cov(p) that of the fit with free offsets (the projected J). On an axis the drives
    barely excite, the scale and the offsets trade places (their regressors' drive means differ by
    the turn-on biases themselves): this is what says so. ``X``: the model's raw inputs of the training
    rows; ``sigma`` (n_out,) m/s^2: the residual std, inflated for correlation in time; ``raw3``: a
    callable giving the training rows' three raw axes, for a map on them (the model's kind,
    :mod:`accelcal.calib.kinds`, picks :func:`linear_offset_var` or :func:`network_offset_var`)."""
    var = model.map.offset_map_var(model, X, lab, sigma, raw3)
    for a in (model.offset_only or {}):     # a constant there: no map to be wrong
        var[:, model.axes.index(a)] = 0.0
    return np.maximum(var, 0.0)


def linear_offset_var(raw3: np.ndarray, lab: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """:func:`offset_map_var` of the linear calibration on the training rows' raw axes ``raw3``."""
    K = int(lab.max()) + 1
    cov, _ = linear_cov(drive_offsets.within(raw3, lab), sigma)          # (n_out, 4, 4)
    A = design(raw3)
    mean = np.stack([A[lab == d].mean(0) for d in range(K)])            # (K, 4)
    c = mean - mean.mean(0)
    return np.einsum("kp,jpq,kq->kj", c, cov, c)


def network_offset_var(model, X: np.ndarray, lab: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """:func:`offset_map_var` of a network model on its raw feature rows ``X``."""
    K = int(lab.max()) + 1
    n_d = np.bincount(lab, minlength=K).astype(np.float64)
    scale = 0.5 * (model.y_norm.hi - model.y_norm.lo)
    net = free_net(model.sizes, model.skip, model.clamp)
    Z = model.x_norm.forward(X)
    cov, _ = network_cov(net, model.params, Z, sigma / scale, lab)
    sums = np.zeros((net.n_params, K, net.n_out))
    s = 0
    for G in _jacobians(net, model.params, Z):
        for j in range(net.n_out):
            sums[:, :, j] += _group_sums(G[:, :, j], lab[s:s + G.shape[1]], K)
        s += G.shape[1]
    mean = sums / n_d[None, :, None]
    c = mean - mean.mean(1, keepdims=True)
    return np.einsum("pkj,pq,qkj->kj", c, cov, c) * scale[None, :] ** 2


def coverage(truth: np.ndarray, pred: np.ndarray, std: np.ndarray, k: float = 2.0) -> np.ndarray:
    """Per column: the fraction of rows with |truth - pred| <= k std."""
    std = np.asarray(std)
    inside = np.abs(np.asarray(truth) - np.asarray(pred)) <= k * std
    out = inside.mean(axis=0) if len(inside) else np.full(inside.shape[1], np.nan)
    out[np.isnan(std).any(axis=0)] = np.nan    # a column without a band (NaN std) has no coverage
    return out


def fit_model(model, ctx, train_parts, val_parts, train, between_prior=None) -> None:
    """``unc_sigma`` / ``unc_cov`` of a fitted ``model`` (:class:`accelcal.calib.model.CalibrationModel`)
    for :func:`accelcal.calib.api.calibrate`: the residual scatter on the validation blocks (per
    training drive; the training rows where there is no validation block, which makes it
    optimistic: ``info["uncertainty"]["from"]`` says so), parameter covariance from the training
    rows (``ctx``: the call's :class:`accelcal.calib.trainer.FitContext`). ``between_prior``: the
    variance of a new power-up's offset (:func:`residual_sigma`)."""
    parts = [p for p in val_parts if len(p.t)]
    source = "validation"
    if not parts:
        parts, source = [p for p in train_parts if len(p.t)], "training"
    resid = [p.T - model.predict_inputs(model.inputs(train[p.drive])[p.rows]) for p in parts]
    held = None
    if source == "validation":
        def regressors(p):
            return model.map.band_regressors(model, train[p.drive], p)
        held = held_out_offsets([(regressors(p), p.T) for p in train_parts],
                                [(regressors(p), p.T) for p in val_parts])
    sigma, info = residual_sigma(resid, held, between_prior=between_prior)
    # the parameter covariance sigma^2 (J^T W J)^+ takes the scatter of the fitted rows about their
    # drive's offset (Seber & Wild eq. 5.3: the noise of the data the fit saw); a new power-up's
    # offset adds to the prediction's variance, not to the fit's noise: folded into the parameter
    # part it was multiplied by an ill-conditioned J^T J (measured: highway consumer 3 -> 4, x,
    # band 0.13 m/s^2 mean sigma and coverage 1.00 for an error of 0.018)
    within = np.asarray(info["within_std"], dtype=np.float64)
    rank = model.map.fit_band(model, ctx, sigma, within)    # the kind's own formula (module docstring)
    model.info["uncertainty"] = {"from": source, "rank": rank, "sigma": sigma.tolist(), **info}
