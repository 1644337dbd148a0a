"""Ground truth at the physics rate: specific force, angular rate, pose, speed, steer, wheel angle.

Two modes (``compute_truth(ref, mode)``):

``kinematic``
    The reference path is fitted with C2 cubic splines (:mod:`accelcal.sim.path.spline`) and resampled
    at the physics rate. The chassis free joint is *prescribed*: qpos = (x, y, h_cg,
    yaw quaternion), qvel = (world linear velocity, body angular velocity), qacc =
    their time derivatives, and MuJoCo's ``mj_inverse`` computes the sensors. The
    ``accelerometer`` then reads the specific force at the ``imu`` site in the site
    frame, f = R^T (a_O - g) + alpha x r + omega x (omega x r) (Groves, *Principles of
    GNSS, Inertial and Multisensor Integrated Navigation Systems*, 2nd ed., eq. 2.165
    with the lever-arm terms of eq. 2.71), sideslip included because the velocity comes
    from the x, y splines, not from heading. A rigid car: no suspension or tyre effects; level
    on a flat road, on the surface of a graded or banked one (:func:`_follow_road`), or at the
    height and tilt a trajectory file gives (``pose``, :mod:`accelcal.sim.vehicle.pose`). Exact to rounding.

    Speed: instead of one ``mj_inverse`` per sample (Python loop, ~10 us each), a
    *replay model* holds ``BATCH`` independent copies of the chassis (free joint, same
    inertia, the ``imu`` site and its sensors) and one ``mj_inverse`` call evaluates
    ``BATCH`` samples. A chassis is the root of the car's kinematic tree, so its sensor
    values depend only on its own free-joint state: the copies give the same numbers as
    the full car (checked in the tests).

``dynamic``
    The full car (suspension, Ackermann steering, tyre contacts) is simulated with
    ``mj_step`` and follows the reference with the tracking controller of
    :mod:`accelcal.sim.vehicle.control`, updated at ``control_hz``; between updates its commands
    ramp linearly (first-order hold, so no steps in the specific force at the update
    instants) while ``mujoco.rollout`` advances ``physics_hz / control_hz`` steps in C and
    records the sensors at every physics step (Python stays out of the 1 kHz loop). A pre-roll of
    ``PREROLL_S`` seconds at the initial speed and heading lets the suspension settle
    before t = 0. The specific force is that of the integrated motion, not the ``accelerometer``
    sensor's explicit acceleration (:func:`_specific_force_of_motion`), and the encoder wheel's spin
    is that of a radial tyre (:func:`accelcal.sim.vehicle.tyre.radial_spin`). Tracking errors (lateral,
    speed) are recorded; a drive beyond
    ``TrackingBounds`` raises :class:`TrackingError` (a BadInput: the path asks for
    something this car cannot follow, exit 2).
"""
from __future__ import annotations

import copy
import functools
import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from accelcal.core.errors import BadInput
from accelcal.core.vocab import TRUTH_MODES
from accelcal.sim.vehicle import control as _control
from accelcal.sim.path import road as _road
from accelcal.sim.path import spline as _spline
from accelcal.sim.vehicle import tyre as _tyre
from accelcal.sim.vehicle.attitude import euler_zyx
from accelcal.sim.vehicle.pose import BodyPose, body_rates as _body_rates, quat_zyx as _quat_zyx
from accelcal.sim.vehicle import car as _vehicle
from accelcal.sim.path.reference import ReferencePath

GRAVITY = 9.81
BATCH = 500            # replay copies per mj_inverse call
PREROLL_S = 3.0        # dynamic: settling run-in before t = 0
DEFAULT_CONTROL_HZ = 50.0


class TrackingError(BadInput):
    """The dynamic car could not follow the reference within the bounds (CLI exit 2)."""


@dataclass(frozen=True)
class TrackingBounds:
    """A dynamic drive fails if its tracking errors exceed these (m, m/s)."""

    lateral_rms: float = 0.5
    lateral_max: float = 2.0
    speed_rms: float = 0.5
    speed_max: float = 3.0


