"""The arithmetic of :func:`accelcal.calib.lm_batched.train_lm_batched`: B problems' sums of squares and
normal equations, evaluated together.

Batched forward passes and normal equations are those of a one-hidden-layer network
(:mod:`accelcal.calib.two_layer`'s Kronecker-structured sums, J never formed), for problems of equal
sample count and equal number of drive offsets (:mod:`accelcal.calib.drive_offsets`, eq. 2): their
data are stacked into [b, ...] tensors (a Problem shared by every member is expanded, not copied)
and every product is a ``torch.bmm`` (:class:`Stack`); the drive indicators ride along as extra rows
of the Gram buffer, so the per-drive sums W E come out of the same product. Problems that do not fit
that (another depth, ``structured=False``, mixed sizes; or a stack above ``stack_bytes``, which is cut
into several) are evaluated one by one through :meth:`accelcal.calib.lsq.Problem.normal_equations`
and :meth:`~accelcal.calib.lsq.Problem.sse` (:class:`Single`). :class:`Engines` routes each member
to the one that holds it. The LM loop over them is :mod:`accelcal.calib.lm_batched`'s.
"""
from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import torch
from accelcal.calib import drive_offsets
from accelcal.calib.lsq import Problem
from accelcal.calib.network import MLP
from accelcal.calib.two_layer import PANEL, _kron_layout

#: the most a stack's buffers may take; a larger group of problems is cut into several stacks
STACK_BYTES = 1 << 30


class Stack:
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


class Single:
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


class Engines:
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
                self.engines.append(Single([problems[i] for i in ids], ids))
                continue
            I, H, O = net.sizes
            kd = key[3] or 0
            # W ((I+1) H + H + 1 + I + O + Kd rows) and the inputs xt, x, t, E (I + 1 + I + O + Kd)
            per = ((I + 1) * H + H + 1 + I + O + kd + (I + 1) + I + O + kd) * key[0] * 8
            size = max(1, int(stack_bytes // max(per, 1)))
            for s in range(0, len(ids), size):
                part = ids[s:s + size]
                self.engines.append(Stack(net, [problems[i] for i in part], part))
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
