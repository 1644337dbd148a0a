"""The road under a scenario: grade and banking profiles, ISO 8608 roughness, the analytic quarter car.

A scenario's ``[road]`` table (:mod:`accelcal.sim.path.scenario_spec`) becomes a frozen :class:`RoadSpec`;
:func:`realise` turns it into the :class:`RoadProfile` of one drive (the random roughness drawn from
:func:`road_rng`, i.e. from the scenario name and seed only, never from the sensor unit).

Grade and bank tables
    ``(distance m, value)`` rows, distance measured horizontally along the path, strictly increasing.
    Between two rows the value moves by the quintic "smootherstep" ``S(u) = 6u^5 - 15u^4 + 10u^3``
    (Perlin, "Improving noise", SIGGRAPH 2002): S(0)=0, S(1)=1 and S', S'' vanish at both ends, so the
    profile is C2 and monotone between rows (no overshoot). Before the first row and after the last it is
    constant; an empty table is 0 (level), a one-row table a constant. The elevation is the integral of the
    grade, ``h(s) = int_0^s grade``, analytic through ``int_0^u S = u^6 - 3u^5 + 2.5u^4``; ``h(0) = 0``.
    Grade is rise/run (0.05 = 5 %); bank is in degrees in the spec and radians in the profile, positive
    when the road rises to the LEFT of the direction of travel (the banking of a left-hand curve).

Roughness (ISO 8608:2016, "Mechanical vibration -- Road surface profiles -- Reporting of measured data")
    Displacement PSD ``Gd(n) = Gd(n0) (n / n0)^-w``, n0 = 0.1 cycles/m, waviness w = 2 (ISO 8608's fitted
    PSD and road classes, Table 1). :data:`ISO8608` holds the geometric mean Gd(n0) of each class A..E (Table 1:
    A 16, B 64, C 256, D 1024, E 4096 x 1e-6 m^3; class limits are a factor 2 either side).
    Gd is one-sided: the variance of the profile is ``int Gd(n) dn`` over the band
    ``N_MIN .. N_MAX = 0.011 .. 2.83`` cycles/m (ISO 8608 Table 1's range of spatial frequency).
    Each wheel track (left, right; independent) is the random-phase sum of harmonics
    ``z(s) = sum_i sqrt(2 Gd_i dn) cos(2 pi n_i s + phi_i)``, phi_i uniform in [0, 2 pi)
    (Cebon, "Handbook of Vehicle-Road Interaction", 1999, ch. 4; Tyan, Hong, Tseng, Langari, "Generation of
    random road profiles", J. Adv. Eng. 4 (2009); Loprencipe, Zoccali, J. Mod. Transport. 25 (2017) 24-33,
    doi:10.1007/s40534-017-0122-1, for ISO 8608 classes), summed with an
    inverse real FFT on a uniform grid. ``Gd_i dn`` is the exact integral of Gd over harmonic i's bin (clipped
    to the band), so the mean square over one FFT period equals the band integral of Gd exactly.

Quarter car (:func:`quarter_car_accel_rms`)
    Two-mass linear model: sprung mass m_s on the suspension (k_s, c_s) over unsprung mass m_u on the tyre
    (k_t, c_t) driven by road displacement z_r (Gillespie, "Fundamentals of Vehicle Dynamics", 1992, ch. 5,
    eqs. (5-4), (5-5); Wong, "Theory of Ground Vehicles", 4th ed., 2008, section 7.2). At speed v the road
    gives the temporal PSD ``G(f) = Gd(f / v) / v`` and ``E[a_s^2] = int |H(j 2 pi f)|^2 G(f) df``.
"""
from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass

import numpy as np

