"""Tracking controller for the dynamic truth mode, and the stepping loop around it.

Lateral: kinematic-bicycle feed-forward plus a Stanley-type feedback (Hoffmann et al.,
"Autonomous automobile trajectory tracking for off-road driving", ACC 2007, eq. 7),
written for the centre of mass: the car's course (direction of travel) is steered
toward the path course and the cross-track error e is removed through
atan(k_e e / (u + u_soft)). Feed-forward delta_ff = atan(L kappa) (Rajamani, *Vehicle
Dynamics and Control*, eq. 2.31) uses the path curvature ``STEER_PREVIEW_S`` ahead
to cover the steering servo lag. The bicycle angle is split into the Ackermann pair
cot(delta_l,r) = cot(delta) -/+ T / (2 L) (Gillespie, eq. 6-3).

Longitudinal: PI on speed with acceleration feed-forward and a small along-track
position term (which keeps the car in time with the reference):
F = m_eff (a_ref + k_v e_v + k_i int e_v) + F_roll, m_eff = m + 4 I_w / r^2.
Positive F drives the front wheels, negative F brakes all four (65/35 front/rear);
the brake torque fades out below ``BRAKE_FADE`` rad/s of wheel speed so it never
drives the wheel backwards; at rest (reference and car below 0.05 m/s) the wheels
are held by a wheel-speed damping torque.

The controller runs at ``control_hz`` (50 Hz by default, see accelcal.sim.vehicle.truth); :func:`run`
ramps its commands linearly between updates (a first-order hold, one update late) and advances
the physics with ``mujoco.rollout`` (C code, a control vector per physics step, sensors
recorded at every step), so Python never enters the 1 kHz loop. Holding the commands
steps the wheel torques at every update, and the specific force with them (lines at
``control_hz`` and its harmonics). Running the controller at the physics rate instead would
cost about as much Python time as the physics itself (~11 us per update against ~13 us per
step), and gives more, not less, specific force above 20 Hz (a 15 s slalom, lateral:
1.7e-3 m/s^2 RMS at 1 kHz updates against 0.7e-3 with the ramp at 50 Hz): sampling at
50 Hz and ramping also low-passes the feedback.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import rollout

from accelcal.core.progress import progress
from accelcal.sim.vehicle import tyre as _tyre
from accelcal.sim.vehicle import car as _vehicle

STEER_PREVIEW_S = 0.05
BRAKE_FADE = 0.5        # rad/s
HOLD_DAMPING = 2000.0   # N m s/rad per wheel at standstill
STEER_LIMIT = 0.6       # rad
TYRE_RAMP = 4          # sub-blocks per control period over which the tyre damping ramps
LOAD_TAU_S = 0.1       # s, low-pass of the tyre loads that schedule their slip stiffness
RAMP_TOL = 0.002       # relative change of a tyre's damping below which it is not ramped
GAINS = {"k_e": 1.5, "k_chi": 1.0, "u_soft": 1.0, "k_v": 1.5, "k_i": 0.5, "k_s": 0.3, "k_r": 0.05}


@dataclass
class ReferenceSignals:
    """Reference quantities at every physics instant of the run (pre-roll included)."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    course: np.ndarray      # direction of travel of the reference point, rad (heading when at rest)
    yaw: np.ndarray
    speed: np.ndarray
    accel: np.ndarray       # tangential acceleration, m/s^2
    curvature: np.ndarray   # 1/m, signed (left positive)
    grade: np.ndarray | None = None   # road grade (rise/run) under the reference point; None = level

    @classmethod
    def from_spline(cls, spl, t_all: np.ndarray, preroll_end: float) -> "ReferenceSignals":
        """Sample the spline; before ``preroll_end`` extrapolate straight at the start velocity."""
        inside = np.clip(t_all, preroll_end, preroll_end + spl.duration)
        s = spl.sample(inside)
        speed = s.speed
        vx, vy = s.vel[:, 0], s.vel[:, 1]
        moving = speed > 0.05
        course = np.where(moving, np.arctan2(vy, vx), s.yaw)
        course = _unwrap_like(course, s.yaw)
        safe = np.where(moving, speed, 1.0)
        accel = np.where(moving, (vx * s.acc[:, 0] + vy * s.acc[:, 1]) / safe, s.acc[:, 0] * np.cos(s.yaw)
                         + s.acc[:, 1] * np.sin(s.yaw))
        curv = np.where(moving, (vx * s.acc[:, 1] - vy * s.acc[:, 0]) / safe ** 3, 0.0)
        x, y = s.pos[:, 0].copy(), s.pos[:, 1].copy()
        pre = t_all < preroll_end
        dt = t_all - preroll_end
        x[pre] = x[pre] + speed[pre] * np.cos(course[pre]) * dt[pre]
        y[pre] = y[pre] + speed[pre] * np.sin(course[pre]) * dt[pre]
        accel[pre] = 0.0
        curv[pre] = 0.0
        beyond = t_all > preroll_end + spl.duration
        x[beyond] += speed[beyond] * np.cos(course[beyond]) * (t_all[beyond] - preroll_end - spl.duration)
        y[beyond] += speed[beyond] * np.sin(course[beyond]) * (t_all[beyond] - preroll_end - spl.duration)
        return cls(t_all, x, y, course, s.yaw, speed, accel, curv)

    def at(self, sl) -> "ReferenceSignals":
        return ReferenceSignals(*(getattr(self, f)[sl] for f in
                                  ("t", "x", "y", "course", "yaw", "speed", "accel", "curvature")),
                                grade=None if self.grade is None else self.grade[sl])


