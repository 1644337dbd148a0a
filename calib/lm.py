"""Levenberg-Marquardt training of the feed-forward network (paper sec. 3, eq. 13).

Each epoch forms the Gauss-Newton matrix A = J^T J and gradient g = J^T r once
(in chunks, :meth:`accelcal.calib.lsq.Problem.normal_equations`), then tries damped steps

    (A + mu D) h = -g                                   (paper eq. 13, Levenberg 1944)

until one lowers the sum of squares. ``D = I`` is Levenberg's damping (MATLAB
``trainlm``); ``damping="marquardt"`` uses D = diag(A) with Moré's running
maximum (Marquardt 1963; Moré 1978), which makes the step invariant to the
scaling of the parameters.

Damping updates:

* ``update="trainlm"`` (default): mu *= mu_dec after an accepted step, mu *=
  mu_inc after a rejected one; stop when mu > mu_max (Hagan & Menhaj 1994,
  MATLAB ``trainlm`` defaults mu=1e-3, mu_dec=0.1, mu_inc=10, mu_max=1e10).
* ``update="nielsen"``: gain ratio rho = (F(p) - F(p+h)) / (L(0) - L(h)) with
  L(0) - L(h) = 1/2 h^T (mu D h - g); accept when rho > 0 and set
  mu *= max(1/3, 1 - (2 rho - 1)^3), nu = 2, else mu *= nu, nu *= 2
  (Nielsen 1999; Madsen, Nielsen & Tingleff 2004, eq. 3.16). Initial mu is
  tau * max(diag(A)) with tau = ``mu`` for D = I, and tau itself for D = diag(A).

Bayesian regularization (``regularization="bayes"``, MATLAB ``trainbr``; MacKay
1992, Foresee & Hagan 1997): minimize F = beta E_D + alpha E_W with E_D = the sum
of squared errors and E_W = ||p - p_ref||^2 (``p_ref`` = 0 in trainbr; the registered
trainer passes :func:`prior_weights`: with skip connections, the linear calibration).
The LM step uses H = beta J^T J + alpha I and gradient beta J^T r + alpha (p - p_ref);
after each accepted step the effective number of parameters
gamma = P - alpha tr(H^-1) gives alpha = gamma / (2 E_W), beta = (m - gamma) / (2 E_D)
(Foresee & Hagan 1997, eqs. 9-10). Steps are accepted when F decreases; the record
keeps ``loss`` = E_D / m and adds ``alpha``, ``beta``, ``gamma``.

Stopping (trainlm): ``goal`` on the training MSE, ``epochs``, ``min_grad`` on
||grad MSE|| = 2 ||g|| / m, ``mu_max``, ``max_fail`` consecutive validation
failures (best-validation weights are restored), plus an optional ``ftol`` on the
relative decrease of the SSE of an accepted step (off by default, as in trainlm).

The options and their defaults are :class:`accelcal.calib.lm_options.LMOptions` (imported here:
``from accelcal.calib.lm import LMOptions`` works), a module without torch for the CLI's help.
"""
from __future__ import annotations

import math

import torch

from accelcal.calib.lm_options import LMOptions
from accelcal.calib.lsq import Clock, EarlyStopping, Problem, TrainResult, epoch_stop, record_row, solve_spd, stop_test
from accelcal.calib.model import CalibrationModel
from accelcal.calib.network import MLP
from accelcal.calib.trainer import FitContext, Trainer


def _bayes_update(A: torch.Tensor, sse: float, ew: float, alpha: float, beta: float, m: int):
    """MacKay's re-estimation of (alpha, beta) (Foresee & Hagan 1997, eqs. 9-10)."""
    P = A.shape[0]
    H = beta * A
    H.diagonal().add_(alpha)
    L, info = torch.linalg.cholesky_ex(H)
    tr = float(torch.cholesky_inverse(L).diagonal().sum()) if int(info) == 0 else \
        float(torch.linalg.pinv(H, hermitian=True).diagonal().sum())
    gamma = min(max(P - alpha * tr, 1e-6), P)
    alpha = gamma / (2.0 * max(ew, 1e-300))
    beta = max(m - gamma, 1e-6) / (2.0 * max(sse, 1e-300))
    return alpha, beta, gamma


