"""Shared machinery of the least-squares trainers: the problem, chunked normal
equations, a Cholesky solve with fallback, validation early stopping, records.

Objective (paper eq. 3): F(p) = 1/2 sum_j r_j(p)^2 with r = y(p) - t over all
samples and outputs (targets normalized to [-1, 1]). The record reports the
mean squared error ``loss = 2 F / m`` (MATLAB's ``mse`` performance) so that
numbers do not depend on the number of samples.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import torch
from scipy.linalg import lapack

from accelcal.calib import drive_offsets
from accelcal.calib.network import MLP, chunk_rows
from accelcal.calib.two_layer import TwoLayerSums

DEFAULT_CHUNK_BYTES = 32 << 20


@dataclass
class TrainResult:
    """What every trainer returns: best parameters, the per-iteration record, why it stopped."""

    params: torch.Tensor
    record: list[dict]
    stop_reason: str
    iterations: int
    best_iteration: int
    info: dict = field(default_factory=dict)


def scratch(ws: dict, name: str, shape, like: torch.Tensor) -> torch.Tensor:
    """A contiguous ``shape`` view of the reusable buffer ``ws[name]`` (grown when too small):
    fresh multi-MB tensors on every call cost a page fault per 4 kB."""
    n = math.prod(shape)
    flat = ws.get(name)
    if flat is None or flat.numel() < n or flat.dtype != like.dtype or flat.device != like.device:
        flat = ws[name] = torch.empty(n, dtype=like.dtype, device=like.device)
    return flat[:n].view(*shape)


class Problem:
    """Inputs ``X`` (n, n_in) and targets ``T`` (n, n_out) on one device, float64 by default.

    The data are held in the (features, samples) layout, cut into chunks whose Jacobian
    fits ``chunk_bytes``. The activations of the last parameters passed to :meth:`sse`
    are kept when they fit ``cache_bytes`` (with one hidden layer: the whole buffer of
    :class:`accelcal.calib.two_layer.TwoLayerSums`, P + 1 floats per sample for one output): LM and
    Gauss-Newton evaluate a trial step and, when it is accepted, form the normal equations
    at exactly those parameters, so the forward pass is not repeated.

    ``groups``: the drive (power-up) label 0..K-1 of every row, or None. With K >= 2 drives the
    objective is that of one free offset per drive and output beside the network, eliminated
    exactly (:mod:`accelcal.calib.drive_offsets`, eq. 1-2): :meth:`sse`, :meth:`normal_equations`
    and :meth:`residual_shift` are of the projected residual M r, so every trainer that reads them
    fits the per-drive offsets as nuisance parameters.
    """

    def __init__(self, net: MLP, X, T, *, device="cpu", dtype=torch.float64,
                 chunk_bytes: int = DEFAULT_CHUNK_BYTES, cache_bytes: int = 128 << 20,
                 structured: bool | None = None, groups: np.ndarray | None = None):
        self.net = net
        X = torch.as_tensor(X, dtype=dtype, device=device)
        self.T = torch.as_tensor(T, dtype=dtype, device=device)
        if X.ndim != 2 or X.shape[1] != net.n_in:
            raise ValueError(f"X has shape {tuple(X.shape)}, expected (n, {net.n_in})")
        if self.T.shape != (X.shape[0], net.n_out):
            raise ValueError(f"T has shape {tuple(self.T.shape)}, expected ({X.shape[0]}, {net.n_out})")
        self.n = X.shape[0]
        self.rows = chunk_rows(net.n_out, net.n_params, chunk_bytes, X.element_size())
        self.XT = X.T.contiguous()
        self.TT = self.T.T.contiguous()
        self.X = self.XT.T            # (n, n_in) view, for callers that want samples first
        self._starts = list(range(0, self.n, self.rows))
        hidden = sum(net.sizes[1:-1]) + net.n_out
        self._cacheable = self.n * hidden * X.element_size() <= cache_bytes
        self._cache: tuple[torch.Tensor, list] | None = None
        self._ws: dict = {}
        self.structured = (len(net.sizes) == 3) if structured is None else bool(structured)
        self.groups = None
        self._E = self._n_d = None
        if groups is not None:
            groups = np.asarray(groups, dtype=np.int64)
            if groups.shape != (self.n,):
                raise ValueError(f"groups has shape {groups.shape}, expected ({self.n},)")
            if len(np.unique(groups)) >= 2:
                self.groups = groups
                self._E = drive_offsets.indicator(groups, dtype, device)     # (n, K)
                self._n_d = self._E.sum(0)
        # one hidden layer: J^T J from its Kronecker structure, J never formed (two_layer.py)
        self._two = (TwoLayerSums(net, self.XT, self.TT, self.rows, cache_bytes, E=self._E)
                     if self.structured else None)

    @property
    def m(self) -> int:
        """Number of residuals (samples x outputs)."""
        return self.T.numel()

    def _chunks(self, p: torch.Tensor, keep: bool):
        """Yield (start, stop, activations, yT) per chunk, from the cache when it holds ``p``."""
        cache = self._cache
        if cache is not None and torch.equal(cache[0], p):
            for (s, e), (hs, yT) in zip(self._bounds(), cache[1]):
                yield s, e, hs, yT
            return
        store = [] if (keep and self._cacheable) else None
        for s, e in self._bounds():
            hs, yT = self.net.activations_t(p, self.XT[:, s:e])
            if store is not None:
                store.append((hs, yT))
            yield s, e, hs, yT
        if store is not None:
            self._cache = (p.clone(), store)

    def _bounds(self):
        return [(s, min(s + self.rows, self.n)) for s in self._starts]

    def _scratch(self, name: str, shape) -> torch.Tensor:
        return scratch(self._ws, name, shape, self.T)

    def sse(self, p: torch.Tensor) -> float:
        """Sum of squared (projected, with ``groups``) residuals, forward pass in chunks
        (activations kept for reuse)."""
        if self._two is not None:
            sse, R = self._two.sse(p)
            return sse if R is None else drive_offsets.project_sums(None, None, sse, None, R, self._n_d)[2]
        total = torch.zeros((), dtype=self.T.dtype, device=self.T.device)
        R = None if self._E is None else self.T.new_zeros((self._E.shape[1], self.net.n_out))
        for s, e, _, yT in self._chunks(p, keep=True):
            rT = torch.sub(yT, self.TT[:, s:e], out=self._scratch("r", yT.shape))
            r = rT.reshape(-1)
            total += torch.dot(r, r)
            if R is not None:
                R += self._E[s:e].T @ rT.T
        if R is None:
            return float(total)
        return drive_offsets.project_sums(None, None, float(total), None, R, self._n_d)[2]

    def residual_shift(self, p: torch.Tensor) -> torch.Tensor | None:
        """(n, n_out) per row: the drive's mean residual less the overall one at ``p``, i.e.
        r - M r of eq. 1 (the best offsets for p, negated); None without ``groups``. The
        first-order trainers subtract it from their residuals (value and gradient of
        ||M r||^2 alike: d/dp ||r - c||^2 with c held is 2 J^T M r)."""
        if self._E is None:
            return None
        R = self.T.new_zeros((self._E.shape[1], self.net.n_out))
        with torch.no_grad():
            for s, e in self._bounds():
                yT = self.net.activations_t(p, self.XT[:, s:e])[1]
                R += self._E[s:e].T @ (yT.T - self.T[s:e])
        return self._E @ (R / self._n_d[:, None]) - R.sum(0) / float(self._n_d.sum())

    def mse(self, p: torch.Tensor) -> float:
        return self.sse(p) / self.m

    def normal_equations(self, p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, float]:
        """``(J^T J, J^T r, r^T r)`` accumulated over sample chunks (bounded memory).

        J is the exact Jacobian of the residuals (network.MLP.jacobian_t); the full
        m x P matrix is never held, only one chunk of it. With one hidden layer
        (``structured``) not even that: the sums come from the Kronecker structure of J
        (:class:`accelcal.calib.two_layer.TwoLayerSums`), whose cost does not grow
        with the number of outputs.
        """
        if self._two is not None:
            A, g, sse, S, R = self._two.normal_equations(p)
            if S is None:
                return A, g, sse
            return drive_offsets.project_sums(A, g, sse, S, R, self._n_d)
        P = self.net.n_params
        dt, dev = self.T.dtype, self.T.device
        A = torch.zeros((P, P), dtype=dt, device=dev)
        g = torch.zeros((P,), dtype=dt, device=dev)
        sse = torch.zeros((), dtype=dt, device=dev)
        if getattr(self, "_jt_buf", None) is None:
            self._jt_buf = torch.empty(P * min(self.rows, self.n) * self.net.n_out, dtype=dt, device=dev)
        O = self.net.n_out
        S = R = None
        if self._E is not None:
            S = torch.zeros((P, self._E.shape[1], O), dtype=dt, device=dev)
            R = torch.zeros((self._E.shape[1], O), dtype=dt, device=dev)
        for s, e, hs, yT in self._chunks(p, keep=False):
            JT = self.net.jacobian_t(p, hs, out=self._jt_buf)
            r = (yT.T - self.T[s:e]).reshape(-1)
            A.addmm_(JT, JT.T)
            g.addmv_(JT, r)
            sse += r @ r
            if S is not None:
                # JT's columns are (sample, output) row-major: per-drive sums of dr/dp and of r (eq. 2)
                S += torch.einsum("pco,ck->pko", JT.view(P, e - s, O), self._E[s:e])
                R += self._E[s:e].T @ r.view(e - s, O)
        A = 0.5 * (A + A.T)  # gemm need not be bitwise symmetric; Cholesky wants it
        if S is None:
            return A, g, float(sse)
        return drive_offsets.project_sums(A, g, float(sse), S, R, self._n_d)


def solve_spd(M: torch.Tensor, rhs: torch.Tensor, shift: "float | torch.Tensor" = 0.0) -> tuple[torch.Tensor, str]:
    """Solve ``(M + diag(shift)) x = rhs`` for symmetric positive (semi)definite ``M`` (not modified).

    Cholesky first (Golub & Van Loan, Matrix Computations, sec. 4.2); if the
    factorization fails (M numerically singular or indefinite), fall back to the
    pseudo-inverse through a symmetric eigendecomposition, which returns the
    minimum-norm least-squares solution. Returns the solution and the method used.
    ``shift``: the LM damping mu D, a scalar or a vector.
    """
    if M.device.type == "cpu" and M.dtype in (torch.float32, torch.float64) and not M.requires_grad:
        # the same Cholesky through LAPACK ?posv called directly: one call where torch makes
        # several (copy, shift, factor, solve, checks); measured 29-37 against 60-70 us for the
        # whole solve at P = 51, and the LM trial loop solves about twice per epoch
        a = M.numpy().copy()
        a.reshape(-1)[::a.shape[0] + 1] += shift.numpy() if torch.is_tensor(shift) else shift
        posv = lapack.dposv if M.dtype == torch.float64 else lapack.sposv
        # a.T is the Fortran-order view LAPACK factors in place (M is symmetric: same matrix)
        _, x, info = posv(a.T, rhs.numpy(), lower=1, overwrite_a=1)
        if info == 0 and np.isfinite(x).all():
            return torch.from_numpy(x), "cholesky"
    return _solve_spd_torch(M, rhs, shift)


def _solve_spd_torch(M: torch.Tensor, rhs: torch.Tensor, shift) -> tuple[torch.Tensor, str]:
    """:func:`solve_spd` in torch ops, for any device."""
    M = M.clone()
    M.diagonal().add_(shift)
    L, info = torch.linalg.cholesky_ex(M)
    if int(info) == 0:
        x = torch.cholesky_solve(rhs[:, None], L)[:, 0]
        if bool(torch.isfinite(x).all()):
            return x, "cholesky"
    x = torch.linalg.pinv(M, hermitian=True) @ rhs
    return x, "pinv"


class EarlyStopping:
    """MATLAB-style validation check: stop after ``max_fail`` consecutive epochs whose
    validation loss is not below the best so far; keep the best weights.

    Without validation data the best weights are those with the lowest training loss.
    """

    def __init__(self, max_fail: int, has_val: bool):
        self.max_fail = max_fail
        self.has_val = has_val
        self.best = float("inf")
        self.best_params = None
        self.best_iteration = 0
        self.fails = 0

    def update(self, iteration: int, params: torch.Tensor, train_loss: float, val_loss: float | None) -> bool:
        """Returns True when training should stop for validation failures."""
        score = val_loss if self.has_val else train_loss
        if score < self.best:
            self.best, self.best_params, self.best_iteration = score, params.clone(), iteration
            self.fails = 0
        elif self.has_val:
            self.fails += 1
        return self.has_val and self.max_fail > 0 and self.fails >= self.max_fail


def stop_test(mse: float, epoch: int, grad_norm: float, options) -> str | None:
    """The MATLAB ``trainlm`` stopping tests, in its order: performance goal, epoch cap,
    minimum gradient (``options`` has ``goal``, ``epochs``, ``min_grad``); None = go on."""
    if mse <= options.goal:
        return "goal"
    if epoch >= options.epochs:
        return "epochs"
    if grad_norm < options.min_grad:
        return "min_grad"
    return None


def epoch_stop(stopper: EarlyStopping, epoch: int, p: torch.Tensor, loss: float, val_loss: float | None,
               ftol: float, rel: float) -> str | None:
    """After an accepted step: ``max_fail`` validation failures, then the optional ``ftol`` on the
    relative decrease ``rel`` of the objective; None = go on."""
    if stopper.update(epoch, p, loss, val_loss):
        return "max_fail"
    if ftol > 0 and rel < ftol:
        return "ftol"
    return None


class Clock:
    def __init__(self):
        self.t0 = time.perf_counter()

    def __call__(self) -> float:
        return time.perf_counter() - self.t0


def record_row(iteration: int, loss: float, val_loss: float | None, mu: float | None, grad_norm: float,
               wall_s: float, accepted: bool | None, tries: int, **extra) -> dict:
    row = {"iteration": int(iteration), "loss": float(loss),
           "val_loss": None if val_loss is None else float(val_loss),
           "mu": None if mu is None else float(mu), "grad_norm": float(grad_norm),
           "wall_s": float(wall_s), "accepted": accepted, "tries": int(tries)}
    row.update(extra)
    return row