#: ISO 8608:2016 Table 1: geometric mean Gd(n0) of each road class, m^3 (n0 = 0.1 cycles/m, w = 2).
ISO8608: dict[str, float] = {"A": 16e-6, "B": 64e-6, "C": 256e-6, "D": 1024e-6, "E": 4096e-6}
#: Reference spatial frequency of ISO 8608, cycles/m.
N0 = 0.1
#: ISO 8608's band of spatial frequency, cycles/m (wavelengths 91 m .. 0.35 m).
N_MIN, N_MAX = 0.011, 2.83
#: Tag of the road stream (an arbitrary 32-bit constant, "ROAD"; distinct from the tags of
#: accelcal.sim.seeds and accelcal.sim.path.manoeuvres so that no two streams share entropy).
_ROAD_TAG = 0x524F4144
#: Finest harmonic spacing of the roughness, as a fraction of N_MIN: a short road is generated on a longer
#: FFT period so that the low-frequency end of the band (where Gd is largest) is finely resolved.
_DN_FRACTION = 0.1


def iso8608_psd(n, gd_n0: float, w: float = 2.0) -> np.ndarray:
    """ISO 8608 eq. (3): one-sided displacement PSD ``Gd(n) = Gd(n0) (n / n0)^-w``, m^3, n in cycles/m."""
    n = np.asarray(n, dtype=float)
    return gd_n0 * (n / N0) ** (-w)


def _psd_integral(a, b, gd_n0: float, w: float) -> np.ndarray:
    """``int_a^b Gd(n) dn`` in closed form (a, b > 0, arrays): the antiderivative of n^-w."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if abs(w - 1.0) < 1e-12:
        return gd_n0 * N0 * np.log(b / a)
    return gd_n0 * N0 ** w * (b ** (1.0 - w) - a ** (1.0 - w)) / (1.0 - w)


def band_variance(gd_n0: float, w: float = 2.0, band: tuple[float, float] = (N_MIN, N_MAX)) -> float:
    """Variance (m^2) of an ISO 8608 profile over ``band``: the integral of :func:`iso8608_psd`."""
    return float(_psd_integral(band[0], band[1], gd_n0, w))


def road_rng(scenario: str, seed: int) -> np.random.Generator:
    """The roughness stream of a drive: ``SeedSequence([ROAD, sha256(scenario)[:4], seed])``.

    Like the streams of :mod:`accelcal.sim.seeds` (same construction, own tag): a stable hash of the name,
    not Python's salted ``hash``; the sensor unit does not enter, so every unit driven over a scenario and
    seed meets the same road."""
    key = int.from_bytes(hashlib.sha256(str(scenario).encode()).digest()[:4], "little")
    return np.random.default_rng(np.random.SeedSequence([_ROAD_TAG, key, int(seed)]))


# -- the spec -------------------------------------------------------------------
@dataclass(frozen=True)
class RoadSpec:
    """A scenario's road (validated by :mod:`accelcal.sim.path.scenario_spec`): the default is flat and level."""

    #: (distance m, grade rise/run) rows, distance >= 0 strictly increasing.
    grade: tuple[tuple[float, float], ...] = ()
    #: (distance m, bank angle deg) rows; positive: the road rises to the left of travel.
    bank: tuple[tuple[float, float], ...] = ()
    #: ISO 8608 class "A".."E", or None.
    roughness: str | None = None
    #: explicit Gd(n0), m^3 (>= 0); overrides the class.
    gd_n0: float | None = None
    #: ISO 8608 waviness w.
    waviness: float = 2.0

    @property
    def gd(self) -> float:
        """The Gd(n0) in effect, m^3: ``gd_n0`` if given, else the class's, else 0 (smooth)."""
        if self.gd_n0 is not None:
            return float(self.gd_n0)
        return ISO8608[self.roughness] if self.roughness is not None else 0.0

    @property
    def is_flat(self) -> bool:
        """Level, unbanked and smooth: the road every scenario had before ``[road]`` existed."""
        return (all(g == 0.0 for _, g in self.grade) and all(b == 0.0 for _, b in self.bank)
                and self.gd == 0.0)

    def to_dict(self) -> dict:
        return {"grade": [list(r) for r in self.grade], "bank": [list(r) for r in self.bank],
                "roughness": self.roughness, "gd_n0": self.gd_n0, "waviness": self.waviness}

    @classmethod
    def from_dict(cls, d: dict) -> "RoadSpec":
        """Inverse of :meth:`to_dict` (e.g. from a reference path's ``meta["surface"]``)."""
        return cls(grade=tuple((float(a), float(b)) for a, b in d.get("grade", ())),
                   bank=tuple((float(a), float(b)) for a, b in d.get("bank", ())),
                   roughness=d.get("roughness"),
                   gd_n0=None if d.get("gd_n0") is None else float(d["gd_n0"]),
                   waviness=float(d.get("waviness", 2.0)))


