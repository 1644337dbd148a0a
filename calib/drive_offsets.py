"""Per-drive (per-power-up) offsets: nuisance parameters beside the shared calibration map.

Each power-up of a MEMS part draws a new turn-on bias (datasheet "bias repeatability"). A map
fitted by least squares on K training drives of K power-ups without them fits the offset
differences between the drives as signal wherever an input tells the drives apart (temperature,
the paper's noise input, a slope on an axis whose excitation differs between drives). The model
of every trainer is therefore

    t_i = y(x_i; p) + o_{d(i)} + e_i,        sum_d o_d = 0   (effect coding, equal weight per power-up)

with one offset o_d per training drive d and per output (``d(i)``: the drive of row i). The
offsets are linear parameters, so they are eliminated exactly (variable projection: Golub &
Pereyra 1973, SIAM J. Numer. Anal. 10(2), eq. 2.4): for fixed p the best offsets are the
per-drive mean residuals, and what is left is the projected residual

    M r,  M = I - P_D + P_1,   (M r)_i = r_i - mean_{d(i)} r + mean r                         (1)

per output (P_D: projection on the drive indicators, P_1 on the constant, which the map's own
output bias carries). Because the offsets' columns of the Jacobian are indicators that do not
depend on p, Kaufman's approximation of the projected Jacobian is exact: J_M = M J, and

    J^T M J = J^T J - sum_{d,a} s_da s_da^T / n_d + sum_a s_a s_a^T / n,
    J^T M r = J^T r - sum_{d,a} s_da R_da / n_d + sum_a s_a R_a / n,                          (2)
    r^T M r = r^T r - sum_{d,a} R_da^2 / n_d + sum_a R_a^2 / n,

with s_da = sum_{i in d} dr_ia/dp (the indicator columns' block J^T D of the augmented normal
equations), R_da = sum_{i in d} r_ia, n_d the drive's rows and s_a, R_a the sums over all rows.
(2) is the Schur complement of the augmented matrix [[J^T J, J^T D], [D^T J, D^T D]] on the
offset block: an LM or Gauss-Newton step on p from (2) is the step on (p, o) with undamped
offsets (Levenberg-Marquardt on the augmented problem, indicator columns and all, without
forming them). For a linear map (``linear``, ``fir``, a residual network's fixed skip part) (1)
applied to the regressors and targets is the Frisch-Waugh-Lovell theorem: ordinary least
squares on the projected data gives the joint fit's slopes and intercept.

:class:`accelcal.calib.lsq.Problem` takes the drive labels and applies (2); :func:`within`
projects data for the closed forms. After a fit, :func:`offsets` reads the fitted o_d off the
training residuals, and the map's constant is moved from the row-weighted gauge of (1) to the
equal-weight one (``sum_d o_d = 0``): a new power-up's offset is best predicted by the mean of
the K power-ups seen, each counting once, which is also what ``floor_blind`` assumes.

A drive counts as one power-up; drives of the same unit and power-up (drive meta
``seeds.unit_seed`` and ``seeds.power_up``) share one offset; a recording without that
information is its own power-up.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch

from accelcal.calib.protocol import drive_name

#: contiguous blocks of each drive's residuals for the batch-means std of its offset (the residuals
#: are correlated in time: low-pass noise, slow bias drift; Law & Kelton, Simulation Modeling and
#: Analysis, sec. 9.5.3, batch means)
BATCHES = 10


def power_up_key(drive, index: int):
    """What identifies a drive's power-up: (unit, power-up) from its seeds where it has them, else the
    drive itself (a recording without power-up information is one power-up)."""
    key = drive.record.power_up           # (sensor name, unit seed, power-up) or None
    return ("drive", index) if key is None else ("power_up", *key)


def labels(drives: Sequence, parts) -> np.ndarray | None:
    """Row labels 0..K-1 (one per power-up, in order of first appearance) of the concatenated
    ``parts`` (:class:`accelcal.calib.protocol.Part`, empty ones skipped as ``concat`` does); None
    when all rows are of one power-up (nothing to separate: the fit is the plain one)."""
    keep = [p for p in parts if len(p.t)]
    keys = [power_up_key(drives[p.drive], p.drive) for p in keep]
    ids = {k: i for i, k in enumerate(groups(drives, parts))}
    if len(ids) < 2:
        return None
    return np.concatenate([np.full(len(p.t), ids[k], dtype=np.int64) for p, k in zip(keep, keys)])


def groups(drives: Sequence, parts) -> dict:
    """{power-up key: [drive indices]} of the non-empty ``parts``, in order of first appearance."""
    out: dict = {}
    for p in parts:
        if len(p.t):
            out.setdefault(power_up_key(drives[p.drive], p.drive), []).append(p.drive)
    return out


def within(a: np.ndarray | torch.Tensor, lab: np.ndarray | None):
    """(1) on the rows of ``a`` (n, q): each column less its drive's mean plus its overall mean."""
    if lab is None:
        return a
    if torch.is_tensor(a):
        E = indicator(lab, a.dtype, a.device)
        n_d = E.sum(0)
        return a - E @ ((E.T @ a) / n_d[:, None]) + a.mean(0, keepdim=True)
    a = np.asarray(a, dtype=np.float64)
    K = int(lab.max()) + 1
    sums = np.zeros((K, a.shape[1]))
    np.add.at(sums, lab, a)
    n_d = np.bincount(lab, minlength=K).astype(np.float64)
    return a - (sums / n_d[:, None])[lab] + a.mean(0, keepdims=True)