@dataclass
class Truth:
    """Physics-rate truth; sensor-frame quantities in the nominal (imu site) frame.

    t (N,) s; f (N,3) specific force m/s^2; a_kin (N,3) = f + R^T g, kinematic
    acceleration (no gravity) m/s^2; w (N,3) angular rate rad/s; pos (N,3) imu site
    position, world m; quat (N,4) world-from-site (w, x, y, z); v (N,) speed of the
    reference point m/s; steer (N,) bicycle-equivalent front steer angle rad;
    wheel_angle (N,) rear-left wheel spin angle rad; tracking: errors vs the reference
    (zeros in kinematic mode); extra: mode-specific arrays (e.g. dynamic pitch).
    """

    t: np.ndarray
    f: np.ndarray
    a_kin: np.ndarray
    w: np.ndarray
    pos: np.ndarray
    quat: np.ndarray
    v: np.ndarray
    steer: np.ndarray
    wheel_angle: np.ndarray
    tracking: dict
    mode: str
    physics_hz: float
    extra: dict = field(default_factory=dict)
    #: the road's statistics (:meth:`accelcal.sim.path.road.RoadProfile.stats`); empty on a flat road
    surface: dict = field(default_factory=dict)

    ARRAYS = ("t", "f", "a_kin", "w", "pos", "quat", "v", "steer", "wheel_angle")

    def arrays(self) -> dict[str, np.ndarray]:
        out = {k: getattr(self, k) for k in self.ARRAYS}
        out.update({f"extra_{k}": v for k, v in self.extra.items()})
        return out

    @classmethod
    def from_arrays(cls, arrays: dict, meta: dict) -> "Truth":
        extra = {k[len("extra_"):]: np.asarray(v) for k, v in arrays.items() if k.startswith("extra_")}
        return cls(**{k: np.asarray(arrays[k]) for k in cls.ARRAYS}, tracking=dict(meta["tracking"]),
                   mode=meta["mode"], physics_hz=float(meta["physics_hz"]), extra=extra,
                   surface=dict(meta.get("surface", {})))


def compute_truth(ref: ReferencePath, mode: str = "kinematic", *, physics_hz: float = 1000.0,
                  vehicle: _vehicle.VehicleConfig | _vehicle.Vehicle | None = None,
                  control_hz: float = DEFAULT_CONTROL_HZ, bounds: TrackingBounds | None = None,
                  log: dict | None = None, pose: BodyPose | None = None) -> Truth:
    """Truth of a drive along ``ref`` (see the module docstring for the two modes).

    ``log`` (dynamic mode, diagnostics): a dict that receives the run's initial state and control
    vectors (:func:`accelcal.sim.vehicle.control.run`) and its model copy (``model``). ``pose``
    (kinematic mode, on a flat road): the chassis's height and tilt at ``ref``'s instants, prescribed
    in place of a level car (a trajectory file's full pose, :mod:`accelcal.sim.trajectory`)."""
    if mode not in TRUTH_MODES:
        raise BadInput(f"truth mode {mode!r} is not one of {', '.join(TRUTH_MODES)}", field="truth")
    if not isinstance(ref, ReferencePath):
        raise BadInput(f"expected a ReferencePath, got {type(ref).__name__}", field="scenario")
    ref.validate(str(ref.meta.get("scenario", "reference path")) if isinstance(ref.meta, dict) else "reference path")
    if not (isinstance(physics_hz, (int, float)) and math.isfinite(physics_hz) and 50.0 <= physics_hz <= 20000.0):
        raise BadInput(f"physics rate {physics_hz!r} Hz must be within 50..20000", field="physics_hz")
    veh = vehicle if isinstance(vehicle, _vehicle.Vehicle) else _vehicle.load(vehicle)
    spl = _spline.fit(ref)
    t = _spline.physics_times(spl.duration, physics_hz) + float(ref.t[0])
    road = _road_spec(ref)
    if pose is not None and (mode != "kinematic" or road is not None):
        raise BadInput("a prescribed pose needs the kinematic truth on a flat road", field="truth")
    if mode == "kinematic":
        return _kinematic(spl, t, veh, physics_hz, road, ref, pose)
    return _dynamic(spl, t, veh, physics_hz, control_hz, bounds or TrackingBounds(), road, ref, log)


# -- the road --------------------------------------------------------------------

#: Road realised beyond the path's ends, m (the dynamic pre-roll drives up to it).
ROAD_MARGIN = 10.0


def _road_spec(ref: ReferencePath):
    """The path's road (``meta["surface"]``, :mod:`accelcal.sim.path.road`), or None when flat."""
    meta = ref.meta if isinstance(ref.meta, dict) else {}
    d = meta.get("surface")
    if not d:
        return None
    spec = _road.RoadSpec.from_dict(d)
    return None if spec.is_flat else spec


