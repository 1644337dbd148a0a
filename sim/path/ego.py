"""The ego vehicle in highway-env: who drives it (``[ego] policy`` of the scenario file).

* ``idm`` -- after reset the ego is replaced by a self-driving :class:`IDMVehicle`
  (IDM car following + MOBIL lane changes), following a route to ``destination`` if given.
* ``script`` -- the env's MDPVehicle ego gets :class:`DiscreteMetaAction` events at given
  times (``IDLE`` in between; :func:`accelcal.sim.path.traffic.run_traffic` sends them).
* ``continuous`` -- after reset the ego is replaced by a plain kinematic Vehicle driven through
  :class:`ContinuousAction` (acceleration, steering) every frame by :class:`LaneKeeper`: lane
  keeping along a route with scheduled lane changes (the cascade of highway-env's
  ``ControlledVehicle``: lateral P -> heading reference -> heading P -> bicycle steering) and a
  speed controller tracking ``speed_profile`` with an IDM interaction term for the vehicle ahead.

The ego's controllers use slower time constants than highway-env's defaults
(``EGO_TAU_LATERAL`` ...), so lane changes and speed steps stay within what a road car
does; other traffic keeps highway-env's behaviour.

Driver styles (``[ego] style`` of the scenario file, ``accelcal drive --driver``; :data:`STYLES`):
``normal`` is the behaviour above, unchanged; ``calm`` and ``aggressive`` retune the ego's
controller time constants and, for the ``idm`` policy, its IDM/MOBIL parameters, and
``aggressive`` adds scheduled hard brakes and emergency lane changes (:class:`StyleEvents`).

highway-env is imported inside the functions, as in :mod:`accelcal.sim.path.highway_adapter`
(0.9 s of CPU at import, only highway-env scenarios need it).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from accelcal.core.errors import BadInput

_MAX_STEER = math.pi / 4

#: Ego controller time constants (s). highway-env's defaults (lateral 0.6 s, heading
#: 0.2 s, speed 0.6 s) make a lane change at 25 m/s pull > 15 m/s^2 of lateral
#: acceleration and a 5 m/s speed step 8 m/s^2: not a road car. These give
#: lane changes of ~4 s with peak lateral acceleration ~2-4 m/s^2.
EGO_TAU_LATERAL = 2.0
EGO_TAU_HEADING = 0.6
EGO_TAU_SPEED = 1.2


@dataclass(frozen=True)
class DriverStyle:
    """How the ego drives: controller time constants, IDM/MOBIL parameters, scheduled events.

    ``idm``: :class:`IDMVehicle` attributes set on the ego instance (``idm`` policy only;
    highway-env's defaults otherwise: COMFORT_ACC_MAX 3.0, COMFORT_ACC_MIN -5.0 m/s^2,
    TIME_WANTED 1.5 s, DISTANCE_WANTED 10 m, ACC_MAX 6.0 m/s^2 (the clip of the command),
    LANE_CHANGE_MIN_ACC_GAIN 0.2 m/s^2, LANE_CHANGE_MAX_BRAKING_IMPOSED 2.0 m/s^2,
    LANE_CHANGE_DELAY 1.0 s, highway-env 1.12 ``vehicle/behavior.py``). ``brakes``:
    (start s, target speed drop m/s, hold s) hard brakes, the IDM free-road term pulling the
    ego down to the lowered desired speed; ``swerves``: times (s) of emergency lane changes
    into a free neighbouring lane (``idm`` policy only; :class:`StyleEvents`).
    """

    name: str
    tau_lateral: float = EGO_TAU_LATERAL
    tau_heading: float = EGO_TAU_HEADING
    tau_speed: float = EGO_TAU_SPEED
    idm: dict = field(default_factory=dict)
    brakes: tuple[tuple[float, float, float], ...] = ()
    swerves: tuple[float, ...] = ()
    #: start no faster than the vehicle ahead (highway-env places the ego behind slower traffic,
    #: and IDM's answer is the hard brake of t < 1 s; a calm driver was not tailgating)
    match_front_speed: bool = False


#: The driver styles. IDM parameters after Treiber & Kesting, *Traffic Flow Dynamics* (2013),
#: Table 11.2 (highway: T 1.0 s, s0 2 m, a 1.0 m/s^2, b 1.5 m/s^2) and the MOBIL chapter
#: (politeness 0..1, threshold 0.1..0.2 m/s^2, safe braking 4 m/s^2), against highway-env's
#: defaults above (DISTANCE_WANTED is centre to centre: s0 + the 5 m car).
#: ``calm``: a 2 s gap, s0 10 m, a 1.0 / b 1.5 m/s^2 with the command clipped at 1.3 m/s^2
#: (60 s highway truth peaks 1.36 m/s^2 after C2 smoothing, seeds 0-2), polite and reluctant
#: lane changes (p 0.5, gain 0.5 m/s^2, every 3 s), slow controllers, and a start at the
#: speed of the vehicle ahead. ``aggressive``: a 0.6 s gap, s0 2 m, a 4 / b 5.5 m/s^2 with the
#: command clipped at 5.5 m/s^2 (the dynamic truth overshoots by up to 2.5 m/s^2, and the
#: dynamic car locks a wheel above 7.5 m/s^2), eager lane changes (p 0, gain 0.05 m/s^2,
#: imposing up to 6 m/s^2), fast controllers (highway-env's own 0.6/0.2 s would pull
#: > 15 m/s^2 laterally), a hard brake (desired speed 8 m/s under the current one for 2 s)
#: every 15 s from 8 s and an emergency lane change between them (peaks |a_x| 5.6-5.7,
#: |a_y| 3.7-5.2 m/s^2, seeds 0-2). ``normal`` is unchanged. A scenario file's own
#: ``[ego]`` keys (politeness, max_braking_imposed, target_speed) win over its style's.
STYLES = {
    "calm": DriverStyle("calm", tau_lateral=3.0, tau_heading=0.9, tau_speed=2.5,
                        idm={"COMFORT_ACC_MAX": 1.0, "COMFORT_ACC_MIN": -1.5, "ACC_MAX": 1.3,
                             "TIME_WANTED": 2.0, "DISTANCE_WANTED": 15.0, "POLITENESS": 0.5,
                             "LANE_CHANGE_MIN_ACC_GAIN": 0.5, "LANE_CHANGE_MAX_BRAKING_IMPOSED": 1.0,
                             "LANE_CHANGE_DELAY": 3.0}, match_front_speed=True),
    "normal": DriverStyle("normal"),
    "aggressive": DriverStyle("aggressive", tau_lateral=1.0, tau_heading=0.4, tau_speed=0.6,
                              idm={"COMFORT_ACC_MAX": 4.0, "COMFORT_ACC_MIN": -5.5, "ACC_MAX": 5.5,
                                   "TIME_WANTED": 0.6, "DISTANCE_WANTED": 7.0, "POLITENESS": 0.0,
                                   "LANE_CHANGE_MIN_ACC_GAIN": 0.05, "LANE_CHANGE_MAX_BRAKING_IMPOSED": 6.0,
                                   "LANE_CHANGE_DELAY": 1.0},
                              brakes=((8.0, 8.0, 2.0), (23.0, 8.0, 2.0), (38.0, 8.0, 2.0), (53.0, 8.0, 2.0)),
                              swerves=(15.5, 30.5, 45.5)),
}
DEFAULT_STYLE = "normal"


def take_over(env, ego_spec):
    """The ego vehicle of a freshly reset env, replaced or retuned for the scenario's policy."""
    style = STYLES[ego_spec.style]
    if ego_spec.policy == "idm":
        return _replace_by_idm(env, ego_spec, style)
    if ego_spec.policy == "continuous":
        return _replace_by_continuous(env, ego_spec)
    ego = env.vehicle
    if ego_spec.policy == "script":
        _soften(ego, style)
    return ego


