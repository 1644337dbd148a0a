"""The validation choice between a trained residual network and its own linear part.

A residual network (:class:`accelcal.calib.network.MLP` with a fixed skip ``S`` set by least squares,
:func:`accelcal.calib.network.init_output_lsq`) is its linear part -- exactly ``fir``, the affine fit on
the same inputs and rows (:mod:`accelcal.calib.fir`) -- plus what its hidden units add. Early stopping
keeps the weights of the best validation epoch, and any epoch whose validation error is lower by a hair
is "better": on the simulator's parts, whose nonlinear terms are small, the hidden units then fit the
training drive's own manoeuvre, and a test drive of another manoeuvre takes them where no training row
was (issue 37: LM / fir 1.54 over 5 weight seeds on adxl355, roundabout -> stop-and-go).

The rule: the network is kept when its validation RMSE is at least ``margin`` (a fraction) below its
linear part's, both on the same validation rows; otherwise the model IS its linear part (a network
without a hidden layer, ``sizes = (n_in, n_out)``, the same map ``fir`` returns, with the ``fir`` band).
This is model selection on held-out rows (hold-out validation, e.g. Hastie, Tibshirani, Friedman,
*The Elements of Statistical Learning*, 2nd ed., sec. 7.2 and 7.10) with a margin against choosing a
difference the validation rows cannot resolve: a margin of 2 % on RMSE is about 4 % on the mean square,
what a few hundred correlated validation rows resolve (a guess, measured by benchmarks/defaults.py,
not derived).
"""
from __future__ import annotations

import numpy as np
import torch

from accelcal.calib.lsq import Problem
from accelcal.calib.network import MLP, init_output_lsq

#: the fraction by which the network's validation RMSE must be below its linear part's to be kept
MARGIN = 0.02


def fir_params(X: torch.Tensor, T: torch.Tensor) -> torch.Tensor:
    """Flat weights of ``MLP((n_in, n_out))`` (W row-major, then b) = the least-squares fit of
    the targets ``T`` (n, n_out) on ``[1, X]`` (n, n_in), both normalized."""
    n_in, n_out = X.shape[1], T.shape[1]
    # the skip branch of init_output_lsq on a network whose only layer is then zeroed:
    # p = [W_L = 0, b_L, S], S and b_L being the residual network's fixed linear part
    with_skip = MLP((n_in, n_out), skip=True)
    p = init_output_lsq(with_skip, torch.zeros(with_skip.n_params, dtype=X.dtype, device=X.device), X, T)
    b = p[with_skip.n_layer_params - n_out:with_skip.n_layer_params]
    S = with_skip.skip_weights(p)
    return torch.cat([S.reshape(-1), b])


def val_rmse(net: MLP, p: torch.Tensor, val: Problem) -> float:
    """RMSE over every output of the validation rows, normalized units."""
    with torch.no_grad():
        e = net.forward(p, val.X) - val.T
    return float(torch.sqrt(torch.mean(e * e)))


def choose(net: MLP, params: np.ndarray, linear: np.ndarray, val: Problem | None,
           margin: float = MARGIN) -> tuple[bool, dict]:
    """Whether the residual network ``net`` with ``params`` loses to its linear part ``linear`` (the flat
    weights of ``MLP((n_in, n_out))``, :func:`fir_params`) on the validation rows:
    ``(use_linear, info)``. Without validation rows nothing is chosen (the network is kept)."""
    if val is None or val.n == 0:
        return False, {"chosen": "network", "why": "no validation rows"}
    lin_net = MLP((net.n_in, net.n_out))
    dtype = val.X.dtype
    r_net = val_rmse(net, torch.as_tensor(params, dtype=dtype, device=val.X.device), val)
    r_lin = val_rmse(lin_net, torch.as_tensor(linear, dtype=dtype, device=val.X.device), val)
    use_linear = not (r_net < (1.0 - margin) * r_lin)
    return use_linear, {"chosen": "linear part" if use_linear else "network", "margin": margin,
                        "val_rmse_network": r_net, "val_rmse_linear_part": r_lin}
