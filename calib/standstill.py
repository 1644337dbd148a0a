"""The power-up offset, estimated on the road: standstill detection and a per-axis Kalman update.

A static calibration map fitted on earlier drives cannot know the next power-up's turn-on bias
(project issue 26). A car measures it itself, causally, whenever it stands still: at rest the
true specific force is gravity alone, so what the accelerometer reads beyond that is its offset.
:func:`estimate` does this sample by sample, as it would run in the car: row ``k`` of every
output uses rows ``<= k`` only. It needs no part of the simulator and works on a user's recording
(``t`` and ``a_raw``; the encoder counts and the gyro when the recording has them).

1. Standstill detection over a trailing window of ``window_s`` seconds (rows ``j`` with
   ``t_k - t_j < window_s``; a row is a candidate only once a full window lies behind it). These
   are detectors of Skog, Handel, Nilsson & Rantakokko, "Zero-velocity detection -- an algorithm
   evaluation", IEEE Trans. Biomed. Eng. 57(11), 2010 (the moving-variance and angular-rate-energy
   tests), plus the odometer test a car has and a foot-mounted unit does not. All given tests must
   pass:

   * **counts**: the wheel encoder's count did not change over the window. A car's most reliable
     sign of standstill: it is what reveals motion that the inertial tests cannot see (constant
     speed on a straight smooth road reads exactly like rest to the accelerometer and the gyro).
     Its blind spot: one count is millimetres to centimetres of travel, so the counts stop a
     little before the car does and start a little after it moves (measured on the simulated
     stop-and-go drive: the first count comes 0.09-0.18 s after the launch); the accelerometer
     test below sees those ends.
   * **gyro** (ARE): the window's mean ``|w|^2`` is below ``gyro_rate_max^2``. Guards against
     rotation the encoder does not show: turning at a steady speed with a recording that has no
     encoder (the lateral acceleration is constant, so the accelerometer is quiet), or a car
     that pitches or rolls (loading, a jack) while its wheels stand. The threshold must exceed
     the gyro's own turn-on zero-rate level (consumer parts: up to 1 deg/s).
   * **accelerometer** (MV): the window's mean ``|a - mean(a)|^2`` (all three axes) is below
     ``accel_spread_max^2``. At rest the output holds only noise; this test rejects the ends
     of a stop (the braking transient and its low-pass tail still in the window, the first
     samples of a launch) and, without the other two sensors, any motion that shakes the car.
     It cannot reject a steady acceleration or a steady speed: with the accelerometer alone a
     smooth cruise or steady braking passes as rest and corrupts the x/y estimate -- give the
     encoder counts when the recording has them.

2. A guard of ``guard_s`` seconds: a sample enters the estimate only once it has been followed by
   ``guard_s`` of continuous standstill, so each sample used has a full quiet window before it
   and ``guard_s`` of rest after it. The detector needs a few samples to see a launch (the
   window's spread grows with the acceleration); without the guard those first samples of
   acceleration would enter the x estimate (measured in ``tests/test_standstill.py``). The cost
   is a lag: the estimate at row ``k`` holds the samples up to ``t_k - guard_s``; still causal.

3. A scalar Kalman update per axis with a random-constant state (Groves, *Principles of GNSS,
   Inertial and Multisensor Integrated Navigation Systems*, 2nd ed., Artech House, 2013, ch. 3,
   the Kalman filter: with no process noise and a direct measurement it is recursive least
   squares with the prior as a pseudo-observation, so the posterior variance after ``n`` samples
   of variance ``s^2`` is exactly ``1 / (1/s0^2 + n/s^2)``). The measurements at rest, for a car
   standing level (the zero-velocity / levelling situation of Groves, sec. 5.6 "initialization
   and alignment" and ch. 15 "INS alignment, zero updates and motion constraints" -- section
   numbers from memory):

   * x, y: the true specific force at rest on a level road is (0, 0, g), so ``a_x`` and ``a_y``
     measure ``b_x`` and ``b_y`` directly.
   * z: ``|f| = g`` at rest: the ``b_z`` that makes ``|a - b| = g`` given the current
     ``b_x, b_y``, i.e. ``a_z - sign(a_z) sqrt(g^2 - (a_x - b_x)^2 - (a_y - b_y)^2)``; to first
     order in the horizontal components this is ``|a - b_xy| - g`` = ``a_z - g``. It is linear
     in ``b_z``, so the update is an exact linear Kalman update on this pseudo-measurement.

   **The levelling ambiguity.** On a grade (or with the car pitched by its load) gravity has a
   component ``g sin(theta)`` along x (and y for a bank): at rest the accelerometer cannot tell a
   tilt from an x/y offset, so the x/y estimate is ``b + g sin(theta)`` (0.49 m/s^2 on a 5 %
   grade), and z, sharing that attitude, is low by ``g (1 - cos(theta))`` (0.012 m/s^2 at 5 %).
   This is the classic levelling ambiguity (Groves, sec. 5.6, from memory: the levelling error
   is the horizontal bias over g); a later Kalman filter with a grade (attitude) state, fed by
   stops at different headings or by a grade reference, separates the two. Only z is
   attitude-free to first order, and only when ``gravity`` is the local value.

   **Gravity.** ``gravity`` defaults to the standard acceleration of gravity g_n = G0
   (3rd CGPM, 1901; BIPM SI Brochure, 9th ed.), the same g the datasheets' mg refer to. Local
   gravity ranges from about 9.780 m/s^2 at the equator to 9.832 m/s^2 at the poles (normal
   gravity, WGS-84 / Somigliana; Groves sec. 2.4.7, from memory), and any error in the value
   given goes one-for-one into ``b_z``: pass the local gravity when it is known. (The simulator's
   world uses 9.81 m/s^2, ``models/car.xml``; on its drives the default reads z 3.35e-3 m/s^2
   high.)

   The measurement noise of one sample is ``noise_sigma`` when given (the per-sample 1-sigma of
   the white noise at the output rate, m/s^2), else it is estimated from the trailing window at
   that sample: ``std(diff(a)) / sqrt(2)``, which is the per-sample sigma of white noise and is
   immune to a slow drift in the window. For a part whose white noise passes an internal
   low-pass filter before the output register (most MEMS parts), neighbouring samples are
   correlated, the first differences read low, and the error of a mean over many samples is set
   by the noise density at low frequency, not by the per-sample spread: pass
   ``noise_sigma = N_1 sqrt(fs / 2)`` (one-sided density ``N_1``) there, or the posterior sigma is
   overconfident (measured on the consumer preset: the window estimate is 0.49 of that figure).
   A window whose outputs do not change at all (a stuck output, or noise below one LSB) gives no
   noise estimate, and its sample is not used: pass ``noise_sigma`` for such a part.

   Between stops the estimate is held (a random constant). ``bias_walk`` (m/s^2/sqrt(s), default
   0) adds process noise ``bias_walk^2 dt`` to the variance every row, a bias random walk that
   lets later stops outweigh earlier ones; with 0 the filter treats the turn-on bias as constant
   over the drive, which it is to within the part's bias instability and temperature drift.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from accelcal.core.errors import BadInput

from accelcal.calib.signals import STANDARD_GRAVITY, inputs, per_axis

#: Relative tolerance of the window and guard edges: a uniform grid's float times (k / fs) must not
#: decide by rounding whether the row exactly ``window_s`` back is inside the window.
_EDGE_RTOL = 1e-6


def _positive(name: str, value, *, zero_ok: bool = False) -> float:
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    v = float(value) if ok else math.nan
    if not (math.isfinite(v) and (v >= 0 if zero_ok else v > 0)):
        need = ">= 0" if zero_ok else "> 0"
        raise BadInput(f"must be a finite number {need}, got {value!r}", field=name)
    return v


@dataclass(frozen=True)
class StandstillConfig:
    """Settings of :func:`estimate`, validated once here (module docstring: what each one does).

    ``window_s``: trailing window of the detector and of the noise estimate, s. ``guard_s``: quiet
    time that must follow a sample before it is used, s. ``accel_spread_max``: RMS of
    ``|a - mean(a)|`` over the window below which the accelerometer reads rest, m/s^2 (the
    default, 0.05 m/s^2 ~ 5 mg, sits 5-10x above a consumer part's noise and below any
    manoeuvre; raise it for a car whose idling engine shakes the mount). ``gyro_rate_max``: RMS
    of ``|w|`` over the window, rad/s (0.05 rad/s ~ 3 deg/s: above a consumer gyro's turn-on
    zero-rate level, half the yaw rate of a 10 m/s drive on a 100 m curve). ``gravity``: the
    local gravity, m/s^2. ``bias_walk``: process noise of the bias, m/s^2/sqrt(s).
    """

    window_s: float = 0.5
    guard_s: float = 0.1
    accel_spread_max: float = 0.05
    gyro_rate_max: float = 0.05
    gravity: float = STANDARD_GRAVITY
    bias_walk: float = 0.0

    def __post_init__(self):
        for name in ("window_s", "accel_spread_max", "gyro_rate_max", "gravity"):
            object.__setattr__(self, name, _positive(name, getattr(self, name)))
        for name in ("guard_s", "bias_walk"):
            object.__setattr__(self, name, _positive(name, getattr(self, name), zero_ok=True))

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class StandstillEstimate:
    """Per-row causal outputs of :func:`estimate` (row ``k`` from rows ``<= k``).

    ``bias`` (n, 3) m/s^2: the offset estimate (the prior mean until the first sample is used).
    ``sigma`` (n, 3) m/s^2: its 1-sigma (posterior). ``standstill`` (n,) bool: the detector's
    decision over the window ending at row k. ``updates`` (n,) int: how many samples the estimate
    at row k holds. ``noise`` (n, 3) m/s^2: the per-sample noise sigma in effect at row k
    (``noise_sigma``, or the window's estimate; NaN before a full window).
    """

    bias: np.ndarray
    sigma: np.ndarray
    standstill: np.ndarray
    updates: np.ndarray
    noise: np.ndarray


def _validate(a_raw, t, enc_counts, w_raw):
    t, a, counts, w = inputs(t, a_raw, enc_counts, w_raw, a_name="a_raw", w_name="w_raw")
    return a, t, counts, w


def _window_sum(prefix: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Sum over rows ``start[k] .. k`` from ``prefix`` = [0, cumsum(x)] (cumsum is sequential, so
    entry k + 1 depends on rows <= k alone: causal to the bit)."""
    return prefix[1:] - prefix[start]


def _prefix(x: np.ndarray) -> np.ndarray:
    return np.concatenate([np.zeros((1,) + x.shape[1:]), np.cumsum(x, axis=0)])


def detect(a: np.ndarray, t: np.ndarray, counts: np.ndarray | None, w: np.ndarray | None,
           cfg: StandstillConfig) -> tuple[np.ndarray, np.ndarray]:
    """(standstill mask (n,), per-sample noise sigma from the window's first differences (n, 3)).

    Inputs already validated (:func:`estimate`). Every statistic is a windowed sum of prefix sums
    and the window start comes from ``searchsorted`` on the increasing ``t`` (rows after k are all
    later than ``t_k`` and never counted), so row k depends on rows <= k alone.
    """
    n = len(t)
    tol = _EDGE_RTOL * cfg.window_s
    start = np.searchsorted(t, t - cfg.window_s + tol, side="right")
    rows = np.arange(n) - start + 1
    # a full window: a row older than the window exists; >= 3 rows so the first differences
    # have a spread (2 differences, ddof = 1)
    full = (start >= 1) & (rows >= 3)

    # accelerometer moving variance, about row 0's value: the differences of prefix sums then
    # carry the signal's variation, not 9.8 m/s^2 squared (cancellation)
    x = a - a[0]
    m1 = _window_sum(_prefix(x), start) / rows[:, None]
    m2 = _window_sum(_prefix(x * x), start) / rows[:, None]
    spread2 = np.maximum(m2 - m1 * m1, 0.0).sum(axis=1)
    mask = full & (spread2 < cfg.accel_spread_max ** 2)

    if w is not None:
        energy = _window_sum(_prefix((w * w).sum(axis=1)), start) / rows
        mask &= energy < cfg.gyro_rate_max ** 2
    if counts is not None:
        changed = np.concatenate([[0.0], (np.diff(counts) != 0).astype(float)])
        # the differences inside the window are rows start+1 .. k
        pc = _prefix(changed)
        mask &= (pc[1:] - pc[np.minimum(start + 1, n)]) == 0

    # white-noise sigma per sample from the first differences inside the window (rows start+1..k)
    d = np.concatenate([np.zeros((1, 3)), np.diff(a, axis=0)])
    pd, pd2 = _prefix(d), _prefix(d * d)
    s0 = np.minimum(start + 1, n)
    nd = (rows - 1).astype(float)
    sd = pd[1:] - pd[s0]
    sd2 = pd2[1:] - pd2[s0]
    with np.errstate(invalid="ignore", divide="ignore"):
        var_d = (sd2 - sd * sd / nd[:, None]) / (nd[:, None] - 1.0)
    noise = np.where(full[:, None], np.sqrt(np.maximum(var_d, 0.0) / 2.0), np.nan)
    return mask, noise


def estimate(a_raw, t, *, enc_counts=None, w_raw=None, prior_mean=(0.0, 0.0, 0.0), prior_sigma,
             noise_sigma=None, config: StandstillConfig | None = None) -> StandstillEstimate:
    """The accelerometer's offset per row, causally, from the standstills of a drive (module docstring).

    ``a_raw`` (n, 3) raw output, m/s^2, z along the car's vertical; ``t`` (n,) s, strictly
    increasing; ``enc_counts`` (n,) cumulative wheel-encoder counts; ``w_raw`` (n, 3) rad/s.
    ``prior_mean`` / ``prior_sigma``: the offset expected at this power-up and its 1-sigma, m/s^2,
    one value or one per axis: a static map's offset with the datasheet's turn-on repeatability,
    or zero with the datasheet's zero-g offset spread when there is no map (required: the prior
    shapes every estimate, so it is stated, never assumed). ``noise_sigma``: per-sample 1-sigma of
    the white noise at the output rate, m/s^2, one value or one per axis; None: estimated from
    the window (module docstring: when that reads low). Raises :class:`BadInput` naming the field.
    """
    cfg = StandstillConfig() if config is None else config
    if not isinstance(cfg, StandstillConfig):
        raise BadInput(f"must be a StandstillConfig, got {type(cfg).__name__}", field="config")
    a, t, counts, w = _validate(a_raw, t, enc_counts, w_raw)
    mu0 = per_axis("prior_mean", prior_mean, positive=False)
    s0 = per_axis("prior_sigma", prior_sigma, positive=True)
    fixed = None if noise_sigma is None else per_axis("noise_sigma", noise_sigma, positive=True)

    mask, noise_est = detect(a, t, counts, w, cfg)
    noise = noise_est if fixed is None else np.broadcast_to(fixed, a.shape).copy()
    var = noise * noise

    n = len(t)
    bias = np.empty((n, 3))
    sigma = np.empty((n, 3))
    updates = np.zeros(n, dtype=np.int64)
    g2 = cfg.gravity ** 2
    q2 = cfg.bias_walk ** 2
    guard = cfg.guard_s - _EDGE_RTOL * max(cfg.guard_s, cfg.window_s)
    bx, by, bz = (float(v) for v in mu0)
    px, py, pz = (float(v) ** 2 for v in s0)
    mask_l = mask.tolist()
    t_l = t.tolist()
    a_l = a.tolist()
    var_l = var.tolist()
    used = 0
    pending = -1        # oldest standstill sample not yet used; -1: none
    for k in range(n):
        if q2 and k:
            step = q2 * (t_l[k] - t_l[k - 1])
            px += step
            py += step
            pz += step
        if not mask_l[k]:
            # motion (or an unfilled window): the samples awaiting their guard are dropped, as the
            # quiet after them did not last guard_s
            pending = -1
        else:
            if pending < 0:
                pending = k
            while pending <= k and t_l[k] - t_l[pending] >= guard:
                ax, ay, az = a_l[pending]
                rx, ry, rz = var_l[pending]
                pending += 1
                if not (rx > 0.0 and ry > 0.0 and rz > 0.0):
                    # a window without any spread (an output stuck, or noise below one LSB): no
                    # weight can be given to it, and a zero variance would freeze the estimate
                    continue
                # information form of the scalar update (P R / (P + R)): 1/P_new = 1/P + 1/R
                kx = px / (px + rx)
                bx += kx * (ax - bx)
                px = px * rx / (px + rx)
                ky = py / (py + ry)
                by += ky * (ay - by)
                py = py * ry / (py + ry)
                h2 = (ax - bx) ** 2 + (ay - by) ** 2
                mz = az - math.copysign(math.sqrt(max(g2 - h2, 0.0)), az)
                kz = pz / (pz + rz)
                bz += kz * (mz - bz)
                pz = pz * rz / (pz + rz)
                used += 1
        bias[k] = (bx, by, bz)
        sigma[k] = (px, py, pz)
        updates[k] = used
    np.sqrt(sigma, out=sigma)
    return StandstillEstimate(bias=bias, sigma=sigma, standstill=mask, updates=updates, noise=noise)