class StyleEvents:
    """The style's scheduled hard brakes and emergency lane changes for an ``idm`` ego.

    A brake lowers the ego's desired speed by ``drop`` for ``hold`` s (IDM's free-road term
    a (1 - (v/v0)^delta) then brakes up to the ACC_MAX clip) and restores it; a swerve sets
    the target lane to the neighbouring lane of the same road with the largest free gap
    (no vehicle within 20 m along the lane), left first, and is skipped if there is none.
    """

    FREE_GAP = 20.0  # m

    def __init__(self, env, ego, style: DriverStyle):
        self.env, self.ego = env, ego
        self.brakes = sorted(style.brakes)
        self.swerves = sorted(style.swerves)
        self.restore: tuple[float, float] | None = None

    def __bool__(self) -> bool:
        return bool(self.brakes or self.swerves or self.restore)

    def before_step(self, t: float) -> None:
        ego = self.ego
        if self.restore is not None and t >= self.restore[0] - 1e-9:
            ego.target_speed = self.restore[1]
            self.restore = None
        while self.brakes and self.brakes[0][0] <= t + 1e-9:
            t0, drop, hold = self.brakes.pop(0)
            base = ego.target_speed if self.restore is None else self.restore[1]
            ego.target_speed = max(min(base, ego.speed) - drop, 0.0)
            self.restore = (t0 + hold, base)
        while self.swerves and self.swerves[0] <= t + 1e-9:
            self.swerves.pop(0)
            lane = self._free_side_lane()
            if lane is not None:
                ego.target_lane_index = lane

    def _free_side_lane(self):
        ego, road = self.ego, self.env.road
        if ego.lane_index != ego.target_lane_index:
            return None
        best, best_gap = None, self.FREE_GAP
        for idx in sorted(road.network.side_lanes(ego.lane_index), key=lambda i: i[2]):
            lane = road.network.get_lane(idx)
            s = lane.local_coordinates(ego.position)[0]
            gap = min((abs(lane.local_coordinates(v.position)[0] - s) for v in road.vehicles
                       if v is not ego and lane.on_lane(v.position, margin=1.0)), default=math.inf)
            if gap > best_gap:
                best, best_gap = idx, gap
        return best


