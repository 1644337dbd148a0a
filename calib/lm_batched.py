"""Levenberg-Marquardt for B networks of one shape at once: :func:`train_lm_batched`.

The algorithm of every network is :func:`accelcal.calib.lm.train_lm`'s, step for step: each epoch
forms A = J^T J, g = J^T r once and tries damped steps

    (A + mu D) h = -g                                   (paper eq. 13, Levenberg 1944)

until one lowers the (regularized) sum of squares, with the same damping D (identity, or Marquardt
1963 with Moré's 1978 running maximum of diag(A)), the same mu updates (MATLAB ``trainlm``'s
x mu_dec / x mu_inc, Hagan & Menhaj 1994; or Nielsen 1999's gain-ratio rule, Madsen, Nielsen &
Tingleff 2004, eq. 3.16), the same Bayesian re-estimation (MacKay 1992; Foresee & Hagan 1997,
eqs. 9-10) and the same stopping (:func:`accelcal.calib.lsq.stop_test`, ``epoch_stop``,
:class:`accelcal.calib.lsq.EarlyStopping` with its best-weights restore). Every network keeps its own
mu, nu, alpha, beta, trial count and stop; the records hold what ``train_lm``'s hold (``wall_s`` is
the batch's clock).

What is shared is the arithmetic. One epoch of the batch is a sequence of rounds: a round solves the
damped systems of every network that still needs a try in one batched Cholesky
(``torch.linalg.cholesky_ex`` on [b, P, P]; a member whose factor fails or whose step is not finite
goes through :func:`accelcal.calib.lsq._solve_spd_torch`, i.e. the pseudo-inverse, alone), evaluates
all their trial sums of squares in one batched forward pass, and updates each network's damping;
networks that accepted a step (or ran past ``mu_max``) wait for the others. When every network of
the epoch is done, the accepted ones form their new normal equations together and score their
validation rows together. A network that stops leaves the batch (its rows are dropped from the
stacked buffers).

The batched sums of squares and normal equations (stacked one-hidden-layer sums, or one
problem at a time where problems do not stack) are :mod:`accelcal.calib.lm_batched_engines`'.
Every option of :class:`accelcal.calib.lm_options.LMOptions` is supported in the batch; nothing
is routed to the sequential trainer.

Results equal ``train_lm``'s up to rounding (batched GEMMs sum in another order, and the damped
solve is torch's LAPACK Cholesky where ``train_lm`` calls ``dposv`` through scipy):
tests/test_lm_batched.py holds them to 1e-10 relative on the weights and the record's losses.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import torch
from accelcal.calib.lm import _bayes_update
from accelcal.calib.lm_batched_engines import STACK_BYTES, Engines, Single, Stack
from accelcal.calib.lm_options import LMOptions
from accelcal.calib.lsq import (
    Clock,
    EarlyStopping,
    Problem,
    TrainResult,
    _solve_spd_torch,
    epoch_stop,
    record_row,
    solve_spd,
    stop_test,
)

#: the engines' names before they had a module of their own (benchmarks/lm.py and older callers import them)
_Stack, _Single, _Engines = Stack, Single, Engines


@dataclass
class _Member:
    """One network's LM state: what ``train_lm`` keeps in its locals."""

    o: LMOptions
    m: int
    p: torch.Tensor
    ref: torch.Tensor
    clock: Clock
    stopper: EarlyStopping
    bayes: bool
    has_val: bool
    A0: torch.Tensor | None = None
    g0: torch.Tensor | None = None
    sse: float = 0.0
    A: torch.Tensor | None = None
    g: torch.Tensor | None = None
    F: float = 0.0
    alpha: float = 0.0
    beta: float = 1.0
    gamma: float = 0.0
    mu: float = 0.0
    nu: float = 2.0
    diag_max: torch.Tensor | None = None
    D: float | torch.Tensor = 1.0
    val_loss: float | None = None
    grad_norm: float = 0.0
    epoch: int = 0
    tries: int = 0
    fallbacks: int = 0
    stop: str | None = None
    new_F: float = 0.0
    p_new: torch.Tensor | None = None
    record: list = field(default_factory=list)

    def objective(self):
        """(H, gradient, F) of the (regularized) objective at p (lm.py's ``objective``)."""
        if not self.bayes:
            return self.A0, self.g0, self.sse
        w = self.p - self.ref
        A = self.beta * self.A0
        A.diagonal().add_(self.alpha)
        return A, self.beta * self.g0 + self.alpha * w, self.beta * self.sse + self.alpha * float(w @ w)