def _unwrap_like(angle, ref):
    """Shift each angle by multiples of 2 pi to be within pi of ``ref`` (continuous like yaw)."""
    return ref + (angle - ref + np.pi) % (2 * np.pi) - np.pi


def ackermann(delta: float, wheelbase: float, track: float) -> tuple[float, float]:
    """(left, right) knuckle angles for the bicycle angle ``delta`` (Gillespie eq. 6-3)."""
    if abs(delta) < 1e-9:
        return 0.0, 0.0
    cot = 1.0 / math.tan(delta)
    h = track / (2.0 * wheelbase)
    return math.atan(1.0 / (cot - h)), math.atan(1.0 / (cot + h))


def bicycle_steer(left: np.ndarray, right: np.ndarray, params) -> np.ndarray:
    """Inverse of :func:`ackermann`: cot(delta) = (cot(l) + cot(r)) / 2, as tan for safety at 0."""
    tl, tr = np.tan(left), np.tan(right)
    s = tl + tr
    safe = np.where(np.abs(s) > 1e-12, s, 1.0)
    return np.where(np.abs(s) > 1e-12, np.arctan(2.0 * tl * tr / safe), 0.0)


def tracking_errors(pos_xy: np.ndarray, v: np.ndarray, ref: ReferenceSignals):
    """(lateral, speed) errors: lateral = offset along the path's left normal (m), speed = v - v_ref."""
    dx, dy = pos_xy[:, 0] - ref.x, pos_xy[:, 1] - ref.y
    lat = -np.sin(ref.course) * dx + np.cos(ref.course) * dy
    return lat, v - ref.speed


def settled_state(model, veh) -> np.ndarray:
    """Joint positions of the car settled at rest at the origin (suspension and tyre sag)."""
    key = (str(veh.path), veh.config, float(model.opt.timestep))
    cached = _SETTLED.get(key)
    if cached is not None:
        return cached
    q = _vehicle.settle(model).qpos.copy()
    q[0:2] = 0.0
    q[3:7] = (1.0, 0.0, 0.0, 0.0)
    _SETTLED[key] = q
    return q


_SETTLED: dict = {}