class LaneKeeper:
    """Continuous-action ego controller: lane keeping along a route + speed profile.

    Lateral: highway-env ``ControlledVehicle.steering_control`` cascade (lateral
    position P -> heading reference with look-ahead, heading P (EGO_TAU_*)
    -> steering by the kinematic bicycle relation beta = asin(L/2 * r / v),
    delta = atan(2 tan beta)). Longitudinal: a = k (v_ref(t) - v), capped by the IDM
    interaction term -a_max (s*/s)^2 + a_max with s* = s0 + vT + v dv / (2 sqrt(ab))
    (Treiber, Hennecke & Helbing 2000) for the vehicle ahead, and never reversing.
    """

    TAU_LATERAL = EGO_TAU_LATERAL  # instances take their style's (STYLES)
    TAU_HEADING = EGO_TAU_HEADING
    S0, T_GAP, B_COMF = 6.0, 1.2, 3.0
    STOP_SPEED, STOP_DECEL = 0.05, 0.5  # m/s, m/s^2

    def __init__(self, env, ego_spec, rate: float):
        self.env = env
        self.v = env.vehicle
        self.spec = ego_spec
        style = STYLES[ego_spec.style]
        self.TAU_LATERAL, self.TAU_HEADING = style.tau_lateral, style.tau_heading
        self.dt = 1.0 / rate
        self.lane_index = self.v.lane_index
        self.route = None
        if ego_spec.destination:
            try:
                path = env.road.network.shortest_path(self.lane_index[1], ego_spec.destination)
            except KeyError:
                path = []
            if not path:
                raise BadInput(f"no route from the ego's lane {self.lane_index[1]!r} to "
                               f"{ego_spec.destination!r}", field="key 'ego.destination'")
            self.route = [self.lane_index] + [(path[i], path[i + 1], None) for i in range(len(path) - 1)]
        prof = np.array(ego_spec.speed_profile, dtype=float).reshape(-1, 2)
        self.prof_t, self.prof_v = prof[:, 0], prof[:, 1]
        lo, hi = ego_spec.accel_limits
        self.lo, self.hi = lo, hi
        self.changes = list(ego_spec.lane_changes)

    def action(self, t: float) -> np.ndarray:
        from highway_env import utils  # lazy: see the module docstring

        v, net = self.v, self.env.road.network
        while self.changes and self.changes[0][0] <= t + 1e-9:
            _, side = self.changes.pop(0)
            _from, _to, _id = self.lane_index
            n_lanes = len(net.graph[_from][_to])
            self.lane_index = (_from, _to, int(np.clip(_id + (-1 if side == "left" else 1), 0, n_lanes - 1)))
        self.lane_index = _next_lane(net, self.lane_index, self.route, v, self.env.road.np_random)
        v.target_lane_index = self.lane_index  # what highway-env's rewards/regulation expect to find
        lane = net.get_lane(self.lane_index)
        s, lat = lane.local_coordinates(v.position)
        speed = max(v.speed, 0.0)
        look = lane.heading_at(s + speed * 0.5 * self.TAU_HEADING)
        lat_cmd = -lat / self.TAU_LATERAL
        heading_ref = look + np.clip(np.arcsin(np.clip(lat_cmd / utils.not_zero(speed), -1, 1)),
                                     -np.pi / 4, np.pi / 4)
        rate_cmd = utils.wrap_to_pi(heading_ref - v.heading) / self.TAU_HEADING
        beta = np.arcsin(np.clip(v.LENGTH / 2 / utils.not_zero(speed) * rate_cmd, -1, 1))
        steer = float(np.clip(np.arctan(2 * np.tan(beta)), -_MAX_STEER, _MAX_STEER))

        v_ref = float(np.interp(t, self.prof_t, self.prof_v))
        a = self.spec.speed_gain * (v_ref - speed)
        front, _ = self.env.road.neighbour_vehicles(v, self.lane_index)
        if front is not None:
            gap = lane.local_coordinates(front.position)[0] - s - (front.LENGTH + v.LENGTH) / 2
            dv = speed - front.speed
            s_star = self.S0 + speed * self.T_GAP + speed * dv / (2 * math.sqrt(self.hi * self.B_COMF))
            a = min(a, self.hi * (1 - (max(s_star, 0.0) / max(gap, 0.1)) ** 2))
        if v_ref <= self.STOP_SPEED:  # come to a real standstill, not an exponential crawl
            a = min(a, -self.STOP_DECEL)
        a = float(np.clip(a, self.lo, self.hi))
        a = max(a, -speed / self.dt)  # stop, do not reverse
        # ContinuousAction maps [-1, 1] linearly onto the configured ranges.
        return np.array([2 * (a - self.lo) / (self.hi - self.lo) - 1, steer / _MAX_STEER])


