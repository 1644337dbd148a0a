"""The estimator: overlapping Allan deviation and its confidence (IEEE Std 952-1997, Annex C).

* :func:`overlapping_adev` -- overlapping Allan deviation from cumulative sums (vectorized).
* :func:`confidence_interval` -- chi-square interval of each point from its equivalent degrees of
  freedom (:func:`edf_mix`: NIST SP 1065's simple EDF formulas per power-law noise type, combined
  over the noise mix at that tau).

Units: ADEV in the signal's unit (m/s^2 for the accelerometer, rad/s for the gyro).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

from accelcal.core.errors import BadInput

#: The theoretical curve is compared where the estimate rests on at least this many
#: non-overlapping clusters of length tau (IEEE 952 C.1: K = n/m clusters).
MIN_CLUSTERS = 30


#: Two-sided level of every confidence interval reported.
CONFIDENCE = 0.95


CI_METHOD = ("chi-square interval with the EDF of the overlapping ADEV (NIST SP 1065 Table 5 formulas for "
             "white PM, white FM, flicker FM and random-walk FM, each term typed by its local slope; "
             "combined over the noise mix as 1/sqrt(edf) = sum share_i/sqrt(edf_i), exact for one type, "
             "conservative for a mix)")


@dataclass(frozen=True)
class AllanCurve:
    """Overlapping Allan deviation: ``tau`` (s), ``adev`` (signal unit), ``m`` cluster sizes,
    ``edf`` equivalent degrees of freedom (white-noise approximation, for weighting/bars)."""

    tau: np.ndarray
    adev: np.ndarray
    m: np.ndarray
    edf: np.ndarray
    n: int = 0  # number of rate samples the curve was computed from

    @property
    def clusters(self) -> np.ndarray:
        """Non-overlapping clusters of length tau in the record (IEEE 952 C.1's K = n / m)."""
        return self.n // self.m


def default_m(n: int, per_decade: int = 10, max_fraction: float = 0.25) -> np.ndarray:
    """Log-spaced cluster sizes from 1 to ``max_fraction * n`` samples."""
    top = max(1, int(n * max_fraction))
    m = np.unique(np.round(np.logspace(0, math.log10(top), max(2, int(per_decade * math.log10(top)) + 1))))
    return m.astype(np.int64)


def overlapping_adev(y: np.ndarray, fs: float, m: np.ndarray | None = None) -> AllanCurve:
    """Overlapping Allan deviation of rate samples ``y`` taken at ``fs`` Hz.

    With phase ``x_k = sum_{j<k} y_j / fs`` (``x_0 = 0``, n+1 points) and ``tau = m/fs``::

        sigma^2(tau) = sum_{i=0}^{n-2m} (x_{i+2m} - 2 x_{i+m} + x_i)^2 / (2 tau^2 (n + 1 - 2m))

    (IEEE 1139-2008 / Riley, *Handbook of Frequency Stability Analysis*, NIST SP 1065, eq. 14).
    The mean is removed first (the Allan variance ignores it) to keep the cumulative sum precise.
    """
    y = np.asarray(y, dtype=float)
    if y.ndim != 1 or len(y) < 8:
        raise BadInput(f"needs a 1-D series of at least 8 samples, got shape {y.shape}", source="allan")
    if not np.isfinite(y).all():
        raise BadInput("series has non-finite values", source="allan")
    n = len(y)
    x = np.concatenate([[0.0], np.cumsum(y - y.mean())]) / fs
    m = default_m(n) if m is None else np.asarray(m, dtype=np.int64)
    m = m[(m >= 1) & (2 * m <= n)]
    adev = np.empty(len(m))
    for j, mm in enumerate(m):
        d = x[2 * mm:] - 2.0 * x[mm:-mm] + x[: len(x) - 2 * mm]
        tau = mm / fs
        adev[j] = math.sqrt(float(np.dot(d, d)) / (2.0 * tau * tau * len(d)))
    edf = edf_table(m, n)[:, 1]
    return AllanCurve(tau=m / fs, adev=adev, m=m, edf=edf, n=n)


# -- confidence --------------------------------------------------------------------------------
#: Power-law types of :func:`edf_table`'s columns, by the log-log slope of their Allan variance.
EDF_SLOPES = (-2, -1, 0, 1)  # white PM, white FM, flicker FM, random-walk FM


def edf_table(m: np.ndarray, n: int) -> np.ndarray:
    """(len(m), 4) EDF of the overlapping Allan variance of ``n`` rate samples for white PM, white
    FM, flicker FM and random-walk FM noise (NIST SP 1065, Table 5; Howe, Allan & Barnes 1981),
    with ``N = n + 1`` phase points."""
    m = np.maximum(np.asarray(m, dtype=float), 1.0)
    npts = float(max(n, 8) + 1)
    wpm = (npts + 1) * (npts - 2 * m) / (2 * (npts - m))
    white = (3 * (npts - 1) / (2 * m) - 2 * (npts - 2) / npts) * 4 * m ** 2 / (4 * m ** 2 + 5)
    flicker = np.where(m == 1, 2 * (npts - 2) ** 2 / (2.3 * npts - 4.9), 5 * npts ** 2 / (4 * m * (npts + 3 * m)))
    rw = (npts - 2) / m * ((npts - 1) ** 2 - 3 * m * (npts - 1) + 4 * m ** 2) / (npts - 3) ** 2
    return np.maximum(np.stack([wpm, white, flicker, rw], axis=1), 1.0)


def edf_mix(terms: dict[str, np.ndarray], m: np.ndarray, n: int) -> np.ndarray:
    """EDF of the overlapping estimate for a mix of independent noise terms (Allan variances
    ``terms[name]`` at cluster sizes ``m``). Each term takes the EDF of the power-law type nearest
    its own local log-log slope there; the relative standard errors ``sqrt(2/edf)`` add weighted
    by the terms' shares of the variance (Cauchy-Schwarz: exact when one type dominates, an upper
    bound on the error of a mix)."""
    m = np.asarray(m, dtype=np.int64)
    table = edf_table(m, n)
    total = sum(terms.values()) if terms else np.zeros(len(m))
    inv_sqrt = np.zeros(len(m))
    lm = np.log(m.astype(float))
    for avar in terms.values():
        if not np.any(avar > 0):
            continue
        la = np.log(np.maximum(avar, 1e-300))
        slope = np.gradient(la, lm) if len(m) > 1 else np.zeros(1)
        col = np.abs(np.subtract.outer(slope, np.array(EDF_SLOPES))).argmin(axis=1)
        share = np.divide(avar, total, out=np.zeros(len(m)), where=total > 0)
        inv_sqrt += share / np.sqrt(table[np.arange(len(m)), col])
    return np.where(inv_sqrt > 0, 1.0 / np.maximum(inv_sqrt, 1e-300) ** 2, table[:, 1])


def confidence_interval(adev: np.ndarray, edf: np.ndarray, confidence: float = CONFIDENCE):
    """``(low, high)`` two-sided chi-square interval of Allan deviations ``adev`` with ``edf``
    degrees of freedom: ``adev sqrt(edf / chi2_{1-a/2}(edf)) .. adev sqrt(edf / chi2_{a/2}(edf))``
    (NIST SP 1065, eq. 45)."""
    a = 1.0 - confidence
    edf = np.asarray(edf, dtype=float)
    lo = np.asarray(adev) * np.sqrt(edf / stats.chi2.ppf(1 - a / 2, edf))
    hi = np.asarray(adev) * np.sqrt(edf / stats.chi2.ppf(a / 2, edf))
    return lo, hi
