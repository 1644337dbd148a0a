"""The one-hidden-layer network's least-squares fast path: forward passes into reused
buffers and J^T J, J^T r from the Kronecker structure of J (J never formed).

The default calibration network (the paper's 3-10-1, and the residual networks) has one
tanh hidden layer. For it every LM epoch needs one forward pass per trial step and one
set of normal equations at the accepted point, and both stream every sample at the sizes
that matter (tens of thousands of samples, tens of parameters). So the data live in the
(features, samples) layout the GEMMs want, in buffers written in place:

* ``xt`` = x~ = [clip(x); 1], the input with the bias row (constant: formed once);
* ``Z`` = [h; 1; x (trained skip only); r]: the forward pass writes the hidden
  activations h and the residuals r = y - t straight into it, so the output-layer
  Jacobian and the gradient come from the same array without a copy;
* ``U`` = g (x) x~ with g = 1 - h^2, its rows in the order of the first layer's parameters
  (``U[k I + i] = g_k x_i`` for W_1[k, i], then ``U[H I + k] = g_k`` for b_1[k]), stacked
  on ``Z`` in one buffer ``W = [U; Z]``. For one output the parameter vector
  [W_1, b_1, W_2, b_2, S] is then in the order of the rows of W, and J^T J is the Gram
  matrix of W scaled by v v^T (v = W_2[k] on the U rows, 1 on the Z rows): no permutation.

Derivation (Gauss-Newton matrix of a two-layer perceptron; Hagan & Menhaj 1994, eq. 13;
Martens & Grosse 2015, sec. 3, for the Kronecker structure): with W_2 (O, H) the output
weights, d y_a / d W_1[k, i] = W_2[a, k] g_k x~_i and d y_a / d V[b, c] = [a == b] z_c
(V = (W_2, b_2, S), z = [h; 1; x]). Summed over outputs and samples,

    A_11[(k,i),(l,j)] = (W_2^T W_2)[k,l] * sum_s U_(k,i) U_(l,j)          E  = U U^T
    A_12[(k,i),(a,c)] = W_2[a,k]        * sum_s U_(k,i) z_c              F  = U Z^T
    A_22[(a,c),(b,d)] = [a == b]        * sum_s z_c z_d                  ZZ = Z Z^T
    (J^T r)_1[(k,i)]  = sum_a W_2[a,k] sum_s U_(k,i) r_a                  (in F)
    (J^T r)_2[(a,c)]  = sum_s r_a z_c,   r^T r                            (in ZZ)

All of it is in the Gram matrix G = W W^T, and only its lower triangle is computed, in
column panels G[s:, s:e] = W[s:] W[s:e]^T of ``PANEL`` columns (a GEMM each; the upper
triangle is then gathered from the lower one, so J^T J is symmetric to the bit). With n_W the
rows of W that costs sum over panels of (n_W - s)(e - s) multiply-adds per sample whatever
the number of outputs O, where the dense J^T J costs O P^2: 1 936 against 2 601 for the
paper's 3-10-1 (P = 51, n_W = 52), 4 464 against 31 827 for a 6-10-3 (n_W = 84).
Measured there (20 000 samples, one thread): the panel GEMMs take 0.69x the time of the
dense J^T J, forming U 0.2x, a forward pass (mostly its tanh) 0.22x.
"""
from __future__ import annotations

from types import SimpleNamespace

import torch

from accelcal.calib.network import MLP

# column width of the Gram panels: at 20 000 samples, one thread, the panelled W W^T of the
# paper's 3-10-1 (52 rows) took 1.25 ms against 1.48 for E = U U^T plus [F; ZZ] = W Z^T and
# 1.70 for a plain W W^T; of the 6-10-3 (84 rows) 2.64 against 3.94 (24 was the best width
# for both among multiples of 8, MKL's register block in float64)
PANEL = 24