# -- smootherstep tables --------------------------------------------------------
class _Table:
    """A C2 profile through (s_i, v_i) rows: smootherstep between rows, constant outside."""

    def __init__(self, rows, scale: float = 1.0):
        rows = list(rows) or [(0.0, 0.0)]
        self.s = np.array([r[0] for r in rows], dtype=float)
        self.v = np.array([r[1] for r in rows], dtype=float) * scale
        if np.any(np.diff(self.s) <= 0):
            raise ValueError("table distances must be strictly increasing")
        # F(s_i) = int_{s_0}^{s_i} v: each segment contributes L (v_i + v_{i+1}) / 2 (int_0^1 S = 1/2)
        L = np.diff(self.s)
        self.F = np.concatenate([[0.0], np.cumsum(L * 0.5 * (self.v[:-1] + self.v[1:]))])

    def _seg(self, s):
        s = np.asarray(s, dtype=float)
        i = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, max(len(self.s) - 2, 0))
        if len(self.s) == 1:
            return s, i, np.zeros_like(s), np.ones_like(s), np.zeros_like(s), np.zeros_like(s)
        L = self.s[i + 1] - self.s[i]
        u = np.clip((s - self.s[i]) / L, 0.0, 1.0)
        dv = self.v[i + 1] - self.v[i]
        return s, i, u, L, dv, (s >= self.s[0]) & (s <= self.s[-1])

    def value(self, s):
        s, i, u, L, dv, _ = self._seg(s)
        if len(self.s) == 1:
            return np.full_like(s, self.v[0])
        S = u ** 3 * (10 - 15 * u + 6 * u * u)
        # the blend form is exact at both rows (and so constant outside them)
        return self.v[i] * (1 - S) + self.v[i + 1] * S

    def d1(self, s):
        s, i, u, L, dv, inside = self._seg(s)
        return np.where(inside, dv * 30 * u * u * (1 - u) ** 2 / L, 0.0)

    def d2(self, s):
        s, i, u, L, dv, inside = self._seg(s)
        return np.where(inside, dv * 60 * u * (1 - u) * (1 - 2 * u) / (L * L), 0.0)

    def integral(self, s):
        """``int_{s_0}^{s} v``: exact (int_0^u S = u^6 - 3u^5 + 2.5u^4), linear outside the rows."""
        s = np.asarray(s, dtype=float)
        if len(self.s) == 1:
            return self.v[0] * (s - self.s[0])
        s_, i, u, L, dv, _ = self._seg(s)
        inner = self.F[i] + L * (self.v[i] * u + dv * u ** 4 * (u * u - 3 * u + 2.5))
        before = self.v[0] * (s - self.s[0])
        after = self.F[-1] + self.v[-1] * (s - self.s[-1])
        return np.where(s < self.s[0], before, np.where(s > self.s[-1], after, inner))


