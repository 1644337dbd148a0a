"""Colored-noise generators for the MEMS accelerometer model (all vectorized, no per-sample Python).

Every generator takes an explicit ``numpy.random.Generator`` and returns a ``(n_axes, n)`` array
sampled at ``fs`` (Hz). Conventions (IEEE Std 952-1997, Annex C; Kasdin 1995 for the 1/f synthesis):

* PSDs here are **two-sided** (``S(f)`` for ``-fs/2 < f < fs/2``), the convention in which the
  Allan variance of white noise is ``sigma^2(tau) = S0 / tau`` (so IEEE's ``N = sqrt(S0)``).
  A datasheet's one-sided density ``D`` (the usual "ug/sqrt(Hz)" figure, RMS = D*sqrt(ENBW))
  is ``D = sqrt(2) * N``; :func:`two_sided_density` does that conversion.
* Discrete white noise with standard deviation ``sigma`` at rate ``fs`` has ``S0 = sigma^2 / fs``.

Beside each generator, its Allan variance (``avar_*``, :meth:`FlickerDesign.avar`): the exact
value for the *discrete* sequence generated here at cluster size ``m`` (``tau = m / fs``), from
the identity ``sigma^2(m) = (4 V(m) - V(2m)) / (2 m^2)`` with ``V(m)`` the variance of a sum of
``m`` consecutive samples (the overlapping estimator's expectation; Zhang, "Allan variance of
time series models for measurement data", Metrologia 45, 2008). Each reduces to its IEEE 952
continuous-time form as ``fs -> oo``. The stationary terms take ``chain``: the autocorrelation
of the impulse response of the linear filter they pass through (:func:`impulse_autocorr`), so
the low-pass's effect at short tau is exact, not approximated.
"""
from __future__ import annotations

import math

import numpy as np
from scipy import signal, stats

#: Allan-deviation floor of 1/f (flicker) noise is ``sqrt(2 ln 2 / pi) * B`` = 0.664 B (IEEE 952, C.2).
FLICKER_FLOOR = math.sqrt(2.0 * math.log(2.0) / math.pi)


def two_sided_density(density: np.ndarray, convention: str) -> np.ndarray:
    """Convert a noise density to the two-sided (Allan ``N``) convention.

    ``one-sided`` (datasheet): the density's square integrates over ``0..BW`` to the variance;
    the two-sided density is smaller by ``sqrt(2)``. ``two-sided`` (Kalibr, IEEE 952): unchanged.
    """
    d = np.asarray(density, dtype=float)
    return d / math.sqrt(2.0) if convention == "one-sided" else d


def white(n2: np.ndarray, n: int, fs: float, rng: np.random.Generator) -> np.ndarray:
    """White noise of two-sided density ``n2`` (per axis, unit/sqrt(Hz)): sigma = n2*sqrt(fs)."""
    n2 = np.asarray(n2, dtype=float)
    return (n2 * math.sqrt(fs))[:, None] * rng.standard_normal((len(n2), n))


def gauss_markov(sigma: np.ndarray, tau: np.ndarray, n: int, fs: float,
                 rng: np.random.Generator) -> np.ndarray:
    """First-order Gauss-Markov process, exact discretization, started in its stationary state.

    ``x[k] = phi x[k-1] + w[k]``, ``phi = exp(-1/(fs tau))``, ``var(w) = sigma^2 (1 - phi^2)``
    (Gelb, *Applied Optimal Estimation*, 1974, Table 3.8-1), so ``var(x) = sigma^2`` for all k.
    """
    sigma = np.asarray(sigma, dtype=float)
    tau = np.asarray(tau, dtype=float)
    m = len(sigma)
    w = rng.standard_normal((m, n))
    x0 = rng.standard_normal(m)
    out = np.empty((m, n))
    for i in range(m):
        phi = math.exp(-1.0 / (fs * tau[i]))
        q = sigma[i] * math.sqrt(max(1.0 - phi * phi, 0.0))
        out[i] = signal.lfilter([q], [1.0, -phi], w[i], zi=[phi * sigma[i] * x0[i]])[0]
    return out