def _solve_batch(members: Sequence[_Member], batched: bool) -> tuple[torch.Tensor, list[str]]:
    """Steps h (b, P) of (A + mu D) h = -g for every member: one batched Cholesky (a member whose
    factorization fails or whose step is not finite is solved alone by lsq's torch path, i.e. the
    pseudo-inverse), or with ``batched=False`` :func:`accelcal.calib.lsq.solve_spd` per member, the
    very solve ``train_lm`` makes (LAPACK ``dposv`` on the CPU)."""
    if not batched:
        out = [solve_spd(s.A, -s.g, s.mu * s.D) for s in members]
        return torch.stack([o[0] for o in out]), [o[1] for o in out]
    A = torch.stack([s.A for s in members])
    P = A.shape[1]
    shift = torch.stack([(s.mu * s.D) if torch.is_tensor(s.D) else A.new_full((P,), s.mu * s.D) for s in members])
    M = A.clone()
    M.diagonal(dim1=1, dim2=2).add_(shift)
    rhs = -torch.stack([s.g for s in members])
    L, info = torch.linalg.cholesky_ex(M)
    h = torch.cholesky_solve(rhs[:, :, None], L)[:, :, 0]
    bad = ((info != 0) | ~torch.isfinite(h).all(1)).tolist()
    how = ["cholesky"] * len(members)
    for j, b in enumerate(bad):
        if b:
            h[j], how[j] = _solve_spd_torch(A[j], rhs[j], shift[j])
    return h, how