def initial_state(model, data, veh, ref: ReferenceSignals, index: int = 0, road_z: float = 0.0) -> None:
    """Put the settled car on the reference at ``index`` with its speed and wheel spin, ``road_z`` m up
    and pitched to the road's grade there (the pre-roll settles the rest)."""
    q = settled_state(model, veh)
    data.qpos[:] = q
    data.qpos[0], data.qpos[1] = ref.x[index], ref.y[index]
    data.qpos[2] += road_z
    yaw = float(ref.yaw[index])
    pitch = -math.atan(float(ref.grade[index])) if ref.grade is not None else 0.0
    # world-from-body q = q_z(yaw) q_y(pitch) (z-y-x convention, Diebel 2006 eq. 290)
    cy, sy, cp, sp = math.cos(yaw / 2), math.sin(yaw / 2), math.cos(pitch / 2), math.sin(pitch / 2)
    data.qpos[3:7] = (cy * cp, -sy * sp, cy * sp, sy * cp)
    data.qvel[:] = 0.0
    v = float(ref.speed[index])
    c = float(ref.course[index])
    data.qvel[0], data.qvel[1] = v * math.cos(c), v * math.sin(c)
    r = veh.params.wheel_radius
    for w in ("fl", "fr", "rl", "rr"):
        data.qvel[model.joint(f"{w}_spin").dofadr[0]] = v / r
    data.ctrl[:] = 0.0
    mujoco.mj_forward(model, data)


class Controller:
    """Stanley + PI/feed-forward tracking controller; call :meth:`update` at each control instant."""

    def __init__(self, veh, ref: ReferenceSignals, dt: float, gains: dict | None = None):
        self.veh, self.ref, self.dt = veh, ref, dt
        self.g = dict(GAINS, **(gains or {}))
        p = veh.params
        self.L, self.T, self.r, self.b = p.wheelbase, p.track, p.wheel_radius, p.cg_to_rear
        self.m_eff = p.mass + 4.0 * p.wheel_inertia / p.wheel_radius ** 2
        self.mass_g = p.mass * -float(veh.model.opt.gravity[2])
        m = veh.model
        self.spin = [int(m.joint(f"{w}_spin").dofadr[0]) for w in ("fl", "fr", "rl", "rr")]
        self.roll_c = sum(float(m.dof_damping[j]) for j in self.spin) / p.wheel_radius ** 2
        a = veh.actuator_ids
        self.a_steer = (a["steer_fl"], a["steer_fr"])
        self.a_torque = [a["torque_fl"], a["torque_fr"], a["torque_rl"], a["torque_rr"]]
        self.integ = 0.0
        self.tyres = None        # a tyre.Schedule, set by run() once the contacts exist
        self.b_tyre = None       # its friction damping for the next period
        self.wheel_y = wheel_offsets(m)[:, 1].tolist()
        self._grade = [0.0] * len(ref.t) if ref.grade is None else ref.grade.tolist()
        # python lists: scalar indexing of lists is far cheaper than of numpy arrays
        self._x, self._y = ref.x.tolist(), ref.y.tolist()
        self._course, self._speed = ref.course.tolist(), ref.speed.tolist()
        self._accel, self._curv = ref.accel.tolist(), ref.curvature.tolist()
        self.preview = 0
        self.hz = 1.0 / (ref.t[1] - ref.t[0]) if len(ref.t) > 1 else 1000.0
        self.preview = int(round(STEER_PREVIEW_S * self.hz))
        self.n = len(ref.t)

    def update(self, data, i: int, loads=None) -> None:
        """Commands for physics step ``i``; ``loads`` the tyres' mean normal forces (N) over the last
        control period, which schedule the tyre slip stiffness (:mod:`accelcal.sim.vehicle.tyre`)."""
        g = self.g
        qpos, qvel = data.qpos, data.qvel
        px, py = float(qpos[0]), float(qpos[1])
        qw, qz = float(qpos[3]), float(qpos[6])
        qx, qy = float(qpos[4]), float(qpos[5])
        yaw = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
        vx, vy = float(qvel[0]), float(qvel[1])
        c, s = math.cos(yaw), math.sin(yaw)
        u = c * vx + s * vy
        speed = math.hypot(vx, vy)
        rx, ry, rc = self._x[i], self._y[i], self._course[i]
        dx, dy = px - rx, py - ry
        e_lat = -math.sin(rc) * dx + math.cos(rc) * dy
        e_s = math.cos(rc) * dx + math.sin(rc) * dy
        # steering -------------------------------------------------------------
        j = min(i + self.preview, self.n - 1)
        kappa = self._curv[j]
        delta_ff = math.atan(self.L * kappa)
        if speed > 0.3:
            chi = math.atan2(vy, vx)
        else:
            chi = yaw + math.atan(self.b * kappa)
        e_chi = (chi - rc + math.pi) % (2 * math.pi) - math.pi
        yaw_rate = float(qvel[5])
        if self.tyres is not None and loads is not None:
            self.b_tyre = self.tyres.target([u - yaw_rate * y for y in self.wheel_y], loads)
        delta = (delta_ff - g["k_chi"] * e_chi - math.atan(g["k_e"] * e_lat / (abs(u) + g["u_soft"]))
                 - g["k_r"] * (yaw_rate - self._speed[i] * self._curv[i]))
        delta = max(-STEER_LIMIT, min(STEER_LIMIT, delta))
        dl, dr = ackermann(delta, self.L, self.T)
        ctrl = data.ctrl
        ctrl[self.a_steer[0]] = dl
        ctrl[self.a_steer[1]] = dr
        # longitudinal -----------------------------------------------------------
        v_ref = self._speed[i]
        a_ref = self._accel[i]
        v_cmd = max(0.0, v_ref - g["k_s"] * e_s)
        e_v = v_cmd - u
        w = [float(qvel[k]) for k in self.spin]
        if v_ref < 0.05 and abs(u) < 0.05 and a_ref <= 0.0:
            self.integ = 0.0
            for k, a in enumerate(self.a_torque):
                ctrl[a] = -HOLD_DAMPING * w[k]
            return
        self.integ = max(-2.0, min(2.0, self.integ + e_v * self.dt))
        grade = self._grade[i]
        # the weight's component along the road (m g sin(atan(grade))) is fed forward, the PI trims the rest
        force = (self.m_eff * (a_ref + g["k_v"] * e_v + g["k_i"] * self.integ) + self.roll_c * u
                 + self.mass_g * grade / math.sqrt(1.0 + grade * grade))
        r = self.r
        if force >= 0.0:
            t = 0.5 * force * r
            ctrl[self.a_torque[0]] = t
            ctrl[self.a_torque[1]] = t
            ctrl[self.a_torque[2]] = 0.0
            ctrl[self.a_torque[3]] = 0.0
        else:
            tf, tr = -0.65 * 0.5 * force * r, -0.35 * 0.5 * force * r
            for k, tb in enumerate((tf, tf, tr, tr)):
                fade = max(-1.0, min(1.0, w[k] / BRAKE_FADE))
                ctrl[self.a_torque[k]] = -tb * fade