def _next_lane(net, lane_index, route, vehicle, np_random):
    """highway-env's lane switch at a lane end, except onto a lane that turns back.

    When a route is used up at a dead end (intersection exit, roundabout exit),
    highway-env picks any lane leaving the end node, which can be the lane back
    into the junction (a U-turn in one frame). The ego keeps its lane instead and
    drives on along its extension.
    """
    from highway_env import utils  # lazy: see the module docstring

    lane = net.get_lane(lane_index)
    if not lane.after_end(vehicle.position):
        return lane_index
    nxt = net.next_lane(lane_index, route=route, position=vehicle.position, np_random=np_random)
    if nxt == lane_index:
        return lane_index
    h_end = lane.heading_at(lane.length)
    h_new = net.get_lane(nxt).heading_at(0.0)
    if abs(utils.wrap_to_pi(h_new - h_end)) > np.pi / 2:
        return lane_index
    return nxt


def _ego_idm_class():
    from highway_env.vehicle.behavior import IDMVehicle  # lazy: see the module docstring

    class EgoIDMVehicle(IDMVehicle):
        """The self-driving ego: IDM + MOBIL, with the dead-end rule of :func:`_next_lane`."""

        def follow_road(self) -> None:
            self.target_lane_index = _next_lane(self.road.network, self.target_lane_index, self.route,
                                                self, self.road.np_random)

    return EgoIDMVehicle