def train_lm_batched(problems: Sequence[Problem], p0s, options: LMOptions | Sequence[LMOptions] | None = None,
                     vals: Sequence[Problem | None] | None = None, p_refs: Sequence[torch.Tensor | None] | None = None,
                     *, stack_bytes: int = STACK_BYTES, batched_solve: bool | None = None) -> list[TrainResult]:
    """:func:`accelcal.calib.lm.train_lm` for B networks of one shape, in one loop (module docstring).

    ``problems``: B training problems of the same network (any data; the same Problem may appear
    several times, e.g. one data set and B weight seeds); ``p0s``: B initial parameter vectors
    (a sequence or a (B, P) tensor; not modified); ``options``: one LMOptions for all or one per
    member; ``vals``: B validation problems or None (per member too); ``p_refs``: the prior means of
    ``regularization="bayes"`` (None: 0). Returns one :class:`accelcal.calib.lsq.TrainResult` per
    member, in order, as ``train_lm(problems[i], p0s[i], options[i], vals[i], p_refs[i])`` would.

    ``batched_solve``: the damped solves in one batched ``torch.linalg.cholesky_ex`` (True) or through
    :func:`accelcal.calib.lsq.solve_spd` one member at a time (False); default: batched off the CPU,
    per member on it, where ``solve_spd`` is LAPACK's ``dposv`` and torch's Cholesky (MKL) rounds
    differently: LM near a minimum amplifies a last-bit difference in a step (tests/test_lm_batched.py:
    up to 3e-8 relative after 40 epochs of a realizable problem) and the batch would no longer match
    the sequential trainer to 1e-10. The per-member solve costs some 40 us a try at P = 51.
    """
    B = len(problems)
    if B == 0:
        return []
    net = problems[0].net
    p0s = list(p0s.unbind(0)) if torch.is_tensor(p0s) else list(p0s)
    options = LMOptions() if options is None else options
    opts = [options] * B if isinstance(options, LMOptions) else list(options)
    vals = [None] * B if vals is None else list(vals)
    p_refs = [None] * B if p_refs is None else list(p_refs)
    if not (len(p0s) == len(opts) == len(vals) == len(p_refs) == B):
        raise ValueError(f"{B} problems, {len(p0s)} p0s, {len(opts)} options, {len(vals)} vals, "
                         f"{len(p_refs)} p_refs: one of each per member")
    if batched_solve is None:
        batched_solve = problems[0].T.device.type != "cpu"
    train = Engines(net, problems, stack_bytes)
    valid = Engines(net, vals, stack_bytes)
    clock = Clock()
    mem: list[_Member] = []
    for i in range(B):
        o = opts[i]
        p = p0s[i].detach().to(problems[i].X).clone()
        ref = torch.zeros_like(p) if p_refs[i] is None else p_refs[i].detach().to(p).clone()
        mem.append(_Member(o, problems[i].m, p, ref, clock, EarlyStopping(o.max_fail, vals[i] is not None),
                           o.regularization == "bayes", vals[i] is not None))
    everyone = list(range(B))
    A0, g0, sse = train.normal_equations(everyone, torch.stack([s.p for s in mem]))
    val_ids = [i for i in everyone if mem[i].has_val]
    val_sse = dict(zip(val_ids, valid.sse(val_ids, torch.stack([mem[i].p for i in val_ids])) if val_ids else []))
    for i, s in enumerate(mem):
        o, m = s.o, s.m
        s.A0, s.g0, s.sse = A0[i], g0[i], sse[i]
        s.gamma = float(s.p.numel())
        if s.bayes:
            # trainbr's start: gamma = P, then the first re-estimation
            ew = float(((s.p - s.ref) ** 2).sum())
            s.alpha = s.gamma / (2.0 * max(ew, 1e-300)) if ew > 0 else 1.0
            s.beta = max(m - s.gamma, 1e-6) / (2.0 * max(s.sse, 1e-300))
        s.A, s.g, s.F = s.objective()
        s.diag_max = torch.diagonal(s.A).clone()
        if o.update == "nielsen" and o.damping == "identity":
            s.mu = o.mu * float(s.diag_max.max())   # tau * max A_ii (Madsen et al. 2004, eq. 3.14)
        else:
            s.mu = o.mu
        s.val_loss = val_sse[i] / vals[i].m if s.has_val else None
        s.stopper.update(0, s.p, s.sse / m, s.val_loss)
        s.grad_norm = 2.0 * float(torch.linalg.norm(s.g)) / m
        s.record.append(record_row(0, s.sse / m, s.val_loss, s.mu, s.grad_norm, clock(), None, 0))

    active = list(everyone)
    while active:
        gone = set()
        for i in active:      # trainlm's tests at the top of each epoch
            s = mem[i]
            s.stop = stop_test(s.sse / s.m, s.epoch, s.grad_norm, s.o)
            if s.stop is not None:
                gone.add(i)
        _leave(gone, active, train, valid)
        if not active:
            break
        for i in active:
            s = mem[i]
            s.epoch += 1
            if s.o.damping == "marquardt":
                s.diag_max = torch.maximum(s.diag_max, torch.diagonal(s.A))
                s.D = s.diag_max.clamp_min(1e-12 * float(s.diag_max.max()) + 1e-300)
            else:
                s.D = 1.0    # identity damping: a scalar on the diagonal
            s.tries = 0
        accepted = _trial_rounds(mem, active, train, batched_solve)
        gone = {i for i in active if mem[i].stop is not None}    # mu_max
        _leave(gone, active, train, valid)
        if not accepted:
            continue
        Pm = torch.stack([mem[i].p_new for i in accepted])
        A0, g0, sse = train.normal_equations(accepted, Pm)
        with_val = [i for i in accepted if mem[i].has_val]
        val_sse = dict(zip(with_val, valid.sse(with_val, torch.stack([mem[i].p_new for i in with_val]))
                           if with_val else []))
        for j, i in enumerate(accepted):
            s = mem[i]
            rel = (s.F - s.new_F) / max(s.F, 1e-300)
            s.p = s.p_new
            s.A0, s.g0, s.sse = A0[j], g0[j], sse[j]
            extra = {}
            if s.bayes:
                s.alpha, s.beta, s.gamma = _bayes_update(s.A0, s.sse, float(((s.p - s.ref) ** 2).sum()),
                                                         s.alpha, s.beta, s.m)
                extra = {"alpha": s.alpha, "beta": s.beta, "gamma": s.gamma}
            s.A, s.g, s.F = s.objective()
            s.grad_norm = 2.0 * float(torch.linalg.norm(s.g)) / s.m
            s.val_loss = val_sse[i] / vals[i].m if s.has_val else None
            s.record.append(record_row(s.epoch, s.sse / s.m, s.val_loss, s.mu, s.grad_norm, clock(), True, s.tries,
                                       **extra))
            s.stop = epoch_stop(s.stopper, s.epoch, s.p, s.sse / s.m, s.val_loss, s.o.ftol, rel)
        _leave({i for i in accepted if mem[i].stop is not None}, active, train, valid)

    out = []
    for s in mem:
        best = s.stopper.best_params if s.stopper.best_params is not None else s.p
        out.append(TrainResult(best, s.record, s.stop, s.epoch, s.stopper.best_iteration,
                               {"options": s.o.to_dict(), "solve_fallbacks": s.fallbacks, "final_sse": s.sse,
                                "alpha": s.alpha if s.bayes else None, "beta": s.beta if s.bayes else None,
                                "gamma": s.gamma if s.bayes else None, "batched": True}))
    return out