def _realise_road(spec, ref: ReferencePath, s_min: float, s_max: float):
    """One drive's road: its roughness drawn from the scenario name and seed (:func:`accelcal.sim.path.road.road_rng`)."""
    meta = ref.meta if isinstance(ref.meta, dict) else {}
    rng = _road.road_rng(str(meta.get("scenario", "custom")), int(meta.get("seed", 0)))
    return _road.realise(spec, s_min - ROAD_MARGIN, s_max + ROAD_MARGIN, rng)


def _arc_length(speed: np.ndarray, dt: float, zero_at: int = 0) -> np.ndarray:
    s = _cumtrapz(speed, dt)
    return s - s[zero_at]


# -- kinematic -------------------------------------------------------------------

def replay_model_xml(veh: _vehicle.Vehicle, copies: int) -> str:
    """MJCF of ``copies`` independent chassis bodies with the car's inertia and imu sensors."""
    m = veh.model
    ch = m.body("chassis").id
    mass = float(m.body_mass[ch])
    inertia = " ".join(f"{v:.17g}" for v in m.body_inertia[ch])
    ipos = " ".join(f"{v:.17g}" for v in m.body_ipos[ch])
    iquat = " ".join(f"{v:.17g}" for v in m.body_iquat[ch])
    site = m.site("imu").id
    spos = " ".join(f"{v:.17g}" for v in m.site_pos[site])
    squat = " ".join(f"{v:.17g}" for v in m.site_quat[site])
    grav = " ".join(f"{v:.17g}" for v in m.opt.gravity)
    bodies, sensors = [], []
    for i in range(copies):
        bodies.append(f'<body name="c{i}"><freejoint/><inertial pos="{ipos}" quat="{iquat}" mass="{mass:.17g}" '
                      f'diaginertia="{inertia}"/><site name="s{i}" pos="{spos}" quat="{squat}"/></body>')
        sensors.append(f'<accelerometer site="s{i}"/><gyro site="s{i}"/>'
                       f'<framequat objtype="site" objname="s{i}"/><framepos objtype="site" objname="s{i}"/>')
    # Nothing but kinematics and sensors is needed: no constraints, springs or actuators
    # (they would only cost time; the sensors depend on qpos, qvel, qacc alone).
    flags = ('<flag constraint="disable" actuation="disable" contact="disable" energy="disable" '
             'spring="disable" damper="disable" frictionloss="disable" limit="disable" equality="disable"/>')
    return (f'<mujoco model="replay"><option timestep="{m.opt.timestep:.17g}" gravity="{grav}">{flags}</option>'
            f'<worldbody>{"".join(bodies)}</worldbody><sensor>{"".join(sensors)}</sensor></mujoco>')


@functools.lru_cache(maxsize=8)
def _replay_model(key: tuple, xml: str):
    model = mujoco.MjModel.from_xml_string(xml)
    return model


def _replay(veh: _vehicle.Vehicle, qpos: np.ndarray, qvel: np.ndarray, qacc: np.ndarray) -> np.ndarray:
    """mj_inverse over N prescribed chassis states -> (N, 13) [acc, gyro, quat, pos]."""
    xml = replay_model_xml(veh, BATCH)
    model = _replay_model((str(veh.path), veh.config.lever_arm), xml)
    data = mujoco.MjData(model)
    n = len(qpos)
    out = np.empty((n, 13))
    qp, qv, qa = data.qpos.reshape(BATCH, 7), data.qvel.reshape(BATCH, 6), data.qacc.reshape(BATCH, 6)
    sd = data.sensordata.reshape(BATCH, 13)
    for s in range(0, n, BATCH):
        e = min(n, s + BATCH)
        k = e - s
        qp[:k], qv[:k], qa[:k] = qpos[s:e], qvel[s:e], qacc[s:e]
        if k < BATCH:  # pad the last batch with a copy of its last sample
            qp[k:], qv[k:], qa[k:] = qpos[e - 1], qvel[e - 1], qacc[e - 1]
        mujoco.mj_inverse(model, data)
        out[s:e] = sd[:k]
    return out