# -- one realised road ----------------------------------------------------------
class RoadProfile:
    """The road of one drive; every method is vectorised over s (m of horizontal distance along the path).

    Roughness lives on a uniform grid over ``[s_min, s_max]`` (linear interpolation in between, the end
    values held outside)."""

    def __init__(self, spec: RoadSpec, s_min: float, s_max: float, ds: float,
                 left: np.ndarray | None, right: np.ndarray | None):
        self.spec = spec
        self.s_min, self.s_max, self.ds = float(s_min), float(s_max), float(ds)
        self._grade = _Table(spec.grade)
        self._bank = _Table(spec.bank, scale=math.pi / 180.0)
        self._h0 = float(self._grade.integral(0.0))
        self.grid = self.s_min + self.ds * np.arange(0 if left is None else len(left))
        self._z = {"left": left, "right": right}
        self._dz = {k: None if v is None else np.gradient(v, self.ds) for k, v in self._z.items()}

    # grade / elevation
    def grade(self, s):
        return self._grade.value(s)

    def grade_d1(self, s):
        return self._grade.d1(s)

    def grade_d2(self, s):
        return self._grade.d2(s)

    def elevation(self, s):
        """``h(s) = int_0^s grade`` (m); for s < 0 (and before the first row) the first grade continues."""
        return self._grade.integral(s) - self._h0

    # banking
    def bank(self, s):
        """Bank angle, rad (positive: the road rises to the left of travel)."""
        return self._bank.value(s)

    def bank_d1(self, s):
        return self._bank.d1(s)

    def bank_d2(self, s):
        return self._bank.d2(s)

    # roughness
    def _side(self, side: str):
        if side not in self._z:
            raise ValueError(f"side must be 'left' or 'right', got {side!r}")
        return self._z[side], self._dz[side]

    def rough(self, s, side: str):
        """Roughness height of wheel track ``side`` ("left"/"right"), m; 0 on a smooth road."""
        z, _ = self._side(side)
        s = np.asarray(s, dtype=float)
        return np.zeros_like(s) if z is None else np.interp(s, self.grid, z)

    def rough_slope(self, s, side: str):
        """d rough / ds (the grid's central-difference gradient, linearly interpolated)."""
        _, dz = self._side(side)
        s = np.asarray(s, dtype=float)
        return np.zeros_like(s) if dz is None else np.interp(s, self.grid, dz)

    def stats(self) -> dict:
        s = np.linspace(self.s_min, self.s_max, 2001)
        g = self.grade(s)
        b = np.degrees(self.bank(s))
        rms = {k: 0.0 if v is None else float(np.sqrt(np.mean(v ** 2))) for k, v in self._z.items()}
        return {"class": self.spec.roughness, "gd_n0": self.spec.gd, "waviness": self.spec.waviness,
                "rms_left": rms["left"], "rms_right": rms["right"],
                "grade_min": float(g.min()), "grade_max": float(g.max()), "grade_mean": float(g.mean()),
                "bank_min_deg": float(b.min()), "bank_max_deg": float(b.max()),
                "length": self.s_max - self.s_min}