def train_lm(problem: Problem, p0: torch.Tensor, options: LMOptions = LMOptions(),
             val: Problem | None = None, p_ref: torch.Tensor | None = None) -> TrainResult:
    """Train by Levenberg-Marquardt from initial parameters ``p0`` (not modified).

    ``p_ref``: the prior mean of the weights for ``regularization="bayes"`` (default 0).
    """
    o = options
    clock = Clock()
    p = p0.detach().to(problem.X).clone()
    m = problem.m
    bayes = o.regularization == "bayes"
    ref = torch.zeros_like(p) if p_ref is None else p_ref.detach().to(p).clone()
    A0, g0, sse = problem.normal_equations(p)
    alpha, beta, gamma = 0.0, 1.0, float(p.numel())
    if bayes:
        # trainbr's start: gamma = P, then the first re-estimation
        ew = float(((p - ref) ** 2).sum())
        alpha = gamma / (2.0 * max(ew, 1e-300)) if ew > 0 else 1.0
        beta = max(m - gamma, 1e-6) / (2.0 * max(sse, 1e-300))

    def objective(A0, g0, sse, p):
        """(H, gradient, F) of the (regularized) objective at p."""
        if not bayes:
            return A0, g0, sse
        w = p - ref
        A = beta * A0
        A.diagonal().add_(alpha)
        return A, beta * g0 + alpha * w, beta * sse + alpha * float(w @ w)

    A, g, F = objective(A0, g0, sse, p)
    diag_max = torch.diagonal(A).clone()
    nu = 2.0
    if o.update == "nielsen" and o.damping == "identity":
        mu = o.mu * float(diag_max.max())   # tau * max A_ii (Madsen et al. 2004, eq. 3.14)
    else:
        mu = o.mu   # trainlm's mu, or tau when D = diag(A) already carries the scale
    stopper = EarlyStopping(o.max_fail, val is not None)
    val_loss = val.mse(p) if val is not None else None
    stopper.update(0, p, sse / m, val_loss)
    grad_norm = 2.0 * float(torch.linalg.norm(g)) / m
    record = [record_row(0, sse / m, val_loss, mu, grad_norm, clock(), None, 0)]
    stop = None
    fallbacks = 0
    epoch = 0
    while stop is None:
        stop = stop_test(sse / m, epoch, grad_norm, o)
        if stop is not None:
            break
        epoch += 1
        if o.damping == "marquardt":
            diag_max = torch.maximum(diag_max, torch.diagonal(A))
            D = diag_max.clamp_min(1e-12 * float(diag_max.max()) + 1e-300)
        else:
            D = 1.0    # identity damping: a scalar on the diagonal
        neg_g = -g
        tries = 0
        accepted = False
        new_sse = sse
        while mu <= o.mu_max:
            tries += 1
            h, how = solve_spd(A, neg_g, mu * D)
            fallbacks += how != "cholesky"
            p_new = p + h
            # solve_spd's Cholesky answer is finite; its pinv fallback need not be
            new_sse = problem.sse(p_new) if how == "cholesky" or bool(torch.isfinite(h).all()) else math.inf
            new_F = new_sse
            if bayes and math.isfinite(new_sse):
                w = p_new - ref
                new_F = beta * new_sse + alpha * float(w @ w)
            if o.update == "nielsen":
                pred = 0.5 * float(h @ (mu * D * h - g))
                rho = (0.5 * (F - new_F)) / pred if pred > 0 else -1.0
                if rho > 0 and math.isfinite(new_F):
                    mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                    nu = 2.0
                    accepted = True
                    break
                mu *= nu
                nu *= 2.0
            else:
                if new_F < F:
                    mu *= o.mu_dec
                    accepted = True
                    break
                mu *= o.mu_inc
        if not accepted:
            record.append(record_row(epoch, sse / m, val_loss, mu, grad_norm, clock(), False, tries))
            stop = "mu_max"
            break
        rel = (F - new_F) / max(F, 1e-300)
        p = p_new
        A0, g0, sse = problem.normal_equations(p)
        extra = {}
        if bayes:
            alpha, beta, gamma = _bayes_update(A0, sse, float(((p - ref) ** 2).sum()), alpha, beta, m)
            extra = {"alpha": alpha, "beta": beta, "gamma": gamma}
        A, g, F = objective(A0, g0, sse, p)
        grad_norm = 2.0 * float(torch.linalg.norm(g)) / m
        val_loss = val.mse(p) if val is not None else None
        record.append(record_row(epoch, sse / m, val_loss, mu, grad_norm, clock(), True, tries, **extra))
        stop = epoch_stop(stopper, epoch, p, sse / m, val_loss, o.ftol, rel)
    best = stopper.best_params if stopper.best_params is not None else p
    return TrainResult(best, record, stop, epoch, stopper.best_iteration,
                       {"options": o.to_dict(), "solve_fallbacks": fallbacks, "final_sse": sse,
                        "alpha": alpha if bayes else None, "beta": beta if bayes else None,
                        "gamma": gamma if bayes else None})


def prior_weights(net: MLP, p0: torch.Tensor) -> torch.Tensor:
    """Prior mean of the weights for Bayesian-regularized LM.

    Without skip connections: 0 (MATLAB ``trainbr``). With them: the linear part of ``p0``
    (output bias and skip weights, the least-squares linear calibration of
    :func:`accelcal.calib.network.init_output_lsq`) and 0 for every hidden-layer and hidden-to-output
    weight, so the regularizer pulls the network toward the classical calibration and the
    hidden units are only switched on as far as the evidence supports them.
    """
    ref = torch.zeros_like(p0)
    if net.skip:
        kb = net.n_layer_params - net.n_out      # output bias b_L, then the skip weights S
        ref[kb:] = p0[kb:]
    return ref


def fit(ctx: FitContext, options: LMOptions) -> CalibrationModel:
    p_ref = prior_weights(ctx.net, ctx.p0) if options.regularization == "bayes" else None
    return ctx.network_model(train_lm(ctx.train, ctx.p0, options, val=ctx.val, p_ref=p_ref))


TRAINER = Trainer("lm", "Levenberg-Marquardt (LM)", fit, LMOptions, shared_network=True)
