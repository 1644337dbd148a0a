"""The training envelope of a network's inputs, and what a network does outside it.

The envelope of each input is its range on the training rows, i.e. the MinMax normalization
fitted there (:class:`accelcal.calib.features.MinMax`: the envelope is [-1, 1] in normalized
units). On new data :func:`outside` says which rows have an input beyond it, by more than
:data:`MARGIN` of the half-span (a test drive of the same manoeuvres touches its training
drive's extremes to within a quantization step or two; a 1 % margin keeps those rows in and
counts what is really new: a harder brake, a rougher road).

The paper's white-noise input n(k) (:mod:`accelcal.calib.features`) is NOT checked: it is a
fresh standard-normal draw, not a measurement, and its range only grows with the number of
rows (about +/-3.7 over 6 000 rows, +/-4.4 over 100 000); a longer test drive would otherwise
be reported out of envelope for drawing a larger random number.

Outside the envelope a plain network (no skip connections: the ``paper`` features) would
evaluate saturating tanh units where no data constrained them. :func:`extend` makes it degrade
gracefully: its hidden layers see the input clipped to the envelope (:class:`accelcal.calib.network.MLP`
``clamp``) and the output continues from the envelope's edge along a least-squares slope ``L``
fitted on the training rows: y(z) = f(clip(z)) + L (z - clip(z)) in normalized units. Inside
the envelope nothing changes; the output is continuous at its edge and linear beyond it. The
residual networks (skip connections) already extrapolate along their fixed linear part and need
no extension.

``L`` is the static gain: the affine fit on the current raw samples a_o(k) alone, 0 on the
delayed taps a_o(k-1) and on n(k) (``calibrate``'s ``_extension_slope``). The full ``fir`` fit on
all taps was tried first: its tap weights are a filter (lag compensation) identified by the
dynamics inside the envelope, and beyond it they multiply the new drive's sample-to-sample
changes (measured: 3.37 and -2.46 on a_o(k), a_o(k-1) for a slalom-trained x). LM RMSE on x,
paper features, seeds 0-2, consumer unit 3 trained on highway seed 3: tested on highway seed 4
0.0144-0.0148 static vs 0.0145-0.0149 fir slope (raw 0.1191; 0.43-0.60 without any extension),
on brake seed 20 0.0123-0.0302 vs 0.0356-0.0457 (raw 0.0935; 2.05-2.84 without).
"""
from __future__ import annotations

import numpy as np

#: An input counts as outside the envelope beyond 1 + MARGIN in normalized units (module docstring).
MARGIN = 0.01


def checked_inputs(spec) -> np.ndarray:
    """Boolean mask over the spec's inputs (matrix order): those the envelope applies to
    (every input except the synthetic white-noise n(k), which comes first when present)."""
    mask = np.ones(spec.n_inputs, dtype=bool)
    if spec.noise:
        mask[0] = False
    return mask


def outside(Z: np.ndarray, checked: np.ndarray) -> np.ndarray:
    """(n, n_in) boolean: normalized input ``Z`` beyond the envelope by more than :data:`MARGIN`
    (unchecked inputs never)."""
    return (np.abs(np.asarray(Z)) > 1.0 + MARGIN) & np.asarray(checked, dtype=bool)[None, :]


def summary(Z: np.ndarray, checked: np.ndarray, names) -> dict:
    """``{"pct": % of rows with any checked input outside, "inputs": {name: % of rows}, "rows": (n,) bool}``
    (inputs with none outside left out; ``rows`` marks the rows outside, for the error there), for the
    JSON and the warning of ``accelcal apply``."""
    out = outside(Z, checked)
    n = max(len(out), 1)
    rows = out.any(axis=1)
    pct = 100.0 * float(rows.sum()) / n
    inputs = {str(c): 100.0 * float(k) / n for c, k in zip(names, out.sum(axis=0)) if k}
    return {"pct": pct, "inputs": inputs, "rows": rows}


def extend(y: np.ndarray, Z: np.ndarray, L: np.ndarray) -> np.ndarray:
    """``y + (Z - clip(Z, -1, 1)) L^T``: the linear continuation beyond the envelope (normalized units)."""
    Z = np.asarray(Z, dtype=np.float64)
    return y + (Z - np.clip(Z, -1.0, 1.0)) @ np.asarray(L, dtype=np.float64).T
