"""N, B and K from an Allan curve.

:func:`fit_nbk` -- read-off of the white-noise density ``N`` (the slope -1/2 line at tau = 1 s),
bias instability ``B`` (flat floor / 0.664) and random walk ``K`` (the slope +1/2 line at
tau = 3 s), by a joint weighted non-negative least-squares fit of the three-term Allan variance
``sigma^2(tau) = N^2/tau + (2 ln2/pi) B^2 + K^2 tau/3`` (IEEE 952 Annex C; El-Sheimy, Hou & Niu,
IEEE TIM 57(1), 2008), plus the classic tangent-line read-offs (:func:`slope_readoff`);
:func:`nbk_intervals` gives their confidence intervals.

Units: ``N`` in m/s^2/sqrt(Hz) two-sided (= m/s/sqrt(s); a datasheet one-sided density is
sqrt(2) N), ``B`` in m/s^2, ``K`` in m/s^2/sqrt(s) (= m/s^2 sqrt(Hz)).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats
from scipy.optimize import nnls

from accelcal.core.errors import BadInput
from accelcal.core.progress import progress
from accelcal.sim.sensor.allan.estimator import CONFIDENCE, AllanCurve, default_m, edf_table, overlapping_adev
from accelcal.sim.sensor import noise
from accelcal.sim.sensor.noise import FLICKER_FLOOR

NBK_CI_METHOD = ("the same fit on 24 simulated records of the fitted N/B/K model (same length, at fs/d "
                 "with d samples per fit tau_min); interval x / (mean ratio +- z sd ratio), normal quantile z")


# -- N, B, K -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class NBKFit:
    """Joint fit result (SI, see module docstring) and its quality.

    ``rms_log_residual``: RMS of ln(adev_model / adev) over the fitted points (0.05 = 5 %);
    ``r2_log``: coefficient of determination of log adev; ``slope`` holds the classic tangent
    read-offs (``None`` where the curve has no segment of that slope).
    """

    N: float
    B: float
    K: float
    tau_range: tuple[float, float]
    n_points: int
    rms_log_residual: float
    r2_log: float
    slope: dict

    def model(self, tau: np.ndarray) -> np.ndarray:
        return np.sqrt(sum(self.terms(tau).values()))

    def terms(self, tau: np.ndarray) -> dict[str, np.ndarray]:
        """The fitted model's Allan variance per term (white, flicker, random walk)."""
        tau = np.asarray(tau, dtype=float)
        return {"white": self.N ** 2 / tau, "flicker": np.full(tau.shape, (FLICKER_FLOOR * self.B) ** 2),
                "random_walk": self.K ** 2 * tau / 3.0}

    def to_dict(self) -> dict:
        return {"N": self.N, "B": self.B, "K": self.K, "tau_range": list(self.tau_range),
                "n_points": self.n_points, "rms_log_residual": self.rms_log_residual,
                "r2_log": self.r2_log, "slope_readoff": self.slope}


def fit_nbk(curve: AllanCurve, tau_min: float | None = None, tau_max: float | None = None) -> NBKFit:
    """Fit ``N, B, K`` to an Allan curve (iteratively reweighted NNLS on relative residuals).

    The weights are ``sqrt(edf/2) / sigma^2_model`` (the relative standard error of the AVAR
    estimate is ``sqrt(2/edf)``), re-evaluated with the model so that low noisy points do not
    pull the fit down; the edf at each tau is that of the noise mix the model predicts there
    (white, flicker and random-walk edf combined by their shares of the variance). Default
    range: tau from 0.1 s (above the anti-alias filter's memory) to the largest tau with edf >= 3.
    A noiseless series (all-zero Allan deviation, e.g. the ``ideal`` preset) gives N = B = K = 0.
    """
    tau, avar, edf = curve.tau, curve.adev ** 2, curve.edf
    if len(avar) and np.all(avar == 0):
        return NBKFit(N=0.0, B=0.0, K=0.0, tau_range=(float(tau[0]), float(tau[-1])), n_points=len(tau),
                      rms_log_residual=0.0, r2_log=1.0, slope={"N": None, "B": None, "K": None})
    lo = 0.1 if tau_min is None else tau_min
    hi = tau[edf >= 3].max() if tau_max is None and (edf >= 3).any() else (tau_max or tau.max())
    # a relative margin: a rate read back from a time column (1/median step) is ~1e-15 off
    sel = (tau >= lo * (1 - 1e-9)) & (tau <= hi * (1 + 1e-9)) & (avar > 0)
    if sel.sum() < 3:
        raise BadInput(f"too few Allan points in tau range [{lo:g}, {hi:g}] s to fit N, B, K", source="allan")
    t, a, e = tau[sel], avar[sel], edf[sel]
    design = np.stack([1.0 / t, np.full_like(t, FLICKER_FLOOR ** 2), t / 3.0], axis=1)
    n_samples = int(curve.n) if curve.n else int(np.max(curve.m) * 4)
    edf_types = edf_table(curve.m[sel], n_samples)[:, 1:]
    ref = a.copy()
    coef = np.zeros(3)
    for it in range(6):
        if it and coef.any():  # edf of the mix the model predicts at each tau (harmonic mean weighted by share)
            share = design * coef[None, :] / ref[:, None]
            e = 1.0 / np.sum(share / edf_types, axis=1)
        w = np.sqrt(e / 2.0) / ref
        coef, _ = nnls(design * w[:, None], a * w)
        ref = np.maximum(design @ coef, 1e-300)
    n2, b2, k2 = coef
    fitted = np.sqrt(design @ coef)
    ok = fitted > 0
    res = np.log(fitted[ok] / np.sqrt(a[ok]))
    la = np.log(np.sqrt(a))
    ss_tot = float(np.sum((la - la.mean()) ** 2))
    r2 = 1.0 - float(np.sum(res ** 2)) / ss_tot if ss_tot > 0 else 1.0
    return NBKFit(N=math.sqrt(n2), B=math.sqrt(b2), K=math.sqrt(k2), tau_range=(float(t[0]), float(t[-1])),
                  n_points=int(sel.sum()), rms_log_residual=float(np.sqrt(np.mean(res ** 2))), r2_log=r2,
                  slope=slope_readoff(curve))


