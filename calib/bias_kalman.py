"""The power-up offset, estimated while driving: an encoder-aided Kalman filter with bias and road-gradient states.

A static calibration map fitted on earlier drives cannot know the next power-up's turn-on bias
(project issue 26); a car estimates it online. :func:`estimate` runs sample by sample, as it
would in the car: row ``k`` of every output uses rows ``<= k`` only. It needs no part of the
simulator and works on a user's recording (``t``, the accelerometer, the wheel-encoder counts,
and the gyro when the recording has one). ``a`` is the output to correct: the raw output or a
calibrated one; the filter estimates the constant offset left in it.

Model (a planar rigid car on a road surface; Groves, *Principles of GNSS, Inertial and
Multisensor Integrated Navigation Systems*, 2nd ed., Artech House, 2013: ch. 3 the Kalman filter
and the extended KF, ch. 14-16 dead reckoning / odometer aiding and the vehicle motion
constraints (non-holonomic constraints); the odometer plus "no lateral, no vertical velocity"
pseudo-measurement idea as in Brossard, Barrau & Bonnabel, "AI-IMU dead-reckoning", IEEE T-IV
2020, and "RINS-W: robust inertial navigation system on wheels", IROS 2019. Chapter numbers and
the exact form of their constraints are cited from memory.)

States, float64, ``x = [d, v, b_x, b_y, b_z, theta, phi]``:

* ``d`` m: the encoder wheel's rolled distance; ``v`` m/s: the forward speed of the car's
  reference point (the point of zero lateral velocity; ``lever_arm_m`` is the sensor's position
  from it, ``wheel_y_m`` the encoder wheel's lateral position from it).
* ``b_x, b_y, b_z`` m/s^2: the offset left in ``a`` (random constants with a tiny random walk
  ``bias_walk_m_s2_rt_s``). It holds every constant term: the turn-on bias, a mounting tilt's
  projection of g, a z scale error times g.
* ``theta`` rad: the road's grade angle along the car's heading (nose up positive), ``phi`` rad:
  its bank across it (left side up positive). Together they are the local terrain gradient
  expressed in the body frame. Each is a random walk in distance, ``grade_walk_rt_m`` per sqrt(m)
  (default 0.003: a 1-sigma change of 3 % over 100 m, the order of real roads, whose design grades
  are a few % and change over hundreds of metres -- from memory, road design guides), so the
  gradient does not change while the car stands. When the car yaws at ``w_z`` the same terrain
  gradient turns in the body frame: ``theta' = w_z phi``, ``phi' = -w_z theta``.

Inputs (propagation, Euler over ``dt = t_k - t_{k-1}`` with row ``k-1``'s inputs):

* ``d' = v - w_z y_w`` (the wheel's forward speed; ``y_w = wheel_y_m``)
* ``v' = (a_x - b_x) + w_z^2 r_x + w_z' r_y - g sin(theta)``: the specific force along x of a
  sensor at ``r = lever_arm_m`` on a rigid body yawing at ``w_z`` is ``v' - w_z^2 r_x - w_z' r_y
  + g sin(theta)`` (Groves ch. 2, the lever-arm transport of the specific force; ``w_z'`` from
  the causal first difference of the gyro). Without a gyro, ``w_z = 0`` (no turn terms).
* process noise: ``accel_process_m_s2_rt_hz^2 dt`` on ``v`` (white noise of the part plus
  unmodelled scale, cross-axis and suspension terms), ``bias_walk^2 dt`` on each bias,
  ``grade_walk^2 |v| dt`` on theta and phi.

Measurements at row ``k`` (sequential scalar updates, Joseph form
``P = (I - K H) P (I - K H)^T + K R K^T``, Groves ch. 3):

* distance: ``n_k * 2 pi r_w / ppr = d`` with ``R = (q/sqrt(3))^2``, ``q = 2 pi r_w / ppr`` the count
  quantum (a floor quantization error is uniform on [0, q), variance q^2/12; taken 4x for the
  correlation of consecutive errors at low speed). Differencing the distance over consecutive
  rows is the speed from the counts, without the lag of a windowed difference.
* lateral (gyro given): ``a_y - w_z' r_x + w_z^2 r_y = v w_z + g sin(phi) + b_y``, ``R =
  lateral_sigma_m_s2^2``: a car on a road has no lateral velocity at its reference point (the
  non-holonomic constraint; its residual, tyre slip angle, body roll, gyro bias times speed, is
  the noise).
* vertical: ``a_z = g cos(theta) cos(phi) + b_z``, ``R = vertical_sigma_m_s2^2``: no vertical
  velocity on the road, so ``|f|`` is near g along z (road roughness, suspension heave and crests
  are the noise). Used to first order only (``H`` has no theta or phi column): the second-order
  grade term ``g (1 - cos theta)`` (12 mg at 5 %) is smaller than the vertical acceleration
  ``v^2 kappa`` over a crest or a sag (0.24 m/s^2 for ~10 s on the country-road scenario's 6 %
  hills at 20 m/s), which an EKF with that column turned into a grade of 0.22 (measured on
  ``country-road``, kinematic truth: x error -0.2 m/s^2). A gyro's ``-v w_y`` would model it, but
  a consumer gyro's zero-rate level (0.0058 rad/s 1-sigma) times 20 m/s is as large.

**The levelling ambiguity.** x sees ``b_x + g sin(theta)``: with theta constant the two cannot be
told apart from the car's own sensors, so the filter leaves their sum known and each alone at the
combination of the two priors, ``1/sigma^2 = 1/sigma_b^2 + 1/(g sigma_theta)^2``, when theta's
prior is far wider than the bias's, b_x keeps its prior. They separate only as the grade changes
in a way the filter knows (a turn on a slope, through the gyro) or from the second-order term
``g (1 - cos theta)`` on z (weak against a z prior of tens of mg). Nothing of this is coded as a
rule; it comes out of the covariance, and ``corr_bx_grade`` (the correlation of b_x and theta in
``P``) reports it: near -1, the x offset is not separated from the grade.

Noise defaults and where they come from: ``accel_process_m_s2_rt_hz`` 0.005 (5x the
consumer preset's 110 ug/rtHz, for the unmodelled terms above); ``bias_walk_m_s2_rt_s`` 1e-4
(the order of the consumer preset's 8 ug/rts random walk, rounded up); ``grade_prior_sigma`` 0.05
and ``bank_prior_sigma`` 0.03 (grades of a few %, crossfall 2 % plus superelevation; from memory);
``lateral_sigma_m_s2`` 0.1 and ``vertical_sigma_m_s2`` 0.2 (sized to slip, roll and roughness);
``gravity_m_s2`` the standard g_n = G0 (3rd CGPM; pass the local value: any error goes into
b_z); encoder 200 ppr and 0.31 m (the project's rig: a user knows the nominal radius and ppr).
``turn_rate_min_rad_s`` 0.03: yaw rates below it do not turn the gradient, so a consumer gyro's
turn-on zero-rate level (1 deg/s = 0.017 rad/s, 3-sigma) is not read as a turn on a slope.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from accelcal.core.errors import BadInput

from accelcal.calib.signals import STANDARD_GRAVITY, inputs, per_axis

#: state indices
D, V, BX, BY, BZ, TH, PH = range(7)
N_STATES = 7


def _number(name: str, value, *, positive: bool = True, zero_ok: bool = False) -> float:
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    v = float(value) if ok else math.nan
    if not math.isfinite(v) or (positive and not (v >= 0 if zero_ok else v > 0)):
        need = (">= 0" if zero_ok else "> 0") if positive else "finite"
        raise BadInput(f"must be a finite number {need}, got {value!r}", field=name)
    return v


@dataclass(frozen=True)
class BiasKalmanConfig:
    """Settings of :func:`estimate`, validated once here (module docstring: the model and defaults)."""

    encoder_ppr: int = 200
    wheel_radius_m: float = 0.31
    gravity_m_s2: float = STANDARD_GRAVITY
    accel_process_m_s2_rt_hz: float = 0.005
    bias_walk_m_s2_rt_s: float = 1e-4
    grade_walk_rt_m: float = 0.003
    bank_walk_rt_m: float = 0.003
    grade_prior_sigma: float = 0.05
    bank_prior_sigma: float = 0.03
    speed_prior_sigma_m_s: float = 60.0
    lateral_sigma_m_s2: float = 0.1
    vertical_sigma_m_s2: float = 0.2
    lever_arm_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    wheel_y_m: float = 0.0
    turn_rate_min_rad_s: float = 0.03
    use_vertical: bool = True

    def __post_init__(self):
        ppr = self.encoder_ppr
        if isinstance(ppr, bool) or not isinstance(ppr, (int, np.integer)) or ppr < 1:
            raise BadInput(f"must be an integer >= 1, got {ppr!r}", field="encoder_ppr")
        for name in ("wheel_radius_m", "gravity_m_s2", "accel_process_m_s2_rt_hz", "grade_prior_sigma",
                     "bank_prior_sigma", "speed_prior_sigma_m_s", "lateral_sigma_m_s2", "vertical_sigma_m_s2"):
            object.__setattr__(self, name, _number(name, getattr(self, name)))
        for name in ("bias_walk_m_s2_rt_s", "grade_walk_rt_m", "bank_walk_rt_m", "turn_rate_min_rad_s"):
            object.__setattr__(self, name, _number(name, getattr(self, name), zero_ok=True))
        object.__setattr__(self, "wheel_y_m", _number("wheel_y_m", self.wheel_y_m, positive=False))
        try:
            arm = tuple(float(v) for v in self.lever_arm_m)
        except (TypeError, ValueError):
            raise BadInput(f"must be three numbers (x, y, z) m, got {self.lever_arm_m!r}", field="lever_arm_m") from None
        if len(arm) != 3 or not all(math.isfinite(v) for v in arm):
            raise BadInput(f"must be three finite numbers (x, y, z) m, got {self.lever_arm_m!r}", field="lever_arm_m")
        object.__setattr__(self, "lever_arm_m", arm)
        if not isinstance(self.use_vertical, bool):
            raise BadInput(f"must be true or false, got {self.use_vertical!r}", field="use_vertical")

    @property
    def count_quantum_m(self) -> float:
        """Distance per encoder count, m."""
        return 2.0 * math.pi * self.wheel_radius_m / self.encoder_ppr

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class KalmanEstimate:
    """Per-row causal outputs of :func:`estimate` (row ``k`` from rows ``<= k``).

    ``bias`` / ``bias_sigma`` (n, 3) m/s^2: the offset estimate and its 1-sigma from the filter's
    covariance. ``speed`` / ``speed_sigma`` (n,) m/s. ``grade`` / ``grade_sigma`` (n,) rad: the
    road's grade angle along the heading (nose up positive); ``bank`` / ``bank_sigma`` (n,) rad.
    ``corr_bx_grade`` (n,): the correlation of b_x and the grade in the covariance (near -1: the
    x offset is not separated from the grade, the levelling ambiguity). ``prior_sigma`` (3,).
    """

    bias: np.ndarray
    bias_sigma: np.ndarray
    speed: np.ndarray
    speed_sigma: np.ndarray
    grade: np.ndarray
    grade_sigma: np.ndarray
    bank: np.ndarray
    bank_sigma: np.ndarray
    corr_bx_grade: np.ndarray
    prior_sigma: np.ndarray


def _validate(t, a, enc_counts, w):
    if enc_counts is None:
        raise BadInput("is required: the filter's speed reference is the wheel encoder", field="enc_counts")
    return inputs(t, a, enc_counts, w)


def _update(x: np.ndarray, p: np.ndarray, h: np.ndarray, resid: float, r: float, eye: np.ndarray) -> None:
    """One scalar measurement, Joseph form (in place)."""
    ph = p @ h
    s = float(h @ ph) + r
    k = ph / s
    x += k * resid
    a = eye - np.outer(k, h)
    p[:] = a @ p @ a.T + r * np.outer(k, k)


def estimate(t, a, *, enc_counts, w=None, prior_bias=(0.0, 0.0, 0.0), prior_bias_sigma,
             config: BiasKalmanConfig | None = None) -> KalmanEstimate:
    """The offset left in ``a`` per row, causally, with the road's grade and bank (module docstring).

    ``t`` (n,) s strictly increasing; ``a`` (n, 3) m/s^2, sensor frame (x forward, y left, z up);
    ``enc_counts`` (n,) cumulative encoder counts (required); ``w`` (n, 3) rad/s gyro, optional.
    ``prior_bias`` / ``prior_bias_sigma``: the offset expected at this power-up and its 1-sigma,
    m/s^2, one value or one per axis (required: the prior shapes the x estimate wherever the grade
    is not separated from it). Raises :class:`BadInput` naming the field.
    """
    cfg = BiasKalmanConfig() if config is None else config
    if not isinstance(cfg, BiasKalmanConfig):
        raise BadInput(f"must be a BiasKalmanConfig, got {type(cfg).__name__}", field="config")
    t, a, counts, w = _validate(t, a, enc_counts, w)
    mu0 = per_axis("prior_bias", prior_bias, positive=False)
    s0 = per_axis("prior_bias_sigma", prior_bias_sigma, positive=True)

    n = len(t)
    g = cfg.gravity_m_s2
    q = cfg.count_quantum_m
    r_dist = q * q / 3.0
    rx, ry, _ = cfg.lever_arm_m
    yw = cfg.wheel_y_m
    qa2 = cfg.accel_process_m_s2_rt_hz ** 2
    qb2 = cfg.bias_walk_m_s2_rt_s ** 2
    qth2 = cfg.grade_walk_rt_m ** 2
    qph2 = cfg.bank_walk_rt_m ** 2
    r_lat = cfg.lateral_sigma_m_s2 ** 2
    r_vert = cfg.vertical_sigma_m_s2 ** 2
    wmin = cfg.turn_rate_min_rad_s

    x = np.zeros(N_STATES)
    x[D] = counts[0] * q
    x[BX:BZ + 1] = mu0
    p = np.diag([r_dist, cfg.speed_prior_sigma_m_s ** 2, *(s0 ** 2), cfg.grade_prior_sigma ** 2,
                 cfg.bank_prior_sigma ** 2])
    eye = np.eye(N_STATES)
    h_dist = np.zeros(N_STATES)
    h_dist[D] = 1.0

    wz = np.zeros(n) if w is None else w[:, 2]
    wz_dot = np.concatenate([[0.0], np.diff(wz) / np.diff(t)])

    out_x = np.empty((n, N_STATES))
    out_s = np.empty((n, N_STATES))
    corr = np.empty(n)
    for k in range(n):
        if k:
            dt = t[k] - t[k - 1]
            j = k - 1
            wj = wz[j]
            turn = wj if abs(wj) >= wmin else 0.0
            th, ph = x[TH], x[PH]
            f = eye.copy()
            f[D, V] = dt
            f[V, BX] = -dt
            f[V, TH] = -dt * g * math.cos(th)
            f[TH, PH] = dt * turn
            f[PH, TH] = -dt * turn
            vabs = abs(x[V])
            x[D] += dt * (x[V] - wj * yw)
            x[V] += dt * ((a[j, 0] - x[BX]) + wj * wj * rx + wz_dot[j] * ry - g * math.sin(th))
            x[TH] = th + dt * turn * ph
            x[PH] = ph - dt * turn * th
            p = f @ p @ f.T
            p[V, V] += qa2 * dt
            p[BX, BX] += qb2 * dt
            p[BY, BY] += qb2 * dt
            p[BZ, BZ] += qb2 * dt
            p[TH, TH] += qth2 * vabs * dt
            p[PH, PH] += qph2 * vabs * dt
        # distance from the counts
        _update(x, p, h_dist, counts[k] * q - x[D], r_dist, eye)
        if w is not None:
            wk = wz[k]
            h = np.zeros(N_STATES)
            h[V] = wk
            h[BY] = 1.0
            h[PH] = g * math.cos(x[PH])
            z = a[k, 1] - wz_dot[k] * rx + wk * wk * ry
            _update(x, p, h, z - (x[V] * wk + g * math.sin(x[PH]) + x[BY]), r_lat, eye)
        if cfg.use_vertical:
            th, ph = x[TH], x[PH]
            h = np.zeros(N_STATES)
            # first order only: theta and phi get no gain from z (module docstring: vertical)
            h[BZ] = 1.0
            _update(x, p, h, a[k, 2] - (g * math.cos(th) * math.cos(ph) + x[BZ]), r_vert, eye)
        p = 0.5 * (p + p.T)
        out_x[k] = x
        d = np.sqrt(np.maximum(np.diag(p), 0.0))
        out_s[k] = d
        corr[k] = p[BX, TH] / (d[BX] * d[TH]) if d[BX] > 0 and d[TH] > 0 else 0.0
    return KalmanEstimate(bias=out_x[:, BX:BZ + 1].copy(), bias_sigma=out_s[:, BX:BZ + 1].copy(),
                          speed=out_x[:, V].copy(), speed_sigma=out_s[:, V].copy(),
                          grade=out_x[:, TH].copy(), grade_sigma=out_s[:, TH].copy(),
                          bank=out_x[:, PH].copy(), bank_sigma=out_s[:, PH].copy(),
                          corr_bx_grade=corr, prior_sigma=s0)
