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

Batched forward passes and normal equations are those of a one-hidden-layer network
(:mod:`accelcal.calib.two_layer`'s Kronecker-structured sums, J never formed), for problems of equal
sample count and equal number of drive offsets (:mod:`accelcal.calib.drive_offsets`, eq. 2): their
data are stacked into [b, ...] tensors (a Problem shared by every member is expanded, not copied)
and every product is a ``torch.bmm``; the drive indicators ride along as extra rows of the Gram
buffer, so the per-drive sums W E come out of the same product. Problems that do not fit that
(another depth, ``structured=False``, mixed sizes; or a stack above ``stack_bytes``, which is cut
into several) are evaluated one by one through :meth:`accelcal.calib.lsq.Problem.normal_equations`
and :meth:`~accelcal.calib.lsq.Problem.sse`, the solves still batched. Every option of
:class:`accelcal.calib.lm_options.LMOptions` is supported in the batch; nothing is routed to the
sequential trainer.

Results equal ``train_lm``'s up to rounding (batched GEMMs sum in another order, and the damped
solve is torch's LAPACK Cholesky where ``train_lm`` calls ``dposv`` through scipy):
tests/test_lm_batched.py holds them to 1e-10 relative on the weights and the record's losses.
"""
from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import torch
from accelcal.calib import drive_offsets
from accelcal.calib.lm import _bayes_update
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
from accelcal.calib.network import MLP
from accelcal.calib.two_layer import PANEL, _kron_layout

#: the most a stack's buffers may take; a larger group of problems is cut into several stacks
STACK_BYTES = 1 << 30


class _Stack:
    """Problems of one one-hidden-layer ``net``, equal sample count n and equal number of drive
    offsets, stacked along a batch axis; member ``ids[i]`` is row i.

    Buffers per member (:class:`accelcal.calib.two_layer.TwoLayerSums`'s layout): ``xt`` = [clip(x); 1],
    and ``W`` = [U; h; 1; x (trained skip); r; E^T] with the drive indicators E^T as extra rows, so
    that the Gram product W W^T carries the per-drive sums W E (eq. 2 of drive_offsets) as well.
    ``W`` holds each member's last forward pass; ``state`` the parameters it was made at.
    """

    def __init__(self, net: MLP, problems: Sequence[Problem], ids: Sequence[int]):
        I, H, O = net.sizes
        self.net, self.ids = net, list(ids)
        self.trained_skip = net.skip and not net.fixed_skip
        self.nu = (I + 1) * H
        self.nz = H + 1 + (I if self.trained_skip else 0)
        self.K = self.nu + O * self.nz
        self.height = self.nu + self.nz + O
        first = problems[0]
        self.n, self.m = first.n, first.m
        self.shared = all(p is first for p in problems)
        src = [first] if self.shared else list(problems)
        XT = torch.stack([p.XT for p in src])
        self._XT = XT if net.skip else None
        self._xt = torch.cat([XT.clamp(-1.0, 1.0) if net.clamp else XT, XT.new_ones((len(src), 1, self.n))], 1)
        self._TT = torch.stack([p.TT for p in src])
        if first.groups is not None:
            E = torch.stack([drive_offsets.indicator(p.groups, XT.dtype, XT.device) for p in src])
            self._E, self._n_d = E, E.sum(1)                        # (b, n, Kd), (b, Kd)
        else:
            self._E = self._n_d = None
        self.Kd = 0 if self._E is None else self._E.shape[2]
        b = len(self.ids)
        self.W = XT.new_empty((b, self.height + self.Kd, self.n))
        self.W[:, self.nu + H] = 1.0
        if self.trained_skip:
            self.W[:, self.nu + H + 1:self.nu + self.nz] = self._rows(self._XT, None)
        if self._E is not None:
            self.W[:, self.height:] = self._rows(self._E, None).transpose(1, 2)
        self.state = XT.new_full((b, net.n_params), math.nan)
        self._one = XT.new_ones(())
        h2 = self.height + self.Kd
        i = torch.arange(h2)
        self._sym = (torch.maximum(i[:, None], i[None, :]) * h2 + torch.minimum(i[:, None], i[None, :])).view(-1)
        self._sym = self._sym.to(XT.device)
        cuts = list(range(0, h2, PANEL)) + [h2]
        self._panels = list(itertools.pairwise(cuts))
        self._w1b = torch.cat([torch.arange(H * I).view(H, I), H * I + torch.arange(H)[:, None]], 1).to(XT.device)
        self._unit = torch.cat([torch.arange(H).repeat_interleave(I), torch.arange(H)]).to(XT.device)
        inv = torch.full((net.n_params,), self.K, dtype=torch.long)
        inv[_kron_layout(net, self.nz)] = torch.arange(self.K)
        self._inv = inv.to(XT.device)

    def _rows(self, t: torch.Tensor | None, idx: torch.Tensor | None):
        """Member rows ``idx`` (None: all) of a per-member input tensor (expanded when shared)."""
        if t is None:
            return None
        b = len(self.ids) if idx is None else len(idx)
        if self.shared:
            return t.expand(b, *t.shape[1:])
        return t if idx is None else t.index_select(0, idx)

    def drop(self, gone: set) -> None:
        """Members ``gone`` leave: the rows of the others move to the front of the same buffers
        (a fresh 100 MB buffer costs more in page faults than the copy itself)."""
        keep = [i for i, g in enumerate(self.ids) if g not in gone]
        if len(keep) == len(self.ids):
            return
        self.ids = [self.ids[i] for i in keep]
        names = ["W", "state"] + ([] if self.shared else ["_xt", "_TT", "_XT", "_E", "_n_d"])
        for name in names:
            t = getattr(self, name)
            if t is None:
                continue
            for j, i in enumerate(keep):
                if i != j:
                    t[j].copy_(t[i])
            setattr(self, name, t[:len(keep)])

    def _index(self, pos: Sequence[int]) -> torch.Tensor | None:
        return None if list(pos) == list(range(len(self.ids))) else torch.tensor(list(pos), dtype=torch.long, device=self.W.device)

    def _times(self, M: torch.Tensor, t: torch.Tensor, idx: torch.Tensor | None) -> torch.Tensor:
        """M[i] @ t[i] (b, rows, n) for the members' weights M (b, rows, k) and input ``t``; one GEMM on
        the stacked weights when every member has the same data (3.5x a bmm on the expanded input)."""
        if self.shared:
            b, rows, k = M.shape
            return torch.mm(M.reshape(b * rows, k), t[0]).view(b, rows, -1)
        return torch.bmm(M, self._rows(t, idx))

    def _project_sse(self, sse: torch.Tensor, R: torch.Tensor, n_d: torch.Tensor) -> torch.Tensor:
        """r^T M r of drive_offsets eq. 2 from r^T r (b,) and the per-drive sums R (b, Kd, O)."""
        n = n_d.sum(1)
        return sse - (R * R / n_d[:, :, None]).sum((1, 2)) + (R.sum(1) ** 2).sum(1) / n

    def sse(self, pos: Sequence[int], Pm: torch.Tensor) -> torch.Tensor:
        """(b,) sums of squared (projected) residuals of members ``pos`` at parameters ``Pm`` (b, P);
        their passes are kept in ``W``."""
        I, H, O = self.net.sizes
        idx = self._index(pos)
        b = Pm.shape[0]
        W1b = Pm[:, self._w1b]                                           # (b, H, I + 1)
        h = self._times(W1b, self._xt, idx).tanh_()
        o2 = self.nu
        W2 = Pm[:, o2:o2 + O * H].view(b, O, H)
        b2 = Pm[:, o2 + O * H:o2 + O * H + O].view(b, O, 1)
        r = torch.baddbmm(b2, W2, h)
        if self.net.skip:
            k = self.net.n_layer_params
            r.add_(self._times(Pm[:, k:k + O * I].view(b, O, I), self._XT, idx))
        r.sub_(self._rows(self._TT, idx))
        a = self.nu + self.nz
        if idx is None:
            self.W[:, self.nu:self.nu + H] = h
            self.W[:, a:a + O] = r
            self.state.copy_(Pm)
        else:
            self.W[idx, self.nu:self.nu + H] = h
            self.W[idx, a:a + O] = r
            self.state[idx] = Pm
        total = (r * r).sum(2).sum(1)
        if self._E is None:
            return total
        R = (torch.mm(r.reshape(b * O, -1), self._E[0]).view(b, O, -1) if self.shared
             else torch.bmm(r, self._rows(self._E, idx))).transpose(1, 2)        # (b, Kd, O)
        return self._project_sse(total, R, self._rows(self._n_d, idx))

    def normal_equations(self, pos: Sequence[int], Pm: torch.Tensor):
        """(A (b, P, P), g (b, P), sse (b,)) of members ``pos`` at ``Pm``: two_layer.py's sums, batched,
        then drive_offsets eq. 2 where there are drives."""
        I, H, O = self.net.sizes
        nu, nz, K, P = self.nu, self.nz, self.K, self.net.n_params
        idx = self._index(pos)
        state = self.state if idx is None else self.state.index_select(0, idx)
        stale = [p for p, fresh in zip(pos, (state == Pm).all(1).tolist()) if not fresh]
        if stale:      # LM forms them where its last trial was: only a caller out of step lands here
            rows = torch.tensor([list(pos).index(p) for p in stale], device=Pm.device)
            self.sse(stale, Pm.index_select(0, rows))
        W = self.W if idx is None else self.W.index_select(0, idx)
        b = W.shape[0]
        h = W[:, nu:nu + H]
        gv = W[:, H * I:nu]
        torch.addcmul(self._one, h, h, value=-1.0, out=gv)                # g = 1 - h^2
        x = self._rows(self._xt, idx)[:, :I]
        torch.mul(gv[:, :, None, :], x[:, None, :, :], out=W[:, :H * I].view(b, H, I, self.n))
        h2 = W.shape[1]
        G = W.new_zeros((b, h2, h2))
        for s, e in self._panels:       # the lower triangle, in column panels (two_layer.py)
            G[:, s:, s:e] = torch.bmm(W[:, s:], W[:, s:e].transpose(1, 2))
        G = G.view(b, -1)[:, self._sym].view(b, h2, h2)
        E, F, ZZ = G[:, :nu, :nu], G[:, :nu, nu:self.height], G[:, nu:self.height, nu:self.height]
        W2 = Pm[:, nu:nu + O * H].view(b, O, H)
        W2u = W2.transpose(1, 2)[:, self._unit]                          # (b, nu, O): W_2[a, k(row)]
        M = torch.bmm(W2.transpose(1, 2), W2)[:, self._unit][:, :, self._unit]
        Ak = W.new_zeros((b, K + 1, K + 1))
        Ak[:, :nu, :nu] = E * M
        Ak[:, :nu, nu:K] = (F[:, :, None, :nz] * W2u[:, :, :, None]).reshape(b, nu, O * nz)
        Ak[:, nu:K, :nu] = Ak[:, :nu, nu:K].transpose(1, 2)
        for a in range(O):
            Ak[:, nu + a * nz:nu + (a + 1) * nz, nu + a * nz:nu + (a + 1) * nz] = ZZ[:, :nz, :nz]
        gk = W.new_zeros((b, K + 1))
        gk[:, :nu] = (F[:, :, nz:nz + O] * W2u).sum(-1)
        gk[:, nu:K] = ZZ[:, nz:nz + O, :nz].reshape(b, O * nz)
        inv = self._inv
        A, g = Ak[:, inv][:, :, inv], gk[:, inv]
        k = nu + nz
        sse = G[:, k:k + O, k:k + O].diagonal(dim1=1, dim2=2).sum(1)
        if self._E is None:
            return A, g, sse
        SW = G[:, self.height:, :self.height].transpose(1, 2)            # W E (b, height, Kd)
        R = SW[:, k:k + O].transpose(1, 2)                              # (b, Kd, O)
        Sk = W.new_zeros((b, K + 1, self.Kd, O))
        for a in range(O):
            Sk[:, :nu, :, a] = W2u[:, :, a:a + 1] * SW[:, :nu]
            Sk[:, nu + a * nz:nu + (a + 1) * nz, :, a] = SW[:, nu:nu + nz]
        S = Sk[:, inv]                                                   # (b, P, Kd, O)
        n_d = self._rows(self._n_d, idx)
        n = n_d.sum(1)
        sd = (S / n_d.sqrt()[:, None, :, None]).reshape(b, P, -1)
        sa = S.sum(2)
        A = A - torch.bmm(sd, sd.transpose(1, 2)) + torch.bmm(sa, sa.transpose(1, 2)) / n[:, None, None]
        A = 0.5 * (A + A.transpose(1, 2))
        g = (g - torch.einsum("bpko,bko->bp", S, R / n_d[:, :, None])
             + torch.einsum("bpo,bo->bp", sa, R.sum(1)) / n[:, None])
        return A, g, self._project_sse(sse, R, n_d)


class _Single:
    """Problems that do not stack: one :class:`accelcal.calib.lsq.Problem` call per member."""

    def __init__(self, problems: Sequence[Problem], ids: Sequence[int]):
        self.ids, self.problems = list(ids), dict(zip(ids, problems))

    def drop(self, gone: set) -> None:
        self.ids = [i for i in self.ids if i not in gone]

    def sse(self, pos: Sequence[int], Pm: torch.Tensor) -> torch.Tensor:
        return Pm.new_tensor([self.problems[self.ids[p]].sse(q) for p, q in zip(pos, Pm)])

    def normal_equations(self, pos: Sequence[int], Pm: torch.Tensor):
        out = [self.problems[self.ids[p]].normal_equations(q) for p, q in zip(pos, Pm)]
        return (torch.stack([o[0] for o in out]), torch.stack([o[1] for o in out]),
                Pm.new_tensor([o[2] for o in out]))


class _Engines:
    """Which stack (or single) evaluates each member's problem."""

    def __init__(self, net: MLP, problems: Sequence[Problem | None], stack_bytes: int):
        groups: dict = {}
        for i, p in enumerate(problems):
            if p is None:
                continue
            if p.net != net:
                raise ValueError(f"member {i}'s problem is of network {p.net}, not {net}: one shape per batch")
            stackable = p.structured and len(net.sizes) == 3
            key = (p.n, p.T.dtype, p.T.device, None if p.groups is None else int(p.groups.max()) + 1) \
                if stackable else None
            groups.setdefault(key, []).append(i)
        self.engines: list = []
        for key, ids in groups.items():
            if key is None:
                self.engines.append(_Single([problems[i] for i in ids], ids))
                continue
            I, H, O = net.sizes
            kd = key[3] or 0
            # W ((I+1) H + H + 1 + I + O + Kd rows) and the inputs xt, x, t, E (I + 1 + I + O + Kd)
            per = ((I + 1) * H + H + 1 + I + O + kd + (I + 1) + I + O + kd) * key[0] * 8
            size = max(1, int(stack_bytes // max(per, 1)))
            for s in range(0, len(ids), size):
                part = ids[s:s + size]
                self.engines.append(_Stack(net, [problems[i] for i in part], part))
        self.where = {i: e for e in self.engines for i in e.ids}

    def drop(self, gone: set) -> None:
        for e in self.engines:
            e.drop(gone)
        self.engines = [e for e in self.engines if e.ids]
        self.where = {i: e for e in self.engines for i in e.ids}

    def _split(self, ids: Sequence[int]):
        """(engine, positions in it, positions in ``ids``) per engine holding some of ``ids``."""
        want = set(ids)
        at = {g: j for j, g in enumerate(ids)}
        for e in self.engines:
            pos = [k for k, g in enumerate(e.ids) if g in want]
            if pos:
                yield e, pos, [at[e.ids[k]] for k in pos]

    def sse(self, ids: Sequence[int], Pm: torch.Tensor) -> list[float]:
        out = [0.0] * len(ids)
        for e, pos, rows in self._split(ids):
            vals = e.sse(pos, Pm[rows]).tolist()
            for r, v in zip(rows, vals):
                out[r] = v
        return out

    def normal_equations(self, ids: Sequence[int], Pm: torch.Tensor):
        A = Pm.new_empty((len(ids), Pm.shape[1], Pm.shape[1]))
        g = torch.empty_like(Pm)
        sse = [0.0] * len(ids)
        for e, pos, rows in self._split(ids):
            Ae, ge, se = e.normal_equations(pos, Pm[rows])
            r = torch.tensor(rows, device=Pm.device)
            A[r], g[r] = Ae, ge
            for j, v in zip(rows, se.tolist()):
                sse[j] = v
        return A, g, sse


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
    train = _Engines(net, problems, stack_bytes)
    valid = _Engines(net, vals, stack_bytes)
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


def _leave(gone: set, active: list, train: _Engines, valid: _Engines) -> None:
    """Members ``gone`` stop: out of ``active`` (in place) and out of the stacked buffers."""
    if gone:
        active[:] = [i for i in active if i not in gone]
        train.drop(gone)
        valid.drop(gone)


def _trial_rounds(mem: Sequence[_Member], active: Sequence[int], train: _Engines, batched_solve: bool) -> list[int]:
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