def rough_track(n: int, ds: float, gd_n0: float, w: float, rng: np.random.Generator,
                band: tuple[float, float] = (N_MIN, N_MAX)) -> np.ndarray:
    """``n`` samples (step ``ds`` m) of one ISO 8608 track by random-phase harmonics and an inverse FFT.

    The FFT period is ``M ds`` with M the smallest even length >= n and fine enough that
    harmonics are at most ``_DN_FRACTION * N_MIN`` apart (so a road >= 1 / (0.1 N_MIN) = 909 m long is one
    period, exact in variance; a shorter one is a window of a longer period, a sample of the process);
    harmonic k (n_k = k / (M ds)) gets ``a_k = sqrt(2 int_bin Gd dn)`` and
    a uniform phase, so ``irfft`` of ``(M/2) a_k e^{i phi_k}`` is ``sum_k a_k cos(2 pi n_k s + phi_k)``."""
    if n < 2:
        raise ValueError("a roughness track needs at least 2 samples")
    if band[1] >= 0.5 / ds:
        raise ValueError(f"grid step {ds} m cannot carry {band[1]} cycles/m")
    m_min = int(math.ceil(1.0 / (ds * _DN_FRACTION * band[0])))
    # the road is one whole period (n rounded up to even; pocketfft takes any length), so its mean
    # square is the band integral of Gd, not a sample of it
    M = max(n, m_min)
    M += M % 2
    dn = 1.0 / (M * ds)
    k = np.arange(M // 2 + 1)
    nk = k * dn
    lo = np.clip(nk - dn / 2, band[0], band[1])
    hi = np.clip(nk + dn / 2, band[0], band[1])
    inside = hi > lo
    var = np.zeros(M // 2 + 1)
    var[inside] = _psd_integral(lo[inside], hi[inside], gd_n0, w)
    amp = np.sqrt(2.0 * var)
    phase = rng.uniform(0.0, 2.0 * math.pi, size=M // 2 + 1)
    X = 0.5 * M * amp * np.exp(1j * phase)
    X[0] = 0.0
    return np.fft.irfft(X, M)[:n]


def realise(spec: RoadSpec, s_min: float, s_max: float, rng: np.random.Generator, ds: float = 0.02) -> RoadProfile:
    """The road of one drive over path distances ``[s_min, s_max]`` m (``rng``: :func:`road_rng`).

    The left track is drawn before the right one, both from ``rng``; a smooth road draws nothing."""
    if not (math.isfinite(s_min) and math.isfinite(s_max) and s_max > s_min):
        raise ValueError(f"need s_max > s_min, got {s_min}, {s_max}")
    if not ds > 0:
        raise ValueError(f"ds must be > 0, got {ds}")
    gd = spec.gd
    left = right = None
    if gd > 0:
        n = int(math.ceil((s_max - s_min) / ds - 1e-9)) + 1
        left = rough_track(n, ds, gd, spec.waviness, rng)
        right = rough_track(n, ds, gd, spec.waviness, rng)
    return RoadProfile(spec, s_min, s_max, ds, left, right)


# -- quarter car ---------------------------------------------------------------
def quarter_car_h(f, m_s, m_u, k_s, c_s, k_t, c_t) -> np.ndarray:
    """Sprung-mass acceleration per road displacement, ``H(j w)`` at frequencies ``f`` Hz (1/s^2).

    From m_s z_s'' = -k_s (z_s - z_u) - c_s (z_s' - z_u') and
    m_u z_u'' = k_s (z_s - z_u) + c_s (z_s' - z_u') - k_t (z_u - z_r) - c_t (z_u' - z_r')
    (Gillespie ch. 5; Wong sec. 7.2): with A = m_s p^2 + c_s p + k_s, B = c_s p + k_s,
    C = m_u p^2 + (c_s + c_t) p + k_s + k_t, D = c_t p + k_t and p = j 2 pi f,
    ``Z_s / Z_r = B D / (A C - B^2)`` and ``H = p^2 Z_s / Z_r``."""
    p = 2j * math.pi * np.asarray(f, dtype=float)
    A = m_s * p * p + c_s * p + k_s
    B = c_s * p + k_s
    C = m_u * p * p + (c_s + c_t) * p + k_s + k_t
    D = c_t * p + k_t
    return p * p * B * D / (A * C - B * B)


def quarter_car_response(m_s, m_u, k_s, c_s, k_t, c_t, gd_n0, speed, waviness=2.0,
                         n_band=(N_MIN, N_MAX), points: int = 20000) -> tuple[np.ndarray, np.ndarray]:
    """``(f Hz, PSD of the sprung-mass acceleration (m/s^2)^2/Hz)`` on a log grid over the road's band
    ``speed * n_band``: ``|H(j 2 pi f)|^2 Gd(f / v) / v``."""
    if not speed > 0:
        raise ValueError(f"speed must be > 0, got {speed}")
    f = np.geomspace(speed * n_band[0], speed * n_band[1], points)
    g = iso8608_psd(f / speed, gd_n0, waviness) / speed
    return f, np.abs(quarter_car_h(f, m_s, m_u, k_s, c_s, k_t, c_t)) ** 2 * g


def quarter_car_accel_rms(m_s, m_u, k_s, c_s, k_t, c_t, gd_n0, speed, waviness=2.0,
                          n_band=(N_MIN, N_MAX)) -> float:
    """RMS vertical acceleration (m/s^2) of the sprung mass on an ISO 8608 road at constant ``speed``:
    ``sqrt(int |H|^2 G df)``, trapezoid rule in log f (fine grid, 20 000 points)."""
    f, psd = quarter_car_response(m_s, m_u, k_s, c_s, k_t, c_t, gd_n0, speed, waviness, n_band)
    x = np.log(f)
    y = psd * f          # d f = f d(ln f)
    return float(math.sqrt(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x))))
