"""First-order baselines: full-batch gradient descent (paper eq. 10) and Adam.

Both minimize the training MSE of the normalized targets; the gradient is
computed by reverse-mode autodiff accumulated over sample chunks, so memory stays
bounded like the least-squares trainers. Full batch keeps every epoch
deterministic (no sampling), which is what makes reruns bit-identical.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import torch

from accelcal.calib.lsq import Clock, EarlyStopping, Problem, TrainResult, record_row, stop_test
from accelcal.calib.model import CalibrationModel
from accelcal.calib.trainer import FitContext, Trainer


@dataclass(frozen=True)
class GDOptions:
    """Fixed learning rate ``lr`` on the MSE (paper eq. 10, MATLAB ``traingd``)."""

    lr: float = 0.1
    epochs: int = 1000
    min_grad: float = 1e-7
    max_fail: int = 6
    goal: float = 0.0          # stop when the training MSE is <= goal (traingd; _loop says when it is checked)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class AdamOptions:
    """Adam (Kingma & Ba 2015) with the usual betas; ``max_fail`` is a validation patience."""

    lr: float = 1e-2
    betas: tuple[float, float] = (0.9, 0.999)
    eps: float = 1e-8
    epochs: int = 3000
    min_grad: float = 1e-7
    max_fail: int = 100
    goal: float = 0.0          # stop when the training MSE is <= goal, as GD and LM (`calibrate --goal`)

    def to_dict(self) -> dict:
        return asdict(self)


def mse_and_grad(problem: Problem, p: torch.Tensor) -> tuple[float, torch.Tensor]:
    """Training MSE and its gradient, accumulated chunk by chunk; with per-drive offsets
    (``problem.groups``) those of the projected residual (:meth:`accelcal.calib.lsq.Problem.residual_shift`,
    one extra forward pass without the graph)."""
    q = p.detach().clone().requires_grad_(True)
    total = 0.0
    grad = torch.zeros_like(q)
    m = problem.m
    shift = problem.residual_shift(p.detach())
    for s, e in problem._bounds():
        r = problem.net.activations_t(q, problem.XT[:, s:e])[1].T - problem.T[s:e]
        if shift is not None:
            r = r - shift[s:e]
        loss = torch.sum(r * r) / m
        (gq,) = torch.autograd.grad(loss, q)
        grad += gq
        total += float(loss.detach())
    return total, grad


def _loop(problem: Problem, p0: torch.Tensor, val: Problem | None, options: GDOptions | AdamOptions,
          step, mu) -> TrainResult:
    clock = Clock()
    p = p0.detach().to(problem.X).clone()
    loss, grad = mse_and_grad(problem, p)
    stopper = EarlyStopping(options.max_fail, val is not None)
    val_loss = val.mse(p) if val is not None else None
    stopper.update(0, p, loss, val_loss)
    record = [record_row(0, loss, val_loss, mu, float(torch.linalg.norm(grad)), clock(), None, 0)]
    stop, epoch = None, 0
    while stop is None:
        # trainlm's tests at the top of each epoch, in its order and on the same numbers (lsq.stop_test,
        # as lm.train_lm calls it): the goal against the training MSE of the current weights, before
        # the epoch's step, so a goal the start already meets stops with 0 epochs, as LM does;
        # ||grad MSE|| here is LM's 2 ||J^T r|| / m
        stop = stop_test(loss, epoch, float(torch.linalg.norm(grad)), options)
        if stop is not None:
            break
        epoch += 1
        p = step(p, grad)
        if not bool(torch.isfinite(p).all()):
            stop = "diverged"
            break
        loss, grad = mse_and_grad(problem, p)
        val_loss = val.mse(p) if val is not None else None
        record.append(record_row(epoch, loss, val_loss, mu, float(torch.linalg.norm(grad)), clock(), True, 1))
        if stopper.update(epoch, p, loss, val_loss):
            stop = "max_fail"
    best = stopper.best_params if stopper.best_params is not None else p0.detach().clone()
    return TrainResult(best, record, stop, epoch, stopper.best_iteration, {"final_mse": loss})


def train_gd(problem: Problem, p0: torch.Tensor, options: GDOptions = GDOptions(),
             val: Problem | None = None) -> TrainResult:
    lr = options.lr

    def step(p, grad):
        return p - lr * grad

    res = _loop(problem, p0, val, options, step, lr)
    res.info["options"] = options.to_dict()
    return res


def train_adam(problem: Problem, p0: torch.Tensor, options: AdamOptions = AdamOptions(),
               val: Problem | None = None) -> TrainResult:
    o = options
    state = {"m": torch.zeros_like(p0, dtype=problem.X.dtype, device=problem.X.device), "t": 0}
    state["v"] = torch.zeros_like(state["m"])
    b1, b2 = o.betas

    def step(p, grad):
        # Kingma & Ba 2015, Algorithm 1.
        state["t"] += 1
        state["m"].mul_(b1).add_(grad, alpha=1 - b1)
        state["v"].mul_(b2).addcmul_(grad, grad, value=1 - b2)
        mhat = state["m"] / (1 - b1 ** state["t"])
        vhat = state["v"] / (1 - b2 ** state["t"])
        return p - o.lr * mhat / (vhat.sqrt() + o.eps)

    res = _loop(problem, p0, val, o, step, o.lr)
    res.info["options"] = o.to_dict()
    return res


def fit_gd(ctx: FitContext, options: GDOptions) -> CalibrationModel:
    return ctx.network_model(train_gd(ctx.train, ctx.p0, options, val=ctx.val))


def fit_adam(ctx: FitContext, options: AdamOptions) -> CalibrationModel:
    return ctx.network_model(train_adam(ctx.train, ctx.p0, options, val=ctx.val))


GD_TRAINER = Trainer("gd", "Gradient Descent (GD)", fit_gd, GDOptions, shared_network=True)
ADAM_TRAINER = Trainer("adam", "Adam", fit_adam, AdamOptions, shared_network=True)