def _kinematic(spl, t, veh, hz, road=None, ref=None, pose=None) -> Truth:
    p = veh.params
    smp = spl.sample(t)
    n = len(t)
    half = 0.5 * smp.yaw
    qpos = np.zeros((n, 7))
    qpos[:, 0:2] = smp.pos
    qpos[:, 2] = p.cg_height
    qpos[:, 3] = np.cos(half)
    qpos[:, 6] = np.sin(half)
    # free joint: linear dofs in the world frame, angular dofs in the body frame (MuJoCo
    # docs, "Floating objects"); the body stays level, so body z = world z.
    qvel = np.zeros((n, 6))
    qvel[:, 0:2] = smp.vel
    qvel[:, 5] = smp.yaw_rate
    qacc = np.zeros((n, 6))
    qacc[:, 0:2] = smp.acc
    qacc[:, 5] = smp.yaw_acc
    extra, surface, climb = {}, {}, 1.0
    if road is not None:
        extra, surface, climb = _follow_road(qpos, qvel, qacc, smp, t, hz, p, road, ref)
    if pose is not None:  # the given height and tilt of the chassis (BodyPose), not a level car
        ps = pose.sample(t)
        qpos[:, 2], qvel[:, 2], qacc[:, 2] = ps.z
        qpos[:, 3:7] = _quat_zyx(smp.yaw, ps.pitch[0], ps.roll[0])
        qvel[:, 3:6], qacc[:, 3:6] = _body_rates(ps.roll[0], ps.pitch[0], ps.roll[1], ps.pitch[1], smp.yaw_rate,
                                                 ps.roll[2], ps.pitch[2], smp.yaw_acc)
        # the wheel rolls the slope's length, as on a road's grade (_follow_road)
        climb = np.sqrt(1.0 + (ps.z[1] / np.maximum(smp.speed, 0.5)) ** 2)
    sd = _replay(veh, qpos, qvel, qacc)
    f, w, quat, pos = sd[:, 0:3], sd[:, 3:6], sd[:, 6:10], sd[:, 10:13]
    u, _ = smp.body_velocity()
    # kinematic bicycle steer that produces this yaw rate with a non-slipping rear axle
    # (Rajamani, *Vehicle Dynamics and Control*, eq. 2.31): tan(delta) = L r / u.
    moving = u > 0.5
    steer = np.where(moving, np.arctan2(p.wheelbase * smp.yaw_rate, np.where(moving, u, 1.0)), 0.0)
    # rear-left wheel centre forward speed u - r_z * y_w, rolled without slip
    # (on a grade the wheel rolls the slope's length: sqrt(1 + grade^2) per metre of plan)
    wheel_speed = (u - smp.yaw_rate * p.rl_wheel_y) * climb / p.wheel_radius
    wheel_angle = _cumtrapz(wheel_speed, 1.0 / hz)
    a_kin = f - _gravity_in_frame(quat, -float(veh.model.opt.gravity[2]))
    zeros = {"lateral_rms": 0.0, "lateral_max": 0.0, "speed_rms": 0.0, "speed_max": 0.0}
    return Truth(t=t - t[0], f=f, a_kin=a_kin, w=w, pos=pos, quat=quat, v=smp.speed, steer=steer,
                 wheel_angle=wheel_angle, tracking=zeros, mode="kinematic", physics_hz=float(hz),
                 extra=extra, surface=surface)