def wheel_offsets(model) -> np.ndarray:
    """(x, y) of each wheel centre (fl, fr, rl, rr) from the chassis origin, m (chassis frame, at qpos0): (4, 2)."""
    d = mujoco.MjData(model)
    mujoco.mj_kinematics(model, d)
    ch = d.xpos[model.body("chassis").id]
    return np.array([d.xpos[model.body(f"{w}_wheel").id][:2] - ch[:2] for w in ("fl", "fr", "rl", "rr")])


def run(model, data, ctl: Controller, n_ctrl: int, k: int, road=None, log: dict | None = None) -> np.ndarray:
    """Run ``n_ctrl`` control periods of ``k`` physics steps; return sensordata at every step.

    ``road``: ``(mocap_pos (n_ctrl k, 4, 3), mocap_quat (n_ctrl k, 4, 4))``, the road patch under each
    tyre at every physics step (:mod:`accelcal.sim.path.road`), passed to ``mujoco.rollout`` beside the
    controls; ``None`` leaves the patches where the model puts them (a level road at z = 0).
    ``model`` is written to (the tyres' friction damping): pass the drive's own copy. ``log`` (a dict)
    receives the initial state, every physics step's control vector and every period's tyre damping
    (``initial_state``, ``control``, ``control_spec``, ``tyre_b``, ``k``): benchmarks/truth.py
    replays them open loop as its ceiling.

    Row ``j`` is the sensordata computed at the state of physics step ``j`` (MuJoCo
    evaluates sensors in mj_forward, before integrating), i.e. at time t0 + j dt.

    First-order hold: over the ``k`` steps of period ``c`` the commands ramp linearly from
    those of update ``c - 1`` to those of update ``c``, reached at the period's last step
    (causal: one update of delay). The commands are continuous, so the wheel torques and
    the specific force no longer step at the updates.
    """
    spec = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
    ns = mujoco.mj_stateSize(model, spec)
    out = np.empty((n_ctrl * k, model.nsensordata))
    init = np.empty((1, ns))
    warm = np.empty((1, model.nv))
    nu = model.nu
    if road is None:
        cspec = int(mujoco.mjtState.mjSTATE_CTRL)
        ctrl = np.empty((1, k, nu))
    else:
        cspec = int(mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_MOCAP_POS
                    | mujoco.mjtState.mjSTATE_MOCAP_QUAT)
        mpos, mquat = road
        nm = model.nmocap
        ctrl = np.empty((1, k, nu + 7 * nm))
        data.mocap_pos[:] = mpos[0]
        data.mocap_quat[:] = mquat[0]
        mujoco.mj_forward(model, data)
    ctl.tyres = _tyre.Schedule(model, data)
    load_cols = [model.sensor(f"{w}_load").adr[0] for w in ("fl", "fr", "rl", "rr")]
    loads = [float(data.sensordata[c]) for c in load_cols]
    # The tyre damping changes every update too: ramped over TYRE_RAMP sub-blocks of the period
    # (a step would step the tyre forces, and the specific force with them, at the control rate).
    load_gain = 1.0 - math.exp(-k * model.opt.timestep / LOAD_TAU_S)
    sub = TYRE_RAMP if k % TYRE_RAMP == 0 else 1
    b_prev = None
    state = np.empty((1, k, ns))
    ramp = (np.arange(1, k + 1) / k)[:, None]
    prev = None
    if log is not None:
        log["initial_state"] = np.empty(ns)
        mujoco.mj_getState(model, data, log["initial_state"], spec)
        log["control"] = np.empty((n_ctrl * k, ctrl.shape[2]))
        log["control_spec"] = cspec
        log["tyre_b"] = np.empty((n_ctrl, 4))
        log["k"] = k
    ro = rollout.Rollout(nthread=0)
    try:
        for c in progress(range(n_ctrl), total=n_ctrl, desc="dynamic truth", unit="update"):
            ctl.update(data, c * k, loads)
            cmd = data.ctrl.copy()
            if prev is None:
                prev = cmd
            np.multiply(ramp, cmd - prev, out=ctrl[0, :, :nu])
            ctrl[0, :, :nu] += prev
            prev = cmd
            if road is not None:
                ctrl[0, :, nu:nu + 3 * nm] = mpos[c * k:(c + 1) * k].reshape(k, -1)
                ctrl[0, :, nu + 3 * nm:] = mquat[c * k:(c + 1) * k].reshape(k, -1)
            b_new = ctl.b_tyre
            if log is not None:
                log["control"][c * k:(c + 1) * k] = ctrl[0]
                log["tyre_b"][c] = b_new
            if b_prev is None:
                b_prev = b_new
            block = out[c * k:(c + 1) * k]
            # a change below RAMP_TOL of every tyre's damping is applied at once (one rollout call)
            n_sub = sub if any(abs(q - p) > RAMP_TOL * abs(p) for p, q in zip(b_prev, b_new)) else 1
            ks = k // n_sub
            for j in range(n_sub):
                f = (j + 1) / n_sub
                ctl.tyres.apply([p + f * (q - p) for p, q in zip(b_prev, b_new)])
                mujoco.mj_getState(model, data, init[0], spec)
                warm[0] = data.qacc_warmstart
                ro.rollout([model], [data], init, ctrl[:, j * ks:(j + 1) * ks], control_spec=cspec, skip_checks=True,
                           nstep=ks, initial_warmstart=warm, state=state[:, :ks],
                           sensordata=block[j * ks:(j + 1) * ks].reshape(1, ks, -1), chunk_size=1)
            b_prev = b_new
            # the tyres' loads, low-passed (LOAD_TAU_S): wheel hop (11 Hz) would otherwise step the
            # stiffness schedule from one update to the next
            loads = [a + load_gain * (m - a) for a, m in zip(loads, (block[:, load_cols].sum(axis=0) / k).tolist())]
    finally:
        ro.close()
    return out
