"""Spread of a figure over repeats: mean, standard deviation, a 95 % confidence interval, win rates.

A figure from one seed is an anecdote; every repeated evaluation (``calibrate --repeat``,
``accelcal paper``, stress cells over seeds, the demo) reports it through :func:`summarize`, and
pairwise claims ("LM beats Newton") through :func:`win_rate`, so that the tables agree on what
``0.0185 +/- 0.0012`` means: the mean and the half-width of its 95 % confidence interval.
"""
from __future__ import annotations

import math
from typing import Iterable, Sequence

import numpy as np
from scipy import stats as _st


def summarize(values: Iterable[float | None]) -> dict:
    """``{"n", "mean", "std", "ci95", "min", "max"}`` of the finite values.

    ``std`` is the sample standard deviation (ddof 1); ``ci95`` the half-width of the 95 %
    confidence interval of the mean from Student's t with n - 1 degrees of freedom,
    t_{0.975, n-1} s / sqrt(n) (Student 1908; the usual interval for a mean of independent repeats
    whose variance is estimated from them). With one value both are None: one repeat has no spread.
    None and non-finite values (a row a trainer could not fill) are left out and counted in ``n_missing``.
    """
    vals = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    n_missing = sum(1 for v in values if v is None or not math.isfinite(float(v))) \
        if isinstance(values, Sequence) else None
    out = {"n": len(vals), "mean": None, "std": None, "ci95": None, "min": None, "max": None}
    if n_missing:
        out["n_missing"] = n_missing
    if not vals:
        return out
    a = np.asarray(vals)
    # shifted data (Chan, Golub & LeVeque 1983, "Algorithms for computing the sample variance"):
    # about the first value, so repeats that agree to the bit (a closed-form trainer) have exactly
    # their value as mean and 0 as spread, where sum/n can round off the value and leave 1e-18
    d = a - a[0]
    out.update(mean=float(a[0] + d.mean()), min=float(a.min()), max=float(a.max()))
    if len(a) > 1:
        s = float(d.std(ddof=1))
        out["std"] = s
        out["ci95"] = float(_st.t.ppf(0.975, len(a) - 1) * s / math.sqrt(len(a)))
    return out


def win_rate(a: Sequence[float | None], b: Sequence[float | None]) -> dict:
    """How often ``a`` is lower than ``b`` over paired repeats (lower = better, e.g. RMSE).

    ``{"wins", "ties", "losses", "n", "rate"}``; ``rate`` = (wins + ties / 2) / n over the pairs
    where both are finite (None when there is none). Ties are exact equality: two trainers that
    stopped at the same weights.
    """
    if len(a) != len(b):
        raise ValueError(f"win_rate needs paired values, got {len(a)} and {len(b)}")
    pairs = [(float(x), float(y)) for x, y in zip(a, b)
             if x is not None and y is not None and math.isfinite(float(x)) and math.isfinite(float(y))]
    wins = sum(x < y for x, y in pairs)
    ties = sum(x == y for x, y in pairs)
    n = len(pairs)
    return {"wins": wins, "ties": ties, "losses": n - wins - ties, "n": n,
            "rate": (wins + 0.5 * ties) / n if n else None}


def fmt(summary: dict, digits: int = 4) -> str:
    """``0.0185 +/- 0.0012`` (mean +/- ci95), ``0.0185`` for one repeat, ``-`` for none."""
    m, ci = summary.get("mean"), summary.get("ci95")
    if m is None:
        return "-"
    return f"{m:.{digits}f}" if ci is None else f"{m:.{digits}f} +/- {ci:.{digits}f}"