def slope_readoff(curve: AllanCurve) -> dict:
    """Classic IEEE 952 tangent read-offs from the local log-log slope of the curve.

    N: the point whose slope is closest to -1/2 (left of the minimum), line extended to tau = 1 s;
    B: minimum / 0.664; K: the point whose slope is closest to +1/2 (right of the minimum), line
    read at tau = 3 s. Each comes with the local slope found (how well the segment is resolved).
    """
    lt, la = np.log(curve.tau), np.log(curve.adev)
    if len(lt) < 3:
        return {"N": None, "B": None, "K": None}
    slope = np.gradient(la, lt)
    i_min = int(np.argmin(curve.adev))
    out: dict = {"B": float(curve.adev[i_min] / FLICKER_FLOOR), "B_tau": float(curve.tau[i_min])}
    left = np.arange(0, i_min + 1)
    right = np.arange(i_min, len(lt))
    i = left[np.argmin(np.abs(slope[left] + 0.5))]
    out["N"] = float(curve.adev[i] * math.sqrt(curve.tau[i]))
    out["N_slope"] = float(slope[i])
    if len(right) > 1:
        j = right[np.argmin(np.abs(slope[right] - 0.5))]
        out["K"] = float(curve.adev[j] * math.sqrt(3.0 / curve.tau[j]))
        out["K_slope"] = float(slope[j])
    else:
        out["K"], out["K_slope"] = None, None
    return out


def nbk_intervals(fit: NBKFit, n: int, fs: float, confidence: float = CONFIDENCE, replicates: int = 24,
                  seed: int = 0) -> dict[str, list[float | None]]:
    """Confidence intervals of the fitted ``N, B, K`` (:data:`NBK_CI_METHOD`).

    The read-off's error is that of a fit over correlated Allan points, which no closed form
    captures, so it is simulated: ``replicates`` records of the fitted model (white ``N``, 1/f
    ``B`` by spectral synthesis, random walk ``K``) of the same length, at ``fs / d`` where
    ``d`` samples span the fit's shortest tau (block means of white noise keep its density, so
    the fitted taus see the same process), each fitted over the same tau range. With ``r`` the
    ratios replicate / model (mean ``r_m``, standard deviation ``s``), the interval of a term
    ``x`` is ``x / (r_m +- z s)`` (``z`` the normal quantile; no upper bound where ``r_m - z s
    <= 0``); a term fitted as 0 gets ``[0, mean + z s]`` of its replicates. Deterministic.
    """
    d = max(1, int(math.floor(fit.tau_range[0] * fs + 1e-9)))
    fs_d, n_d = fs / d, n // d
    truth = {"N": fit.N, "B": fit.B, "K": fit.K}
    if n_d < 16 or not any(truth.values()):
        return {k: [v, v] for k, v in truth.items()}
    rng = np.random.default_rng(np.random.SeedSequence([0x4E424B43, int(seed), int(n), int(round(fs * 1e6))]))
    m = default_m(n_d)
    lo_t, hi_t = fit.tau_range[0] * (1 - 1e-9), fit.tau_range[1] * (1 + 1e-9)
    b = fit.B

    def flicker_psd(f):
        return np.where(f > 0, b * b / (2.0 * math.pi * np.maximum(f, 1e-300)), 0.0)[None, :]

    reps = {k: [] for k in truth}
    for _ in progress(range(replicates), total=replicates, desc="Allan intervals", unit="replicate"):
        y = fit.N * math.sqrt(fs_d) * rng.standard_normal(n_d)
        y += np.cumsum(rng.standard_normal(n_d)) * (fit.K / math.sqrt(fs_d))
        if b > 0:
            y += noise.psd_noise(flicker_psd, n_d, fs_d, 1, rng)[0]
        try:
            r = fit_nbk(overlapping_adev(y, fs_d, m), tau_min=lo_t, tau_max=hi_t)
        except BadInput:  # too few points at this length: no interval from it
            continue
        for k in truth:
            reps[k].append(getattr(r, k))
    z = float(stats.norm.ppf(0.5 + confidence / 2.0))
    out = {}
    for k, x in truth.items():
        v = np.asarray(reps[k])
        if len(v) < 4:
            out[k] = [None, None]
        elif x > 0:
            r_m, s = float(np.mean(v / x)), float(np.std(v / x, ddof=1))
            out[k] = [x / (r_m + z * s), x / (r_m - z * s) if r_m - z * s > 0 else None]
        else:
            out[k] = [0.0, float(np.mean(v) + z * np.std(v, ddof=1))]
    return out
