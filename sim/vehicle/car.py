"""The MuJoCo vehicle: model loading, configuration and the parameters read back from it.

A vehicle is an MJCF file in ``models/`` (``car`` -> ``models/car.xml``) or a path to
one, plus a lever arm: the position of the ``imu`` site (the nominal sensor frame)
relative to the chassis centre of mass, in the chassis frame (x forward, y left,
z up). Every geometric and inertial parameter the rest of the code needs (mass,
wheelbase, track, wheel radius, centre-of-mass height, suspension stiffness) is
read back from the compiled model, never duplicated by hand, so editing the XML is
enough to change the car.

The model contract (names the code relies on): a free joint ``root`` on the body
``chassis`` whose origin is the centre of mass; a site ``imu``; sensors
``imu_acc, imu_gyro, imu_quat, imu_pos, imu_vel, rl_hub_pos, chassis_pos, chassis_quat, chassis_vel,
rl_angle, rl_rate, rl_hub_vel, fl_steer_angle, fr_steer_angle, {fl,fr,rl,rr}_load`` (touch: the tyre's
normal force); suspension slide joints
``{fl,fr,rl,rr}_susp``; spin hinges
``{fl,fr,rl,rr}_spin``; steering hinges ``fl_steer, fr_steer``; actuators ``steer_fl, steer_fr,
torque_fl, torque_fr, torque_rl, torque_rr``; wheel geoms ``{fl,fr,rl,rr}_tyre`` (spheres) that touch
nothing but their own road patch: mocap bodies ``road_{fl,fr,rl,rr}`` with plane geoms
``patch_{fl,fr,rl,rr}`` and explicit contact pairs ``contact_{fl,fr,rl,rr}`` (the truth stage moves
each patch to the road surface under its wheel, :mod:`accelcal.sim.path.road`).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from accelcal.core.errors import BadInput
from accelcal.core.resources import data_dir, display_path

MODELS_DIR = data_dir("vehicle")
DEFAULT_MODEL = "car"
#: Default imu lever arm from the centre of mass (m, chassis frame): a console-mounted
#: module ahead of, left of and above the CoM, so that rotation terms are visible.
DEFAULT_LEVER_ARM = (0.40, 0.20, 0.15)
#: The MJCF key (``<custom><numeric name=... data=.../></custom>``) of the tyre's effective rolling radius
#: slope kappa: r_eff = R - kappa * deflection (the encoder wheel's spin, :func:`accelcal.sim.vehicle.tyre.radial_spin`).
ROLLING_KAPPA_KEY = "tyre_rolling_kappa"
#: kappa of a model without the key: the slope of MF-Tyre 6.1's effective rolling radius at its nominal load,
#: F_reff + D_reff B_reff / (1 + B_reff^2) = 0.0739 + 0.2583 * 8.386 / (1 + 8.386^2) = 0.104 (Pacejka & Besselink,
#: *Tire and Vehicle Dynamics*, 3rd ed., 2012, eq. A3.6, R_e = R_Omega - (F_z0 / C_z)(F_reff F_z / F_z0 +
#: D_reff arctan(B_reff F_z / F_z0)), with F_z / C_z the deflection; B_reff, D_reff, F_reff = 8.386, 0.25826,
#: 0.07394, the values of the MF 6.1 example tyre file as a public tyre library (TyreDyn) carries them as
#: defaults, not checked against the book). 0.11 at this car's 0.92 F_z0 rear static load. A radial tyre's
#: steel belt barely stretches, so its rolling radius moves with a tenth of the deflection, where
#: MuJoCo's sphere rolls on R - deflection / 2 (kappa 0.5).
DEFAULT_ROLLING_KAPPA = 0.1

WHEELS = ("fl", "fr", "rl", "rr")
SENSORS = ("imu_acc", "imu_gyro", "imu_quat", "imu_pos", "imu_vel", "rl_hub_pos", "chassis_pos", "chassis_quat",
           "chassis_vel", "rl_angle", "rl_rate", "rl_hub_vel", "fl_steer_angle", "fr_steer_angle",
           "fl_load", "fr_load", "rl_load", "rr_load")
ACTUATORS = ("steer_fl", "steer_fr", "torque_fl", "torque_fr", "torque_rl", "torque_rr")


@dataclass(frozen=True)
class VehicleConfig:
    """What selects and configures a vehicle; validated by :func:`load`.

    model : a name in ``models/`` (without ``.xml``) or a path to an MJCF file.
    lever_arm : imu site position from the centre of mass, chassis frame, m.
    """

    model: str = DEFAULT_MODEL
    lever_arm: tuple[float, float, float] = DEFAULT_LEVER_ARM

    def to_dict(self) -> dict:
        return {"model": self.model, "lever_arm": list(self.lever_arm)}


@dataclass(frozen=True)
class VehicleParams:
    """Parameters read back from the compiled model (SI units)."""

    mass: float                 # total, kg
    sprung_mass: float          # chassis body only, kg
    wheelbase: float            # m, front to rear axle
    track: float                # m, left to right wheel centres
    wheel_radius: float         # m, effective rolling radius at static load (measured free rolling)
    tyre_radius: float          # m, the tyre sphere's radius (unloaded)
    cg_height: float            # m, chassis origin (the sprung body's centre of mass) above the road at rest
    com_height: float           # m, the whole car's centre of mass above the road at rest (unsprung parts included)
    com_x: float                # m, the whole car's centre of mass ahead of the chassis origin
    cg_to_front: float          # m, CoM to front axle
    cg_to_rear: float           # m, CoM to rear axle
    spring_k: float             # N/m per corner
    damper_c: float             # N s/m per corner
    unsprung_mass: float        # kg per corner (carrier, knuckle, wheel)
    tyre_k: float               # N/m, tyre radial stiffness per corner, measured: static load / sag
    tyre_sag: float             # m, the rear-left tyre's radial deflection at rest (measured)
    rolling_kappa: float        # d r_eff / d deflection of the tyre the encoder wheel is (ROLLING_KAPPA_KEY)
    tyre_c: float               # N s/m, tyre radial damping per corner (the contact's damping, same scale)
    arb_front: float            # N/m, front anti-roll bar as a spring on (z_left - z_right)
    arb_rear: float             # N/m, rear anti-roll bar
    wheel_inertia: float        # kg m^2 about the spin axis, incl. armature
    bounce_hz: float            # body bounce natural frequency sqrt(4k/m_s)/(2 pi)
    rl_wheel_y: float           # m, lateral position of the encoder (rear left) wheel

    def to_dict(self) -> dict:
        return {k: float(v) for k, v in self.__dict__.items()}


@dataclass
class Vehicle:
    """A compiled model with its config, parameters and the ids the code uses."""

    config: VehicleConfig
    path: Path
    model: object                     # mujoco.MjModel (lever arm applied)
    params: VehicleParams
    sensor_slices: dict = field(default_factory=dict)   # sensor name -> slice of sensordata
    actuator_ids: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.path.stem

    def meta(self) -> dict:
        """The drive metadata ``vehicle`` entry: model name, parameters, lever arm, and the world's
        gravity (m/s^2, the model's ``option/@gravity``): the local g a user knows from the place
        of the recording, which a standstill check of |f| = g needs."""
        return {"model": self.name, "path": _display_path(self.path),
                "lever_arm": list(self.config.lever_arm), "params": self.params.to_dict(),
                "gravity": float(-self.model.opt.gravity[2])}


def resolve_model_path(model: str) -> Path:
    """``car`` -> ``models/car.xml``; a path is taken as is. BadInput if it does not exist."""
    if not isinstance(model, str) or not model:
        raise BadInput(f"vehicle model must be a non-empty string, got {model!r}", field="vehicle.model")
    p = Path(model)
    if p.suffix.lower() != ".xml" and "/" not in model and "\\" not in model:
        p = MODELS_DIR / f"{model}.xml"
    if not p.is_file():
        known = ", ".join(sorted(q.stem for q in MODELS_DIR.glob("*.xml")))
        raise BadInput(f"vehicle model file {str(p)!r} does not exist (models in {MODELS_DIR.name}/: {known})",
                       field="vehicle.model")
    return p.resolve()


def load(config: VehicleConfig | None = None) -> Vehicle:
    """Compile the vehicle model and apply the lever arm; raise BadInput on any problem.

    Models are cached per (file, lever arm); callers must not mutate ``Vehicle.model``.
    """
    config = config or VehicleConfig()
    lever = _validate_lever_arm(config.lever_arm)
    path = resolve_model_path(config.model)
    stat = path.stat()
    return _load_cached(str(path), stat.st_mtime_ns, stat.st_size, lever, config.model)


@functools.lru_cache(maxsize=16)
def _load_cached(path: str, _mtime: int, _size: int, lever: tuple, model_name: str) -> Vehicle:
    try:
        model = mujoco.MjModel.from_xml_path(path)
    except (ValueError, RuntimeError) as exc:  # mujoco raises ValueError for XML/compile errors
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise BadInput(f"broken MJCF: {first}", source=path) from None
    _check_contract(model, path)
    # Move the site in the spec and recompile: writing MjModel.site_pos is not enough, because
    # the compiler marks a site at its body origin "sameframe" and then ignores site_pos.
    spec = mujoco.MjSpec.from_file(path)
    spec.site("imu").pos = np.asarray(lever, dtype=float)
    model = spec.compile()
    params = _read_params(model, _rolling_kappa(model, path))
    sl = {}
    for name in SENSORS:
        s = model.sensor(name)
        sl[name] = slice(int(s.adr[0]), int(s.adr[0] + s.dim[0]))
    act = {name: model.actuator(name).id for name in ACTUATORS}
    return Vehicle(VehicleConfig(model_name, lever), Path(path), model, params, sl, act)


def _rolling_kappa(model, path: str) -> float:
    """The MJCF's ``<custom><numeric name="tyre_rolling_kappa">``, or :data:`DEFAULT_ROLLING_KAPPA` without one;
    BadInput naming the file and key when it is not one number in [0, 1]."""
    i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, ROLLING_KAPPA_KEY)
    if i < 0:
        return DEFAULT_ROLLING_KAPPA
    a, n = int(model.numeric_adr[i]), int(model.numeric_size[i])
    vals = model.numeric_data[a:a + n]
    if n != 1 or not (math.isfinite(float(vals[0])) and 0.0 <= float(vals[0]) <= 1.0):
        raise BadInput(f"must be one number in [0, 1] (the effective rolling radius's slope against the tyre's "
                       f"deflection), got {vals.tolist()}", source=path, field=f"custom/numeric {ROLLING_KAPPA_KEY}")
    return float(vals[0])


def _validate_lever_arm(lever) -> tuple[float, float, float]:
    try:
        arr = np.asarray(lever, dtype=float)
    except (TypeError, ValueError):
        raise BadInput(f"lever arm {lever!r} is not three numbers", field="vehicle.lever_arm") from None
    if arr.shape != (3,) or not np.isfinite(arr).all():
        raise BadInput(f"lever arm {lever!r} must be three finite numbers (m)", field="vehicle.lever_arm")
    if np.abs(arr).max() > 3.0:
        raise BadInput(f"lever arm {arr.tolist()} is outside the car (|component| > 3 m)",
                       field="vehicle.lever_arm")
    return tuple(float(v) for v in arr)


def _check_contract(model, path: str) -> None:
    need = [("body", "chassis", mujoco.mjtObj.mjOBJ_BODY), ("joint", "root", mujoco.mjtObj.mjOBJ_JOINT),
            ("site", "imu", mujoco.mjtObj.mjOBJ_SITE)]
    need += [("sensor", n, mujoco.mjtObj.mjOBJ_SENSOR) for n in SENSORS]
    need += [("actuator", n, mujoco.mjtObj.mjOBJ_ACTUATOR) for n in ACTUATORS]
    need += [("joint", f"{w}_{j}", mujoco.mjtObj.mjOBJ_JOINT) for w in WHEELS for j in ("susp", "spin")]
    need += [("body", f"road_{w}", mujoco.mjtObj.mjOBJ_BODY) for w in WHEELS]
    need += [("pair", f"contact_{w}", mujoco.mjtObj.mjOBJ_PAIR) for w in WHEELS]
    need += [("joint", f"{w}_steer", mujoco.mjtObj.mjOBJ_JOINT) for w in ("fl", "fr")]
    need += [("geom", f"{w}_tyre", mujoco.mjtObj.mjOBJ_GEOM) for w in WHEELS]
    for kind, name, obj in need:
        if mujoco.mj_name2id(model, obj, name) < 0:
            raise BadInput(f"MJCF lacks the {kind} {name!r} that the vehicle contract requires", source=path)
    if model.jnt_type[model.joint("root").id] != mujoco.mjtJoint.mjJNT_FREE:
        raise BadInput("joint 'root' must be a free joint", source=path)
    if model.body("chassis").parentid[0] != 0:
        raise BadInput("body 'chassis' must be a child of the world body", source=path)
    tyres = {model.geom(f"{w}_tyre").id for w in WHEELS}
    for g in range(model.ngeom):
        if g in tyres or model.geom_bodyid[g] == 0:
            continue
        if model.geom_contype[g] or model.geom_conaffinity[g]:
            raise BadInput(f"geom {model.geom(g).name or g!r} on the car collides (contype/conaffinity "
                           "non-zero); only the tyres may touch the road", source=path)
    for w in WHEELS:
        b = model.body(f"road_{w}")
        if b.mocapid[0] < 0:
            raise BadInput(f"body 'road_{w}' must be a mocap body (the road patch under the {w} tyre)", source=path)
        pair = model.pair(f"contact_{w}")
        ends = {int(pair.geom1[0]), int(pair.geom2[0])}
        if model.geom(f"{w}_tyre").id not in ends or not any(model.geom_bodyid[g] == b.id for g in ends):
            raise BadInput(f"pair 'contact_{w}' must join the geom '{w}_tyre' and a geom of body 'road_{w}'",
                           source=path)
    for g in tyres:
        if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_SPHERE:
            raise BadInput(f"tyre geom {model.geom(g).name!r} must be a sphere", source=path)


def _read_params(model, kappa: float) -> VehicleParams:
    d = mujoco.MjData(model)
    mujoco.mj_kinematics(model, d)
    mujoco.mj_comPos(model, d)          # subtree_com: the whole car's centre of mass
    centre = {w: d.xpos[model.body(f"{w}_wheel").id].copy() for w in WHEELS}
    radius = float(model.geom_size[model.geom("rl_tyre").id][0])
    chassis = model.body("chassis").id
    front_x = 0.5 * (centre["fl"][0] + centre["fr"][0])
    rear_x = 0.5 * (centre["rl"][0] + centre["rr"][0])
    cg = d.xipos[chassis]
    susp = model.joint("rl_susp")
    spin = model.joint("rl_spin")
    k = float(model.jnt_stiffness[susp.id])
    ms = float(model.body_mass[chassis])
    carrier = model.body("rl_carrier").id
    sag, load, rolling = _tyre_measure(model)
    ground = centre["rl"][2] - (radius - sag)
    pair = model.pair("contact_rl").id
    ref = model.pair_solref[pair]
    tyre_k = load / sag
    # the contact's damping scales like its stiffness (MuJoCo's soft constraint, solref in the direct
    # (-stiffness, -damping) form): c = k * damping / stiffness
    tyre_c = float(tyre_k * ref[1] / ref[0]) if ref[0] < 0 and ref[1] < 0 else float("nan")
    com = d.subtree_com[chassis]
    arb = {}
    for axle in ("front", "rear"):
        t = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, f"arb_{axle}")
        arb[axle] = float(model.tendon_stiffness[t]) if t >= 0 else 0.0
    return VehicleParams(
        mass=float(model.body_subtreemass[chassis]),
        sprung_mass=ms,
        wheelbase=float(front_x - rear_x),
        track=float(centre["fl"][1] - centre["fr"][1]),
        wheel_radius=rolling,
        tyre_sag=sag,
        rolling_kappa=kappa,
        tyre_radius=radius,
        cg_height=float(cg[2] - ground),
        com_height=float(com[2] - ground),
        com_x=float(com[0] - cg[0]),
        cg_to_front=float(front_x - cg[0]),
        cg_to_rear=float(cg[0] - rear_x),
        spring_k=k,
        damper_c=float(model.dof_damping[susp.dofadr[0]]),
        unsprung_mass=float(model.body_subtreemass[carrier]),
        tyre_k=tyre_k, tyre_c=tyre_c,
        arb_front=arb["front"], arb_rear=arb["rear"],
        wheel_inertia=float(model.body_inertia[model.body("rl_wheel").id][1] + model.dof_armature[spin.dofadr[0]]),
        bounce_hz=math.sqrt(4.0 * k / ms) / (2.0 * math.pi),
        rl_wheel_y=float(centre["rl"][1] - cg[1]),
    )


def settle(model) -> "mujoco.MjData":
    """The car at rest on the level road after 4 s from the design pose, no commands (the tyres'
    friction and the wheels' bearing damping hold it; a wheel-speed hold torque updated every few
    steps would fight the soft tyre friction)."""
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    mujoco.mj_step(model, d, nstep=int(round(4.0 / model.opt.timestep)))
    return d


def _tyre_measure(model) -> tuple[float, float, float]:
    """(sag m, normal load N, effective rolling radius m) of the rear-left tyre, measured.

    The tyre is MuJoCo's soft contact: its penetration is the tyre's radial deflection, and its
    static stiffness depends on the contact's effective mass at that configuration, so it is
    measured (the car after :func:`settle`, then load / penetration). The rolling radius is
    what the soft contact makes of it (between the unloaded radius and the centre's height, as on a
    real tyre): v / omega of the undriven wheel rolling free at 5 m/s, after 1.5 s."""
    d = settle(model)
    tyre = model.geom("rl_tyre").id
    sag = load = None
    for c in range(d.ncon):
        con = d.contact[c]
        if tyre in (con.geom1, con.geom2):
            f = np.zeros(6)
            mujoco.mj_contactForce(model, d, c, f)
            sag, load = float(-con.dist), float(f[0])
    if sag is None or sag <= 0:
        raise BadInput("the rear-left tyre does not touch its road patch at rest (check the tyre's size and the "
                       "carriers' heights)", source="vehicle model")
    radius = float(model.geom_size[tyre][0])
    v = 5.0
    d.qvel[0] = v
    for w in WHEELS:
        d.qvel[model.joint(f"{w}_spin").dofadr[0]] = v / (radius - 0.5 * sag)
    mujoco.mj_step(model, d, nstep=int(round(1.5 / model.opt.timestep)))
    hub, rate = model.sensor("rl_hub_vel").adr[0], model.sensor("rl_rate").adr[0]
    return sag, load, float(d.sensordata[hub] / d.sensordata[rate])


def _display_path(p: Path) -> str:
    return display_path(p)