def indicator(lab: np.ndarray, dtype=torch.float64, device="cpu") -> torch.Tensor:
    """E (n, K): E[i, d] = 1 where row i is of drive d."""
    lab_t = torch.as_tensor(lab, dtype=torch.long, device=device)
    E = torch.zeros((len(lab), int(lab.max()) + 1), dtype=dtype, device=device)
    E[torch.arange(len(lab), device=device), lab_t] = 1.0
    return E


def project_sums(A: torch.Tensor | None, g: torch.Tensor | None, sse: float | None, s: torch.Tensor | None,
                 R: torch.Tensor | None, n_d: torch.Tensor):
    """(2): the projected J^T J, J^T r and r^T r from the plain ones and the per-drive sums
    ``s`` (P, K, O) of dr/dp and ``R`` (K, O) of r; any of them may be None (then left out)."""
    n = float(n_d.sum())
    if A is not None:
        sd = s / n_d.sqrt()[None, :, None]
        P = s.shape[0]
        sd2, sa = sd.reshape(P, -1), s.sum(1)
        A = A - sd2 @ sd2.T + (sa @ sa.T) / n
        A = 0.5 * (A + A.T)
    if g is not None:
        g = g - torch.einsum("pko,ko->p", s, R / n_d[:, None]) + s.sum(1) @ R.sum(0) / n
    if sse is not None:
        sse = float(sse - float((R * R / n_d[:, None]).sum()) + float((R.sum(0) ** 2).sum()) / n)
    return A, g, sse


@dataclass(frozen=True)
class Offsets:
    """The fitted per-drive offsets of one model, in output units (m/s^2)."""

    offset: np.ndarray      # (K, n_out): o_d in the equal-weight gauge, sum_d o_d = 0
    std: np.ndarray         # (K, n_out): std of o_d (noise part, plus the map's part once added)
    shift: np.ndarray       # (n_out,): what the map's constant moved by to reach that gauge
    rows: np.ndarray        # (K,): training rows per drive
    within: np.ndarray      # (n_out,): residual std about each drive's mean
    inflation: np.ndarray   # (n_out,): batch-means variance of a drive's mean over sigma^2 / n_d (>= 1)


def offsets(resid: np.ndarray, lab: np.ndarray) -> Offsets:
    """o_d from the training residuals ``resid`` = target - map (n, n_out) of rows labelled ``lab``:
    the per-drive mean m_d; the equal-weight mean of the m_d is the constant the map still lacks
    (``shift``), and o_d = m_d - shift. The noise part of each m_d's std is from :data:`BATCHES`
    batch means of that drive's residuals (correlated in time: sigma / sqrt(n_d) would be too
    small); :func:`with_map_part` adds what the map's own parameter error does to o_d."""
    K = int(lab.max()) + 1
    means, var_bm, rows, ss = [], [], [], 0.0
    for d in range(K):
        r = resid[lab == d]
        means.append(r.mean(0))
        b = np.stack([c.mean(0) for c in np.array_split(r, min(BATCHES, len(r))) if len(c)])
        var_bm.append(b.var(0, ddof=1) / len(b) if len(b) > 1 else np.full(r.shape[1], np.nan))
        rows.append(len(r))
        ss = ss + ((r - r.mean(0)) ** 2).sum(0)
    m, var_bm, rows = np.stack(means), np.stack(var_bm), np.asarray(rows)
    within = np.sqrt(ss / max(len(resid) - K, 1))
    naive = np.maximum(within ** 2, 1e-300)[None, :] / rows[:, None]
    inflation = np.maximum(np.nanmean(var_bm / naive, axis=0), 1.0)
    # o_d = m_d - mean_e m_e: var = (1 - 2/K) var m_d + sum_e var m_e / K^2 (independent drives)
    var_o = (1.0 - 2.0 / K) * var_bm + var_bm.sum(0) / K ** 2
    shift = m.mean(0)
    return Offsets(m - shift, np.sqrt(var_o), shift, rows, within, inflation)


def with_map_part(fit: Offsets, var: np.ndarray) -> Offsets:
    """``fit`` with the variance ``var`` (K, n_out) that the map's parameter uncertainty gives o_d
    (:func:`accelcal.calib.uncertainty.offset_map_var`) added to its std."""
    return Offsets(fit.offset, np.sqrt(fit.std ** 2 + var), fit.shift, fit.rows, fit.within, fit.inflation)


def summary(fit: Offsets, drives: Sequence, parts, axes: Sequence[str]) -> dict:
    """JSON-able record of the fitted offsets (``model.info["drive_offsets"]``): per power-up the
    fitted offset and its std, the turn-on estimate -o_d, and which of ``drives`` (indices) it holds
    (``members``). The unit's true turn-on beside it is the evaluation layer's to add
    (:func:`accelcal.evaluate.oracle.add_true_turn_on`): the calibrator does not know it."""
    members = list(groups(drives, parts).values())
    names = [" + ".join(drive_name(drives[i], i) for i in m) for m in members]
    return {"axes": list(axes), "drives": names, "members": [list(m) for m in members], "rows": fit.rows.tolist(),
            "offset": fit.offset.tolist(), "offset_std": fit.std.tolist(),
            "turn_on_est": (-fit.offset).tolist(),
            "shift": fit.shift.tolist(), "gauge": "equal weight per power-up (sum of offsets = 0)"}