def _follow_road(qpos, qvel, qacc, smp, t, hz, p, road, ref):
    """Prescribe the rigid car on the road's smooth surface (grade and banking; in place).

    The kinematic car has no suspension, so it cannot ride roughness: the roughness is the dynamic
    mode's (:func:`_road_input`). The centre of mass stays ``cg_height`` above the road point under it
    (on a 5 % grade that is 0.12 % further from the surface than along the normal); the body pitches
    by -atan(grade) (nose up on a climb) and rolls by the bank angle. With s the path's arc length
    (plan view), s' = speed, s'' the tangential acceleration:
    z = h(s) + h_cg, z' = g s', z'' = g_s s'^2 + g s''; theta = -atan(g),
    theta' = -g_s s' / (1 + g^2), theta'' = -((g_ss s'^2 + g_s s'') (1 + g^2) - 2 g g_s^2 s'^2) / (1 + g^2)^2;
    phi = b(s), phi' = b_s s', phi'' = b_ss s'^2 + b_s s''.
    """
    speed = smp.speed
    moving = speed > 1e-9
    s_dd = np.where(moving, (smp.vel * smp.acc).sum(axis=1) / np.where(moving, speed, 1.0), 0.0)
    s = _arc_length(speed, 1.0 / hz)
    prof = _realise_road(road, ref, float(s.min()), float(s.max()))
    g, g1, g2 = prof.grade(s), prof.grade_d1(s), prof.grade_d2(s)
    b, b1, b2 = prof.bank(s), prof.bank_d1(s), prof.bank_d2(s)
    qpos[:, 2] = prof.elevation(s) + p.cg_height
    qvel[:, 2] = g * speed
    qacc[:, 2] = g1 * speed ** 2 + g * s_dd
    one = 1.0 + g * g
    pitch = -np.arctan(g)
    d_pitch = -g1 * speed / one
    dd_pitch = -((g2 * speed ** 2 + g1 * s_dd) * one - 2.0 * g * g1 ** 2 * speed ** 2) / one ** 2
    d_roll = b1 * speed
    dd_roll = b2 * speed ** 2 + b1 * s_dd
    qpos[:, 3:7] = _quat_zyx(smp.yaw, pitch, b)
    w, a = _body_rates(b, pitch, d_roll, d_pitch, smp.yaw_rate, dd_roll, dd_pitch, smp.yaw_acc)
    qvel[:, 3:6] = w
    qacc[:, 3:6] = a
    return {"grade": g}, prof.stats(), np.sqrt(one)


def _cumtrapz(y: np.ndarray, dt: float) -> np.ndarray:
    out = np.empty_like(y)
    out[0] = 0.0
    np.cumsum(0.5 * (y[1:] + y[:-1]) * dt, out=out[1:])
    return out


def _gravity_in_frame(quat: np.ndarray, g: float = GRAVITY) -> np.ndarray:
    """R(q)^T (0, 0, g): the up-pointing gravity magnitude along the frame axes, unit quaternions (N, 4, wxyz).

    The third row of R (Shuster 1993, eq. 159) is (2(xz - wy), 2(yz + wx), 1 - 2(x^2 + y^2)).
    """
    w, x, y, z = quat.T
    return g * np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=1)


# -- dynamic ---------------------------------------------------------------------

def _road_input(prof, ref_sig, s_all, model, veh):
    """The road patch under each tyre at every physics step: ``(mocap_pos (N, 4, 3), mocap_quat (N, 4, 4))``.

    Each tyre touches only its own patch (``contact_{w}`` pairs, models/car.xml), an infinite plane
    through the road point under the wheel's place on the reference (the car tracks it within
    centimetres), tilted to the road there: pitched by the grade plus the track's roughness slope,
    rolled by the bank. Height: elevation h(s_w) + y_w tan(bank) + roughness of the wheel's track,
    with s_w = s + x_w along the path (x_w, y_w the wheel's place in the chassis frame)."""
    offsets = _control.wheel_offsets(model)
    n = len(s_all)
    pos = np.empty((n, 4, 3))
    quat = np.empty((n, 4, 4))
    cy, sy = np.cos(ref_sig.yaw), np.sin(ref_sig.yaw)
    order = [model.body(f"road_{w}").mocapid[0] for w in _vehicle.WHEELS]
    for w, (xw, yw) in zip(_vehicle.WHEELS, offsets):
        sw = s_all + xw
        side = "left" if yw > 0 else "right"
        bank = prof.bank(sw)
        m = order[_vehicle.WHEELS.index(w)]
        pos[:, m, 0] = ref_sig.x + cy * xw - sy * yw
        pos[:, m, 1] = ref_sig.y + sy * xw + cy * yw
        pos[:, m, 2] = prof.elevation(sw) + yw * np.tan(bank) + prof.rough(sw, side)
        slope = prof.grade(sw) + prof.rough_slope(sw, side)
        quat[:, m] = _quat_zyx(ref_sig.yaw, -np.arctan(slope), bank)
    return pos, quat