def _soften(vehicle, style: DriverStyle) -> None:
    """Instance attributes shadow the class gains of ControlledVehicle (nothing class-wide)."""
    vehicle.KP_LATERAL = 1.0 / style.tau_lateral
    vehicle.KP_HEADING = 1.0 / style.tau_heading
    vehicle.TAU_PURSUIT = 0.5 * style.tau_heading
    vehicle.KP_A = 1.0 / style.tau_speed


def _replace_by_continuous(env, ego_spec):
    """A plain kinematic Vehicle driven through highway-env's ContinuousAction.

    Done after reset: some envs (two-way-v0) compute rewards from MDPVehicle
    attributes during reset, so they cannot be built with a continuous ego.
    """
    from highway_env.vehicle.kinematics import Vehicle  # lazy: see the module docstring

    old = env.vehicle
    ego = Vehicle(env.road, np.array(old.position, dtype=float), old.heading, old.speed)
    ego.target_lane_index = old.lane_index  # kept current by LaneKeeper
    for k in ("speed_index", "target_speeds"):
        # two-way-v0's reward reads these MDPVehicle attributes every step; rewards are
        # never used here, the copies only keep the env's step() working.
        if hasattr(old, k):
            setattr(ego, k, getattr(old, k))
    vehicles = env.road.vehicles
    vehicles[vehicles.index(old)] = ego
    env.controlled_vehicles = [ego]
    lo, hi = ego_spec.accel_limits
    env.configure({"action": {"type": "ContinuousAction", "longitudinal": True, "lateral": True,
                              "acceleration_range": [lo, hi], "steering_range": [-_MAX_STEER, _MAX_STEER],
                              "clip": True, "dynamical": False}})
    env.define_spaces()
    return ego


def _replace_by_idm(env, ego_spec, style: DriverStyle):
    old = env.vehicle
    speed = old.speed
    if style.match_front_speed:
        front, _ = env.road.neighbour_vehicles(old, old.lane_index)
        if front is not None:
            speed = min(speed, front.speed)
    idm = _ego_idm_class()(old.road, np.array(old.position, dtype=float), heading=old.heading, speed=speed,
                           target_lane_index=getattr(old, "target_lane_index", None),
                           target_speed=getattr(old, "target_speed", None), route=getattr(old, "route", None))
    for k in ("speed_index", "target_speeds"):  # see _replace_by_continuous
        if hasattr(old, k):
            setattr(idm, k, getattr(old, k))
    for k, v in style.idm.items():  # instance attributes: no class-wide leak; the file's keys below win
        setattr(idm, k, v)
    if ego_spec.max_braking_imposed is not None:
        idm.LANE_CHANGE_MAX_BRAKING_IMPOSED = ego_spec.max_braking_imposed
    if ego_spec.target_speed is not None:
        idm.target_speed = ego_spec.target_speed
    if ego_spec.politeness is not None:
        idm.POLITENESS = ego_spec.politeness  # instance attribute: no class-wide leak
    idm.enable_lane_change = ego_spec.lane_change
    if ego_spec.destination:
        idm.plan_route_to(ego_spec.destination)
        if len(idm.route or []) <= 1:
            raise BadInput(f"no route from the ego's lane to {ego_spec.destination!r}",
                           field="key 'ego.destination'")
    _soften(idm, style)
    vehicles = env.road.vehicles
    vehicles[vehicles.index(old)] = idm
    env.controlled_vehicles = [idm]
    return idm