class TwoLayerSums:
    """Forward passes and Kronecker-structured normal equations of a one-hidden-layer ``net``
    on inputs ``XT`` (n_in, n) and targets ``TT`` (n_out, n).

    When ``W`` for all n samples fits ``cache_bytes`` it spans them (one chunk), and after
    :meth:`sse` at p the normal equations at p need no second forward pass (LM and
    Gauss-Newton form them at exactly the trial point they accepted); otherwise it spans
    ``rows`` samples and the data go through it chunk by chunk.

    ``E`` (n, K): the drive indicators of :mod:`accelcal.calib.drive_offsets`, or None; with it
    :meth:`sse` also returns the per-drive residual sums R (K, O) and :meth:`normal_equations` the
    per-drive sums S (P, K, O) of the Jacobian's rows (eq. 2 there), both from one extra product
    W E per chunk: the rows of W are those of J up to the factors v.
    """

    def __init__(self, net: MLP, XT: torch.Tensor, TT: torch.Tensor, rows: int, cache_bytes: int,
                 E: torch.Tensor | None = None):
        if len(net.sizes) != 3:
            raise ValueError("structured normal equations need exactly one hidden layer")
        self.net, self.XT, self.TT, self.E = net, XT, TT, E
        I, H, O = net.sizes
        n, dev = XT.shape[1], XT.device
        self.trained_skip = net.skip and not net.fixed_skip
        self.nu = (I + 1) * H                      # rows of U = parameters of the first layer
        self.nz = H + 1 + (I if self.trained_skip else 0)
        self.K = self.nu + O * self.nz             # parameters the sums cover
        height = self.nu + self.nz + O
        self.keep = height * n * XT.element_size() <= cache_bytes
        width = n if self.keep else min(rows, n)
        self.bounds = [(s, min(s + width, n)) for s in range(0, n, width)]
        self.xt = torch.empty((I + 1, n), dtype=XT.dtype, device=dev)
        self.xt[:I] = XT.clamp(-1.0, 1.0) if net.clamp else XT
        self.xt[I] = 1.0
        self.W = torch.empty((height, width), dtype=XT.dtype, device=dev)
        self.W[self.nu + H] = 1.0
        if self.trained_skip and self.keep:
            self.W[self.nu + H + 1:self.nu + self.nz] = XT
        # the Gram matrix W W^T (its E, F, ZZ blocks), its lower triangle in column panels:
        # G[s:, s:e] = W[s:] W[s:e]^T skips most of the upper triangle a single W W^T computes
        self.G = XT.new_zeros((height, height))
        cuts = list(range(0, height, PANEL)) + [height]
        self._panels = [(self.G[s:, s:e], s, e) for s, e in zip(cuts[:-1], cuts[1:])]
        i = torch.arange(height)
        lo, hi = torch.maximum(i[:, None], i[None, :]), torch.minimum(i[:, None], i[None, :])
        self._sym = (lo * height + hi).to(dev)      # G from its lower triangle, in one gather
        # [W_1 | b_1] (H, I+1) gathered from p in one op; the unit k of each row of U
        self._w1b = torch.cat([torch.arange(H * I).view(H, I), H * I + torch.arange(H)[:, None]], 1).to(dev)
        self._unit = torch.cat([torch.arange(H).repeat_interleave(I), torch.arange(H)]).to(dev)
        self._o2 = self.nu                          # W_2 (O, H), then b_2 (O,), then S (O, I)
        nu, K, G = self.nu, self.K, self.G
        self._chunks: dict = {}
        if O == 1:   # J^T J and J^T r are blocks of G scaled by v = [W_2[0, k(row)]; 1 ...]
            self._v = XT.new_ones(K)
            self._v_u = self._v[:nu]
            self._sym_KK = self._sym[:K, :K].contiguous()
            self._G_Kr, self._G_rr = G[K, :K], G[K, K]   # row K of W is r (below the diagonal)
        else:        # parameter p sits at index inv[p] of the Kronecker order; K (a zero) for a fixed S
            inv = torch.full((net.n_params,), K, dtype=torch.long)
            inv[_kron_layout(net, self.nz)] = torch.arange(K)
            self._inv = inv.to(dev)
            self._Ak = XT.new_zeros((K + 1, K + 1))
            self._gk = XT.new_zeros(K + 1)
        self.state: torch.Tensor | None = None   # the parameters whose pass ``W`` holds (keep only)

    def _output_weights(self, p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """W_2 (O, H) and b_2 as a column (O, 1), views into p."""
        O, H, k = self.net.n_out, self.net.sizes[1], self._o2
        return p[k:k + O * H].view(O, H), p[k + O * H:k + O * H + O].view(O, 1)

    def _chunk(self, s: int, e: int) -> SimpleNamespace:
        """The views of the buffers for samples s:e, made once (each slice costs a few us, and an
        LM epoch would otherwise make some fifty)."""
        c = self._chunks.get((s, e))
        if c is None:
            I, H, O = self.net.sizes
            nu, nz = self.nu, self.nz
            W, x = self.W[:, :e - s], self.xt[:, s:e]
            U, z = W[:nu], W[nu:]
            g = U[H * I:]
            c = self._chunks[(s, e)] = SimpleNamespace(
                W=W, h=z[:H], r=z[nz:], r0=z[nz], zx=z[H + 1:nz], xt=x, ones=x[I:I + 1],
                g=g, g3=g[:, None, :], x3=x[None, :I, :], Ugx=U[:H * I].view(H, I, e - s),
                XT=self.XT[:, s:e], TT=self.TT[:, s:e], E=None if self.E is None else self.E[s:e],
                panels=[(Gp, W[a:], W[a:b].T) for Gp, a, b in self._panels])
        return c

    def _forward_chunk(self, p: torch.Tensor, W1b: torch.Tensor, c: SimpleNamespace) -> torch.Tensor:
        """Write h and r of one chunk into Z; return their r^T r (a 0-d tensor)."""
        W2, b2 = self._output_weights(p)
        h = torch.mm(W1b, c.xt, out=c.h).tanh_()
        r = torch.addmm(b2, W2, h, out=c.r)
        if self.net.skip:
            r.addmm_(self.net._trained_skip(p), c.XT)
        r.sub_(c.TT)
        if self.trained_skip and not self.keep:
            c.zx.copy_(c.XT)
        return torch.dot(c.r0, c.r0) if len(r) == 1 else sum(torch.dot(ra, ra) for ra in r)

    def sse(self, p: torch.Tensor) -> tuple[float, torch.Tensor | None]:
        """r^T r at p and the per-drive sums R (K, O) of r (None without ``E``); the pass is kept
        in ``W`` when it spans all samples."""
        W1b = torch.take(p, self._w1b)
        self.state = None
        total, R = 0.0, None
        for s, e in self.bounds:
            c = self._chunk(s, e)
            total = total + self._forward_chunk(p, W1b, c)
            if c.E is not None:
                R = (c.r @ c.E).T if R is None else R + (c.r @ c.E).T
        if self.keep:
            self.state = p.detach().clone()
        return float(total), R

    def normal_equations(self, p: torch.Tensor):
        """(J^T J, J^T r, r^T r, S, R) at p in the parameter layout (rows of a fixed skip's S are 0);
        S (P, K, O) and R (K, O) are the per-drive sums of the class docstring (None without ``E``)."""
        O = self.net.n_out
        fresh = not (self.keep and self.state is not None and torch.equal(self.state, p))
        W1b = torch.take(p, self._w1b) if fresh else None
        SW = None
        for n_chunk, (s, e) in enumerate(self.bounds):
            c = self._chunk(s, e)
            if fresh:
                self._forward_chunk(p, W1b, c)
            # U[HI + k] = g_k = 1 - h_k^2 (the bias rows, x~_I = 1), then U[kI + i] = g_k x_i
            torch.addcmul(c.ones, c.h, c.h, value=-1.0, out=c.g)
            torch.mul(c.g3, c.x3, out=c.Ugx)
            for (Gp, Wp, WpT) in c.panels:
                if n_chunk == 0:
                    torch.mm(Wp, WpT, out=Gp)
                else:
                    Gp.addmm_(Wp, WpT)
            if c.E is not None:
                SW = c.W @ c.E if SW is None else SW + c.W @ c.E
        if fresh and self.keep:
            self.state = p.detach().clone()
        A, grad = self._assemble(p) if O > 1 else self._assemble_one_output(p)
        k = self.nu + self.nz    # the rows of r
        sse = float(self._G_rr if O == 1 else self.G[k:, k:].diagonal().sum())
        if SW is None:
            return A, grad, sse, None, None
        return (A, grad, sse, *self._drive_sums(p, SW))

    def _drive_sums(self, p: torch.Tensor, SW: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """S (P, K, O) and R (K, O) from SW = W E (height, K): J's row for output a is
        [W_2[a, k] U; e_a (x) z] (module docstring), so its per-drive sums are those of W's rows
        times the same factors; R is the r rows of SW."""
        I, H, O = self.net.sizes
        nu, nz, K, P = self.nu, self.nz, self.K, self.net.n_params
        Kd = SW.shape[1]
        R = SW[nu + nz:nu + nz + O].T.contiguous()
        if O == 1:       # v as _assemble_one_output left it: W_2[0, k(row)] on the U rows, 1 on Z
            S = p.new_zeros((P, Kd, 1))
            S[:K, :, 0] = self._v[:, None] * SW[:K]
            return S, R
        W2, _ = self._output_weights(p)
        W2u = W2.T.index_select(0, self._unit)                       # (nu, O)
        Sk = p.new_zeros((K + 1, Kd, O))
        for a in range(O):
            Sk[:nu, :, a] = W2u[:, a:a + 1] * SW[:nu]
            Sk[nu + a * nz:nu + (a + 1) * nz, :, a] = SW[nu:nu + nz]
        return Sk.index_select(0, self._inv), R

    def _assemble_one_output(self, p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One output: J = [v_U * U; Z]^T row by row, so J^T J = (W W^T) * v v^T on its first K
        rows and columns, and J^T r = v * (W r^T), in the parameter order already."""
        K, P, v = self.K, self.net.n_params, self._v
        torch.index_select(p[self._o2:self._o2 + self.net.sizes[1]], 0, self._unit, out=self._v_u)   # W_2[0]
        if K == P:
            return torch.take(self.G, self._sym_KK).mul_(torch.outer(v, v)), torch.mul(self._G_Kr, v)
        A, grad = p.new_zeros((P, P)), p.new_zeros(P)      # a fixed skip's S: zero rows
        torch.mul(torch.take(self.G, self._sym_KK), torch.outer(v, v), out=A[:K, :K])
        torch.mul(self._G_Kr, v, out=grad[:K])
        return A, grad

    def _assemble(self, p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Several outputs: the blocks of the module docstring, written into a preallocated
        Kronecker-order matrix with one zero row and column at the end, then gathered into the
        parameter order in one pass (a fixed skip's parameters gather the zeros)."""
        I, H, O = self.net.sizes
        nz, nu, K = self.nz, self.nu, self.K
        G = torch.take(self.G, self._sym)
        E, F, ZZ = G[:nu, :nu], G[:nu, nu:], G[nu:, nu:]
        W2, _ = self._output_weights(p)
        W2u = W2.T.index_select(0, self._unit)                       # (nu, O): W_2[a, k(row)]
        Ak, gk = self._Ak, self._gk
        M = W2.T @ W2
        torch.mul(E, M.index_select(0, self._unit).index_select(1, self._unit), out=Ak[:nu, :nu])
        torch.mul(F[:, None, :nz], W2u[:, :, None], out=Ak[:nu, nu:K].view(nu, O, nz))
        Ak[nu:K, :nu] = Ak[:nu, nu:K].T
        for a in range(O):
            Ak[nu + a * nz:nu + (a + 1) * nz, nu + a * nz:nu + (a + 1) * nz] = ZZ[:nz, :nz]
        torch.sum(F[:, nz:] * W2u, -1, out=gk[:nu])
        gk[nu:K].view(O, nz).copy_(ZZ[nz:, :nz])
        inv = self._inv
        return Ak.index_select(0, inv).index_select(1, inv), gk.index_select(0, inv)


def _kron_layout(net: MLP, nz: int) -> torch.Tensor:
    """Parameter index of each Kronecker-order index [U rows ..., (a, c) ...]: the U rows are in
    the first layer's parameter order already; per output a, c runs over z = [h; 1; x], i.e.
    W_2[a, c], b_2[a], S[a, c - H - 1]."""
    I, H, O = net.sizes
    off2 = H * I + H
    offS = off2 + O * H + O
    second = [off2 + a * H + c if c < H else (off2 + O * H + a if c == H else offS + a * I + (c - H - 1))
              for a in range(O) for c in range(nz)]
    return torch.tensor(list(range(off2)) + second)