def _leave(gone: set, active: list, train: Engines, valid: Engines) -> None:
    """Members ``gone`` stop: out of ``active`` (in place) and out of the stacked buffers."""
    if gone:
        active[:] = [i for i in active if i not in gone]
        train.drop(gone)
        valid.drop(gone)


def _trial_rounds(mem: Sequence[_Member], active: Sequence[int], train: Engines, batched_solve: bool) -> list[int]:
    """One epoch's damped tries of every ``active`` member, in rounds (one batched solve and one batched
    trial evaluation each) until each has accepted a step or passed ``mu_max``; returns the accepted
    members (their ``p_new``, ``new_F`` set); the others get ``stop = "mu_max"`` and their record row."""
    pending = list(active)
    accepted = []
    while pending:
        over = [i for i in pending if mem[i].mu > mem[i].o.mu_max]
        for i in over:
            s = mem[i]
            s.record.append(record_row(s.epoch, s.sse / s.m, s.val_loss, s.mu, s.grad_norm, s.clock(), False,
                                       s.tries))
            s.stop = "mu_max"
        pending = [i for i in pending if mem[i].mu <= mem[i].o.mu_max]
        if not pending:
            break
        batch = [mem[i] for i in pending]
        h, how = _solve_batch(batch, batched_solve)
        Pnew = torch.stack([s.p for s in batch]) + h
        finite = torch.isfinite(h).all(1).tolist()
        # the Cholesky answer is finite; the pinv fallback need not be
        evaluate = [j for j, (hw, f) in enumerate(zip(how, finite)) if hw == "cholesky" or f]
        sse = [math.inf] * len(batch)
        if evaluate:
            for j, v in zip(evaluate, train.sse([pending[j] for j in evaluate], Pnew[evaluate])):
                sse[j] = v
        still = []
        for j, (i, s) in enumerate(zip(pending, batch)):
            s.tries += 1
            s.fallbacks += how[j] != "cholesky"
            hj, p_new, new_sse = h[j], Pnew[j], sse[j]
            new_F = new_sse
            if s.bayes and math.isfinite(new_sse):
                w = p_new - s.ref
                new_F = s.beta * new_sse + s.alpha * float(w @ w)
            ok = False
            if s.o.update == "nielsen":
                pred = 0.5 * float(hj @ (s.mu * s.D * hj - s.g))
                rho = (0.5 * (s.F - new_F)) / pred if pred > 0 else -1.0
                if rho > 0 and math.isfinite(new_F):
                    s.mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                    s.nu = 2.0
                    ok = True
                else:
                    s.mu *= s.nu
                    s.nu *= 2.0
            elif new_F < s.F:
                s.mu *= s.o.mu_dec
                ok = True
            else:
                s.mu *= s.o.mu_inc
            if ok:
                s.p_new, s.new_F = p_new.clone(), new_F
                accepted.append(i)
            else:
                still.append(i)
        pending = still
    return sorted(accepted)