def random_walk(k: np.ndarray, n: int, fs: float, rng: np.random.Generator) -> np.ndarray:
    """Bias random walk starting at 0: increments N(0, K^2/fs); Allan deviation K*sqrt(tau/3)."""
    k = np.asarray(k, dtype=float)
    steps = rng.standard_normal((len(k), n))
    steps *= (k / math.sqrt(fs))[:, None]
    return np.cumsum(steps, axis=1)


# -- Allan variance of each generator --------------------------------------------------------------
def impulse_autocorr(h: np.ndarray) -> np.ndarray:
    """One-sided autocorrelation ``g(l) = sum_j h_j h_{j+l}``, ``l = 0..len(h)-1``, of an impulse
    response: a white sequence of variance ``v`` through the filter has autocovariance ``v g(l)``."""
    h = np.asarray(h, dtype=float)
    return np.correlate(h, h, "full")[len(h) - 1:]


def avar_autocov(r: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Allan variance at cluster sizes ``m`` of a stationary sequence whose autocovariance is
    ``r[l]`` for ``l < len(r)`` and zero beyond: ``(4 V(m) - V(2m)) / (2 m^2)`` with
    ``V(m) = m r0 + 2 sum_{l=1}^{m-1} (m - l) r_l`` (module docstring)."""
    r = np.asarray(r, dtype=float)
    m = np.asarray(m, dtype=np.int64)
    lags = np.arange(1, len(r))
    c0 = np.concatenate([[0.0], np.cumsum(r[1:])])
    c1 = np.concatenate([[0.0], np.cumsum(lags * r[1:])])

    def v(mm):
        j = np.minimum(mm - 1, len(r) - 1)
        return mm * r[0] + 2.0 * (mm * c0[j] - c1[j])

    return (4.0 * v(m) - v(2 * m)) / (2.0 * m.astype(float) ** 2)


def _avar_ar1(var: float, a: float, m: np.ndarray) -> np.ndarray:
    """Exact Allan variance of a stationary AR(1) sequence ``x_k = phi x_{k-1} + w_k`` of variance
    ``var``, ``phi = exp(-a)``: ``var [m - 3 phi - m phi^2 + 4 phi^(m+1) - phi^(2m+1)] / (m^2 (1-phi)^2)``
    (Zhang 2008, AR(1)), evaluated as ``var [m u^2 + phi (2 (m u - e) - e^2)] / (m^2 u^2)`` with
    ``u = 1 - phi``, ``e = 1 - phi^m`` from ``expm1``, so that a pole of hours at 100 Hz
    (``u ~ 1e-6``) keeps ~10 significant digits."""
    mf = np.asarray(m, dtype=float)
    u = -math.expm1(-a)
    e = -np.expm1(-a * mf)
    phi = 1.0 - u
    return var * (mf * u * u + phi * (2.0 * (mf * u - e) - e * e)) / (mf * mf * u * u)


def _avar_ar1_chain(var: float, a: float, m: np.ndarray, chain: np.ndarray | None) -> np.ndarray:
    """:func:`_avar_ar1` (``phi = exp(-a)``) after a linear filter whose impulse response has the
    one-sided autocorrelation ``chain`` (``g(l)``, ``l < L``).

    The filtered autocovariance is ``R(l) = var sum_{|d|<L} g(|d|) phi^|l-d|``; from ``l = L - 1``
    on it is the pure exponential ``R(L) phi^(l-L)``. A fast pole is summed explicitly until it has
    died out (``phi^l < e^-40``); a slow one is split into an explicit part on ``l < L``
    (:func:`avar_autocov`) plus an AR(1) of variance ``R(L) phi^-L`` (closed form)."""
    if chain is None:
        return _avar_ar1(var, a, m)
    g = np.asarray(chain, dtype=float)
    big_l = len(g)
    fast = big_l + int(math.ceil(40.0 / a)) <= max(4 * big_l, 1 << 15)
    n_lag = big_l + int(math.ceil(40.0 / a)) if fast else big_l + 1
    k = np.arange(-(big_l - 1), n_lag + big_l - 1)  # lag values of the unfiltered covariance
    gg = np.concatenate([g[:0:-1], g])  # g(|d|), d = -(L-1) .. L-1
    r = var * np.convolve(np.exp(-a * np.abs(k)), gg, mode="valid")  # r[l], l = 0 .. n_lag-1
    if fast:
        return avar_autocov(r, m)
    amp = r[big_l] * math.exp(a * big_l)
    explicit = r[:big_l] - amp * np.exp(-a * np.arange(big_l))
    return avar_autocov(explicit, m) + _avar_ar1(amp, a, m)


def avar_white(n2: float, m: np.ndarray, fs: float, chain: np.ndarray | None = None) -> np.ndarray:
    """White noise of two-sided density ``n2`` at ``fs`` (:func:`white`): ``sigma^2 = N^2 / tau``
    (IEEE Std 952-1997, Annex C, random-walk term; exact for the discrete sequence). With
    ``chain``, after the filter: exact, lower at tau of a few filter time constants, ``N^2/tau``
    again beyond (the filter's DC gain is 1)."""
    m = np.asarray(m, dtype=np.int64)
    var = n2 * n2 * fs
    if chain is None:
        return var / m.astype(float)
    return avar_autocov(var * np.asarray(chain, dtype=float), m)


def avar_gauss_markov(sigma: float, tau_c: float, m: np.ndarray, fs: float,
                      chain: np.ndarray | None = None) -> np.ndarray:
    """First-order Gauss-Markov of variance ``sigma^2`` and correlation time ``tau_c``
    (:func:`gauss_markov`: an AR(1) sequence with ``phi = exp(-1/(fs tau_c))``), exact.

    Its continuous-time limit is IEEE 952's exponentially correlated noise (also El-Sheimy, Hou &
    Niu, IEEE TIM 57(1), 2008): ``(q_c T_c)^2 / tau [1 - T_c/(2 tau) (3 - 4 e^(-tau/T_c) +
    e^(-2 tau/T_c))]`` with ``T_c = tau_c`` and ``q_c^2 = 2 sigma^2 / tau_c`` (the driving white
    noise's PSD that gives the stationary variance ``sigma^2 = q_c^2 T_c / 2``)."""
    if sigma == 0:
        return np.zeros(len(np.asarray(m)))
    return _avar_ar1_chain(sigma * sigma, 1.0 / (fs * tau_c), m, chain)


def avar_gauss_markov_continuous(sigma: float, tau_c: float, tau: np.ndarray) -> np.ndarray:
    """The continuous-time closed form of :func:`avar_gauss_markov` (IEEE 952; El-Sheimy et al.
    2008), the parametrization check of the discrete one (``q_c^2 = 2 sigma^2 / tau_c``)."""
    tau = np.asarray(tau, dtype=float)
    qc2 = 2.0 * sigma * sigma / tau_c
    x = tau / tau_c
    return qc2 * tau_c ** 2 / tau * (1.0 - (3.0 - 4.0 * np.exp(-x) + np.exp(-2.0 * x)) / (2.0 * x))


def avar_random_walk(k: float, m: np.ndarray, fs: float) -> np.ndarray:
    """Random walk of :func:`random_walk` (increments ``N(0, K^2/fs)``): ``K^2 tau / 3`` (IEEE 952,
    rate random walk) plus the discrete-sampling term, exactly ``(K^2/fs) (2 m^2 + 1) / (6 m)``
    (the difference of two adjacent ``m``-means weighs increment ``l`` by ``min(l, 2m - l)/m``).
    The low-pass is left out: it changes this term by ``O((T_filter / tau)^2)``, where it is
    negligible beside white noise."""
    mf = np.asarray(m, dtype=float)
    return (k * k / fs) * (2.0 * mf * mf + 1.0) / (6.0 * mf)


def avar_quantization(lsb: float, m: np.ndarray, fs: float, mode: str) -> np.ndarray:
    """The output register's rounding (``sensor.quantize``), for a signal spanning several codes
    between samples (then the per-sample error is uniform, ``LSB^2/12``, and white).

    ``round``: the error is white at the ODR, so its Allan variance is white-like,
    ``LSB^2 / (12 m)`` = ``N_q^2 / tau`` with ``N_q = LSB / sqrt(12 fs)``: IEEE 952's
    quantization-noise form ``3 Q^2 / tau^2`` does NOT apply to it. ``error-feedback``: the
    output error is the first difference of a white residual ``rho_k`` (the running sum of the
    output tracks the input's within ``rho_k``), i.e. white noise of the integral, which is IEEE
    952's quantization noise: ``3 Q^2 / tau^2`` with velocity quantum ``Q = LSB / (fs sqrt(12))``
    (m/s), i.e. ``LSB^2 / (4 m^2)``."""
    mf = np.asarray(m, dtype=float)
    if mode == "round":
        return lsb * lsb / (12.0 * mf)
    if mode == "error-feedback":
        q = lsb / (fs * math.sqrt(12.0))
        return 3.0 * q * q / (mf / fs) ** 2
    raise ValueError(f"unknown quantization mode {mode!r}")


def rounded_moments(s: float, mu: float, k_span: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Codes ``k`` and probabilities of ``round(mu + s Z)``, Z ~ N(0, 1) (``mu``, ``s`` in LSB)."""
    centre = int(round(mu))
    span = max(k_span, int(math.ceil(8.0 * s)) + 2)
    k = np.arange(centre - span, centre + span + 1, dtype=float)
    cdf = stats.norm.cdf((np.append(k - 0.5, k[-1] + 0.5) - mu) / s)
    return k, np.diff(cdf)


def mean_rounded(s: float, mu: float) -> float:
    """E[round(mu + s Z)] in LSB: ``mu`` itself once the noise spans a few codes, off by up to
    ``exp(-2 pi^2 s^2) / pi`` LSB below that (the first Fourier term of the rounding error)."""
    k, p = rounded_moments(s, mu)
    return float(k @ p)


def autocov_rounded(s: float, mu: float, rho: np.ndarray, n_terms: int = 400) -> np.ndarray:
    """Autocovariance (LSB^2) of ``y_l = round(mu + s z_l)`` for a stationary unit Gaussian sequence
    ``z`` with correlation ``rho[l]`` (``rho[0] = 1``): the output register of a unit at rest, whose
    noise at the register spans few codes (Mehler's expansion of the bivariate normal density,
    E[g(z_0) g(z_l)] - E[g]^2 = sum_{n >= 1} n! a_n^2 rho_l^n with a_n = E[g He_n] / n!, and for the
    staircase g = round(mu + s .) Stein's identity E[g He_n] = sum_t phi(t) He_{n-1}(t) over its
    unit jumps at t = (k + 1/2 - mu) / s; Papoulis, Probability, Random Variables and Stochastic
    Processes, sec. 9-4 on memoryless nonlinearities). Lag 0 is the exact variance of the codes.
    The additive model (white LSB^2/12 beside the input, :func:`avar_quantization`) is its limit
    for s of a few LSB."""
    rho = np.asarray(rho, dtype=float)
    k, p = rounded_moments(s, mu)
    t = (k[:-1] + 0.5 - mu) / s               # the staircase's jumps between codes k and k+1
    phi = stats.norm.pdf(t)
    # orthonormal Hermite functions h_n = He_n / sqrt(n!) by their three-term recurrence
    h_prev, h = np.zeros_like(t), np.ones_like(t)
    c = np.empty(n_terms)
    for n in range(1, n_terms + 1):           # c_n = n! a_n^2 = (sum phi h_{n-1})^2 / n
        c[n - 1] = float(phi @ h) ** 2 / n
        h_prev, h = h, (t * h - math.sqrt(n - 1) * h_prev) / math.sqrt(n)
    out = np.empty(len(rho))
    powers = np.arange(1, n_terms + 1)
    for lag in range(len(rho)):
        out[lag] = float(c @ np.power(rho[lag], powers)) if lag else 0.0
    mean = float(k @ p)
    out[0] = float((k - mean) ** 2 @ p)
    return out


class FlickerDesign:
    """1/f (flicker) noise as a sum of first-order Gauss-Markov processes spread over decades.

    The analog prototype ``H(s) = prod_j (s + z_j) / prod_i (s + p_i)`` with poles
    ``p_i = 1/T_i`` log-spaced over ``[1/tau_max, 1/tau_min]`` and zeros at the geometric
    midpoints has ``|H|^2 ~ 1/f`` between its extreme poles (Keshner 1982; Kasdin 1995, sec. IV).
    Its partial-fraction expansion is a sum of Gauss-Markov processes driven by one white
    sequence, discretized by impulse invariance. The gain is fitted (least squares in log PSD
    over the band) to the IEEE 952 flicker PSD ``S(f) = B^2 / (2 pi f)`` (two-sided), whose
    Allan deviation is the flat floor ``0.664 B``. Below ``1/(2 pi tau_max)`` the PSD flattens
    (finite variance), above ``1/(2 pi tau_min)`` it falls as ``1/f^2``, so it adds nothing to
    the white-noise read-off.
    """

    def __init__(self, tau_min: float, tau_max: float, per_decade: int, fs: float):
        decades = math.log10(tau_max / tau_min)
        n_poles = max(2, int(math.ceil(decades * per_decade)) + 1)
        taus = np.geomspace(tau_max, tau_min, n_poles)
        p = 1.0 / taus  # rad/s, increasing
        z = np.sqrt(p[:-1] * p[1:])
        resid = np.empty(n_poles)
        for i in range(n_poles):
            others = np.delete(p, i)
            resid[i] = np.prod(z - p[i]) / np.prod(others - p[i])
        self.taus = taus
        self.phi = np.exp(-p / fs)
        self.fs = fs
        coef = resid / fs  # impulse invariance: h[n] = h(n/fs)/fs
        # Fit |H|^2/fs to B^2/(2 pi f) with B = 1 over the flat band (log grid).
        f_lo, f_hi = 1.0 / (2 * math.pi * tau_max), 1.0 / (2 * math.pi * tau_min)
        f = np.geomspace(f_lo * 2, f_hi / 2, 64) if f_hi / f_lo > 8 else np.array([math.sqrt(f_lo * f_hi)])
        h = self._response(coef, f)
        target = 1.0 / (2 * math.pi * f)
        g2 = math.exp(np.mean(np.log(target / (np.abs(h) ** 2 / fs))))
        self.coef = coef * math.sqrt(g2)
        # Stationary covariance of the pole states driven by unit-variance white noise.
        self.state_cov = 1.0 / (1.0 - np.outer(self.phi, self.phi))

    def _response(self, coef: np.ndarray, f: np.ndarray) -> np.ndarray:
        zinv = np.exp(-2j * math.pi * np.asarray(f) / self.fs)
        return np.sum(coef[:, None] / (1.0 - self.phi[:, None] * zinv[None, :]), axis=0)

    def pole_variances(self) -> np.ndarray:
        """``a_i`` with autocovariance ``R(l) = sum_i a_i phi_i^|l|`` for ``b = 1``: the poles share
        one driving sequence, so ``a_i = c_i sum_j c_j / (1 - phi_i phi_j)`` (the cross terms
        included), not ``c_i^2 / (1 - phi_i^2)``."""
        return self.coef * (self.state_cov @ self.coef)

    def avar(self, b: float, m: np.ndarray, chain: np.ndarray | None = None) -> np.ndarray:
        """Exact Allan variance of :meth:`generate`'s output for coefficient ``b`` at cluster sizes
        ``m``: the sum of the poles' AR(1) curves with the weights of :meth:`pole_variances`. It
        is ``(0.664 b)^2`` (IEEE 952's flicker floor) only well inside ``[tau_min, tau_max]``, with
        the ripple of ``poles_per_decade``; it falls outside the band."""
        out = np.zeros(len(np.asarray(m)))
        if b == 0:
            return out
        for a_i, phi in zip(self.pole_variances(), self.phi):
            out += _avar_ar1_chain(b * b * a_i, -math.log(phi), m, chain)
        return out

    def psd(self, f: np.ndarray, b: float = 1.0) -> np.ndarray:
        """Two-sided PSD of the synthesized process for coefficient ``b`` (unit^2/Hz)."""
        return b * b * np.abs(self._response(self.coef, f)) ** 2 / self.fs

    def generate(self, b: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
        """``(len(b), n)`` flicker noise with coefficients ``b`` (per axis), stationary from k = 0."""
        b = np.asarray(b, dtype=float)
        m, k = len(b), len(self.phi)
        w = rng.standard_normal((m, n))
        # Initial pole states ~ N(0, state_cov): eigh is robust for this near-singular matrix.
        vals, vecs = np.linalg.eigh(self.state_cov)
        root = vecs * np.sqrt(np.clip(vals, 0.0, None))
        x0 = rng.standard_normal((m, k)) @ root.T  # (m, k)
        out = np.zeros((m, n))
        for i in range(k):
            # b = [coef] folds the pole's weight into the filter: one pass, no temporary.
            zi = (self.coef[i] * self.phi[i] * x0[:, i])[:, None]
            out += signal.lfilter([self.coef[i]], [1.0, -self.phi[i]], w, axis=1, zi=zi)[0]
        out *= b[:, None]
        return out


def psd_noise(psd_two_sided, n: int, fs: float, m: int, rng: np.random.Generator) -> np.ndarray:
    """Stationary Gaussian noise with a given two-sided PSD, by spectral synthesis (irfft).

    ``psd_two_sided(f) -> (m, len(f))`` in unit^2/Hz for ``f >= 0``. Each rfft bin gets a complex
    Gaussian with ``E|X_j|^2 = n fs S(f_j)`` (numpy's unnormalized forward FFT), so the variance
    of the result is ``sum_j S(f_j) fs/n ~ integral S df`` (Percival & Walden 1993, sec. 7.9).
    """
    f = np.fft.rfftfreq(n, d=1.0 / fs)
    s = np.asarray(psd_two_sided(f), dtype=float).reshape(m, len(f))
    z = rng.standard_normal((m, len(f), 2))
    amp = np.sqrt(n * fs * s / 2.0)
    spec = amp * (z[..., 0] + 1j * z[..., 1])
    spec[:, 0] = np.sqrt(n * fs * s[:, 0]) * z[:, 0, 0]
    if n % 2 == 0:
        spec[:, -1] = np.sqrt(n * fs * s[:, -1]) * z[:, -1, 0]
    return np.fft.irfft(spec, n=n, axis=1)


def boxcar_gain2(f: np.ndarray, m: int, fs_in: float) -> np.ndarray:
    """``|H(f)|^2`` of the M-sample moving average at input rate ``fs_in`` (Dirichlet kernel)."""
    x = np.pi * np.asarray(f) / fs_in
    with np.errstate(invalid="ignore", divide="ignore"):
        h = np.where(np.abs(np.sin(x)) < 1e-12, 1.0, np.sin(m * x) / (m * np.sin(x)))
    return h * h