def _dynamic(spl, t, veh, hz, control_hz, bounds, road=None, ref_path=None, log=None) -> Truth:
    # the drive's own copy: the tyre schedule writes the contacts' friction damping into it
    model = _copy_model(veh.model)
    if abs(model.opt.timestep * hz - 1.0) > 1e-9:
        model.opt.timestep = 1.0 / hz
    if not (isinstance(control_hz, (int, float)) and 1.0 <= control_hz <= hz):
        raise BadInput(f"control rate {control_hz!r} Hz must be within 1..{hz}", field="control_hz")
    k = int(round(hz / control_hz))
    if abs(k * control_hz - hz) > 1e-6 * hz:
        raise BadInput(f"physics rate {hz} Hz must be a multiple of the control rate {control_hz} Hz",
                       field="control_hz")
    n_pre = int(round(PREROLL_S * hz / k)) * k
    n_rec = len(t)
    # one physics step past the last recorded row: the specific force of row j is read from the
    # velocity step j -> j + 1 (:func:`_specific_force_of_motion`)
    n_ctrl = -(-(n_pre + n_rec + 1) // k)
    t_all = (np.arange(n_ctrl * k + 1) - n_pre) / hz + t[0]
    ref = _control.ReferenceSignals.from_spline(spl, t_all, preroll_end=t[0])
    road_in, prof, road_z = None, None, 0.0
    if road is not None:
        s_all = _arc_length(ref.speed, 1.0 / hz, zero_at=n_pre)
        prof = _realise_road(road, ref_path, float(s_all.min()), float(s_all.max()))
        ref.grade = prof.grade(s_all)
        road_in = _road_input(prof, ref, s_all, model, veh)
        road_z = float(prof.elevation(s_all[0]))
    data = mujoco.MjData(model)
    _control.initial_state(model, data, veh, ref, index=0, road_z=road_z)
    ctl = _control.Controller(veh, ref, dt=k / hz)
    sensordata = _control.run(model, data, ctl, n_ctrl, k, road=road_in, log=log)
    if log is not None:
        log["model"] = model
    rec = sensordata[n_pre:n_pre + n_rec]
    sl = veh.sensor_slices
    f = _specific_force_of_motion(sensordata[n_pre:n_pre + n_rec + 1, sl["imu_vel"]], rec[:, sl["imu_quat"]], hz,
                                  -float(veh.model.opt.gravity[2]))
    w = rec[:, sl["imu_gyro"]]
    quat = rec[:, sl["imu_quat"]]
    pos = rec[:, sl["imu_pos"]]
    cpos = rec[:, sl["chassis_pos"]]
    cquat = rec[:, sl["chassis_quat"]]
    cvel = rec[:, sl["chassis_vel"]]
    v = np.hypot(cvel[:, 0], cvel[:, 1])
    steer_l, steer_r = rec[:, sl["fl_steer_angle"]][:, 0], rec[:, sl["fr_steer_angle"]][:, 0]
    steer = _control.bicycle_steer(steer_l, steer_r, veh.params)
    deflection = _tyre_deflection(model, rec[:, sl["rl_hub_pos"]],
                                  None if road_in is None else tuple(a[n_pre:n_pre + n_rec] for a in road_in))
    spin = _tyre.radial_spin(np.diff(rec[:, sl["rl_angle"]][:, 0]), 0.5 * (deflection[1:] + deflection[:-1]),
                             veh.params.wheel_radius, veh.params.tyre_sag, veh.params.rolling_kappa)
    wheel_angle = np.concatenate([[0.0], np.cumsum(spin)])
    a_kin = f - _gravity_in_frame(quat, -float(veh.model.opt.gravity[2]))
    # tracking errors against the reference at the same instants (recorded part only)
    rs = ref.at(slice(n_pre, n_pre + n_rec))
    lat, spd = _control.tracking_errors(cpos[:, :2], v, rs)
    tracking = {"lateral_rms": float(np.sqrt(np.mean(lat ** 2))), "lateral_max": float(np.abs(lat).max()),
                "speed_rms": float(np.sqrt(np.mean(spd ** 2))), "speed_max": float(np.abs(spd).max()),
                "control_hz": float(control_hz), "preroll_s": n_pre / hz,
                "bounds": {k_: float(v_) for k_, v_ in bounds.__dict__.items()}}
    roll, pitch, _ = euler_zyx(cquat)
    # the encoder wheel's longitudinal slip: its rim speed omega r against its hub's forward speed, r the radius
    # the simulated sphere rolls on at this deflection (tyre.radial_spin), so the load swing is not counted as slip
    hub_speed = rec[:, sl["rl_hub_vel"]][:, 0]
    rim = veh.params.wheel_radius - 0.5 * (deflection - veh.params.tyre_sag)
    slip = _tyre.slip_ratio(rec[:, sl["rl_rate"]][:, 0] * rim, hub_speed)
    extra = {"pitch": pitch, "roll": roll, "lateral_error": lat, "speed_error": spd, "slip": slip,
             "deflection": deflection, "hub_speed": hub_speed}
    surface = {}
    if prof is not None:
        extra["grade"] = ref.grade[n_pre:n_pre + n_rec]
        surface = prof.stats()
    for name in ("lateral_rms", "lateral_max", "speed_rms", "speed_max"):
        if tracking[name] > getattr(bounds, name):
            raise TrackingError(f"dynamic tracking {name.replace('_', ' ')} {tracking[name]:.3f} exceeds the bound "
                                f"{getattr(bounds, name):.3f} ({'m' if 'lateral' in name else 'm/s'}); "
                                "the path asks for more than the car can follow (use --truth kinematic or a gentler "
                                "scenario)", field="truth")
    return Truth(t=t - t[0], f=f, a_kin=a_kin, w=w, pos=pos, quat=quat, v=v, steer=steer,
                 wheel_angle=wheel_angle, tracking=tracking, mode="dynamic", physics_hz=float(hz), extra=extra,
                 surface=surface)


def _tyre_deflection(model, hub: np.ndarray, road) -> np.ndarray:
    """The encoder tyre's radial deflection (m) at each step: its sphere's radius less the distance of the
    wheel centre ``hub`` (N, 3, world) from its road patch's plane, the contact's penetration (models/car.xml:
    the contact is the tyre). ``road``: that patch's ``(mocap_pos (N, 4, 3), mocap_quat (N, 4, 4))`` at the
    same steps, or None for the model's level patch."""
    radius = float(model.geom_size[model.geom("rl_tyre").id][0])
    body = model.body("road_rl")
    if road is None:
        p = np.broadcast_to(model.body_pos[body.id], hub.shape)
        q = np.broadcast_to(model.body_quat[body.id], (len(hub), 4))
    else:
        p, q = road[0][:, body.mocapid[0]], road[1][:, body.mocapid[0]]
    normal = _rotation(np.ascontiguousarray(q))[:, :, 2]
    return radius - np.einsum("ni,ni->n", normal, hub - p)


def _specific_force_of_motion(vel: np.ndarray, quat: np.ndarray, hz: float, g: float) -> np.ndarray:
    """The specific force of the integrated motion at the ``imu`` site, in the site frame: row j is
    R_j^T ((v_{j+1} - v_j) hz + (0, 0, g)), ``vel`` (N + 1, 3) the site's world velocity at each physics step.

    Why not MuJoCo's ``accelerometer``: it reads the *explicit* acceleration of the state (``qacc`` of
    mj_forward), while the ``implicitfast`` integrator moves the car by the acceleration with the damping
    forces taken implicitly, v_{j+1} = v_j + h (M - h D)^-1 f (MuJoCo documentation, Computation,
    "Numerical integration"). With the suspension's 1.8 kN s/m on a 20 kg carrier, h D / M = 0.09 at
    1 kHz: on a class C road the accelerometer disagreed with the second difference of the site's own
    positions by 1.0-5.5 % of the signal's RMS (x 2.6, y 1.0, z 5.5 %, 100 Hz, country-road, main
    23f60c5). The semi-implicit Euler step (p_{j+1} = p_j + h v_{j+1}) makes (v_{j+1} - v_j) / h exactly the
    second central difference of the body origin's positions about step j (at the lever-armed site, to
    second order in h: 0.002-0.012 % of the signal measured, tests/test_motion_truth.py), so this is the
    acceleration the car's motion had there (Hairer, Lubich & Wanner, *Geometric Numerical Integration*, 2nd ed., 2006,
    sec. I.1.2: the symplectic Euler method as a Stoermer-Verlet step)."""
    a = np.diff(vel, axis=0) * hz
    a[:, 2] += g
    return np.einsum("nji,nj->ni", _rotation(quat), a)


def _rotation(q: np.ndarray) -> np.ndarray:
    """World-from-frame rotation matrices (N, 3, 3) of unit quaternions (N, 4, wxyz) (Shuster 1993, eq. 159)."""
    w, x, y, z = q.T
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                     np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                     np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], 1)


def _copy_model(m):
    return copy.copy(m)
