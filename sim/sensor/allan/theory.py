"""The theory of a simulated unit: the Allan variance of every configured noise term.

:func:`theoretical_avar` gives white through the sensor's low-pass, Gauss-Markov, 1/f, random walk
and quantization, each from its generator's own closed form in :mod:`accelcal.sim.sensor.noise`;
independent terms add. :func:`code_positions` and :func:`rounding_check` decide where plain
rounding is additive and where the exact series of the rounded noise is needed.
"""
from __future__ import annotations

import math

import numpy as np

from accelcal.core.vocab import AXES
from accelcal.sim.sensor import noise
from accelcal.sim.sensor.chain import band_limit
from accelcal.sim.sensor.spec import G0

#: The noise terms of a simulated unit, in the order :func:`theoretical_avar` returns them.
TERMS = ("white", "gauss_markov", "flicker", "random_walk", "quantization")


# -- the configured model's curve -----------------------------------------------------------------
def chain_autocorr(spec, fs: float) -> np.ndarray | None:
    """Autocorrelation of the impulse response of the sensor's own linear chain at the ODR
    (:func:`accelcal.sim.sensor.chain.band_limit` on a unit impulse), which the white, Gauss-Markov and
    1/f noise pass through; ``None`` when the filter is off (plain sampling)."""
    if not spec.filter.enabled:
        return None
    n = 256
    while True:
        x = np.zeros((n, 3))
        x[1] = 1.0  # after a zero sample: band_limit starts its state in steady state on sample 0
        h = band_limit(spec, x, fs)[1:, 0]
        e = np.cumsum(h[::-1] ** 2)[::-1]  # energy from each lag to the end
        if e[n // 2] <= 1e-18 * e[0] or n >= 1 << 16:
            break
        n *= 2
    keep = int(np.searchsorted(-e, -1e-18 * e[0])) + 1
    return noise.impulse_autocorr(h[:keep])


def theoretical_avar(unit, m: np.ndarray, fs: float, positions=None) -> dict[str, np.ndarray]:
    """The Allan variance of every configured noise term of ``unit`` at rest, ``{term: (3, len(m))}``
    in (m/s^2)^2 (:data:`TERMS`): white, Gauss-Markov and 1/f through the sensor's low-pass
    (:func:`chain_autocorr`), random walk, and the output register's quantization. The noise is
    generated at the ODR after the decimating average (:mod:`accelcal.sim.sensor.chain`), so that
    average does not act on it. Vibration is off at rest (engine off).

    ``positions``: per axis, where the output sat in the code grid (in LSB, the slowly wandering
    offset before rounding: :func:`code_positions` of the record). With them, ``round``
    quantization is exact instead of additive: the autocovariance of the rounded white noise at
    each position (:func:`accelcal.sim.sensor.noise.autocov_rounded`), averaged over the positions, less
    the white term. It matters where the noise at the register spans few codes (the paper preset's
    12-bit ADC, 0.37 LSB: the additive model was 3-7 % off the estimate at taus with 7 000 to
    720 000 clusters, depending on the unit's offset); the slow terms are taken as unrounded."""
    spec = unit.spec
    m = np.asarray(m, dtype=np.int64)
    chain = chain_autocorr(spec, fs)
    out = {t: np.zeros((3, len(m))) for t in TERMS}
    fl = spec.flicker
    design = (noise.FlickerDesign(fl.tau_min_s, fl.tau_max_s, fl.poles_per_decade, fs)
              if np.any(unit.flicker_b > 0) else None)
    q = spec.quantization
    for i in range(3):
        if unit.n2[i] > 0:
            out["white"][i] = noise.avar_white(float(unit.n2[i]), m, fs, chain)
        if unit.gm_sigma[i] > 0:
            out["gauss_markov"][i] = noise.avar_gauss_markov(float(unit.gm_sigma[i]), float(unit.gm_tau[i]), m, fs,
                                                             chain)
        if design is not None and unit.flicker_b[i] > 0:
            out["flicker"][i] = design.avar(float(unit.flicker_b[i]), m, chain)
        if unit.rw_k[i] > 0:
            out["random_walk"][i] = noise.avar_random_walk(float(unit.rw_k[i]), m, fs)
        if q.enabled:
            lsb = q.lsb_mg * G0 * 1e-3
            if q.mode == "round" and positions is not None and unit.n2[i] > 0 and len(positions[i]):
                g0 = 1.0 if chain is None else float(chain[0])
                rho = np.ones(1) if chain is None else np.asarray(chain, dtype=float) / g0
                sd = float(unit.n2[i]) * math.sqrt(fs * g0) / lsb
                r = np.mean([noise.autocov_rounded(sd, float(mu), rho) for mu in positions[i]], axis=0)
                out["quantization"][i] = noise.avar_autocov(lsb * lsb * r, m) - out["white"][i]
            else:
                out["quantization"][i] = noise.avar_quantization(lsb, m, fs, q.mode)
    return out


#: Above this white-noise RMS at the register (LSB) rounding is additive to within
#: ``2 exp(-2 pi^2 s^2)`` = 1e-15 (:func:`rounding_check`), and the exact series, which sums over every
#: code the noise spans (25 000 for the tactical preset's 24-bit word), is not used.
EXACT_ROUNDING_MAX_LSB = 4.0


def code_positions(a_raw: np.ndarray, unit, fs: float, block_s: float = 1.0, n_max: int = 64) -> list[np.ndarray] | None:
    """Per axis, up to ``n_max`` quantiles of where the static output sat before rounding, in LSB:
    the 1-s block means of the record (the slow terms move the offset; the white noise averages out
    in a block), each corrected for the rounding's own bias at that position (E[round(mu + s Z)] is
    not mu when the noise spans few codes: fixed point of :func:`accelcal.sim.sensor.noise.mean_rounded`).
    None for a unit without ``round`` quantization; an empty array for an axis whose noise spans more
    than :data:`EXACT_ROUNDING_MAX_LSB` codes."""
    q = unit.spec.quantization
    if not q.enabled or q.mode != "round":
        return None
    lsb = q.lsb_mg * G0 * 1e-3
    chain = chain_autocorr(unit.spec, fs)
    g0 = 1.0 if chain is None else float(chain[0])
    b = max(1, int(round(block_s * fs)))
    nb = len(a_raw) // b
    if nb < 1:
        return None
    out = []
    for i in range(3):
        means = a_raw[:nb * b, i].reshape(nb, b).mean(axis=1) / lsb
        qs = np.quantile(means, (np.arange(min(n_max, nb)) + 0.5) / min(n_max, nb))
        sd = float(unit.n2[i]) * math.sqrt(fs * g0) / lsb
        if not 0 < sd <= EXACT_ROUNDING_MAX_LSB:   # the additive model is exact there: no positions needed
            out.append(np.zeros(0))
            continue
        mu = qs.copy()
        for _ in range(8):   # mean_rounded(mu) - mu is periodic and small: a contraction
            mu = qs - (np.array([noise.mean_rounded(sd, float(v)) for v in mu]) - mu)
        out.append(mu)
    return out


def rounding_check(unit, fs: float) -> list[dict | None]:
    """Per axis: how far the additive rounding model of :func:`accelcal.sim.sensor.noise.avar_quantization`
    can be off. Rounding adds white error of variance LSB^2/12, uncorrelated with the signal, only
    while the noise at the register spans several codes: for Gaussian noise of RMS ``s`` LSB the
    first harmonic of the quantizer's error is damped by ``exp(-2 pi^2 s^2)``, and the quantizer
    acts on everything slower as a gain ``1 + 2 sum_k (-1)^k exp(-2 pi^2 k^2 s^2) cos(2 pi k mu)``
    (Bussgang) that depends on where the slowly wandering offset ``mu`` sits between two codes.
    ``gain_bound = 2 exp(-2 pi^2 s^2)`` bounds that gain's departure from 1 (``s`` from the white
    noise after the low-pass, the fastest part): 4e-12 at s = 1.2 LSB, 0.13 at s = 0.37 LSB."""
    q = unit.spec.quantization
    if not q.enabled:
        return [None] * 3
    lsb = q.lsb_mg * G0 * 1e-3
    chain = chain_autocorr(unit.spec, fs)
    g0 = 1.0 if chain is None else float(chain[0])
    out = []
    for i in range(3):
        s = float(unit.n2[i]) * math.sqrt(fs * g0) / lsb
        out.append({"mode": q.mode, "lsb": lsb, "noise_rms_lsb": s,
                    "gain_bound": 2.0 * math.exp(-2.0 * math.pi ** 2 * s * s)})
    return out


def nominal_terms(unit) -> dict[str, dict]:
    """The unit's configured noise parameters per axis (SI; ``None`` where a term is off)."""
    q = unit.spec.quantization
    res = {}
    for i, ax in enumerate(AXES):
        res[ax] = {"N": float(unit.n2[i]) if unit.n2[i] > 0 else None,
                   "B": float(unit.flicker_b[i]) if unit.flicker_b[i] > 0 else None,
                   "K": float(unit.rw_k[i]) if unit.rw_k[i] > 0 else None,
                   "gm_sigma": float(unit.gm_sigma[i]) if unit.gm_sigma[i] > 0 else None,
                   "gm_tau": float(unit.gm_tau[i]) if unit.gm_sigma[i] > 0 else None,
                   "lsb": q.lsb_mg * G0 * 1e-3 if q.enabled else None,
                   "quantization_mode": q.mode if q.enabled else None}
    return res
