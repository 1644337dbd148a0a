"""Everything that reaches into highway-env: its registry, configs, class attributes and road loop.

* :func:`default_config`, :func:`highway_env_ids`, :data:`VEHICLE_COUNT_KEYS`: what an
  environment accepts, read without building one; :func:`env_registry`: both for every env, read
  from the cache folder once highway-env's installed version has been read (what
  :mod:`accelcal.sim.path.scenario_spec` checks scenario files against);
* :func:`make_env`: the environment of a scenario, one frame per simulation step
  (``simulation_frequency == policy_frequency == rate_hz``), an empty
  ``AttributesObservation`` (nothing computed) and nothing rendered;
* :func:`pristine_classes`: highway-env's class attributes as at import, for each run;
* :func:`speed_up`: an equivalent, faster neighbour search and right-of-way check;
* :func:`road_lanes`: the lane polylines, in the world frame of :mod:`accelcal.sim.path.traffic`.

highway-env and gymnasium are imported inside the functions: the import costs 0.9 s of CPU and
only highway-env scenarios need it (the canonical manoeuvres never load it). Checking a scenario
file does not need the import once the registry of that highway-env version is in the cache
folder (:func:`env_registry`): a warm ``make demo`` checks 84 scenario files and simulates none,
and the import was a tenth of its wall time (issue 37).
"""
from __future__ import annotations

import contextlib
import math
import warnings
from importlib.metadata import version

import numpy as np

from accelcal.core.cache import Cache, code_fingerprint

#: Config keys that hold the number of other vehicles, by env (the first one present is used).
VEHICLE_COUNT_KEYS = ("vehicles_count", "other_vehicles", "initial_vehicle_count")
_BIG_DURATION = 10 ** 6  # env "duration" (its own time limit) is ours to decide


# -- the registry -------------------------------------------------------------------------
def default_config(env_id: str) -> dict:
    """The env class's default config (no env is built)."""
    import gymnasium as gym  # lazy: see the module docstring
    import highway_env  # noqa: F401  lazy (see the module docstring); registers the ids

    spec = gym.envs.registry[env_id]
    cls = gym.envs.registration.load_env_creator(spec.entry_point)
    return cls.default_config()


def env_registry() -> dict[str, dict]:
    """``{env id: default config}`` for every id of :func:`highway_env_ids`, as highway-env gives them.

    Kept in the cache folder (:mod:`accelcal.core.cache`, kind ``highway-env-registry``) under the
    installed highway-env version (read from its package metadata, without importing it) and this
    module's source, so a warm run never imports highway-env to check a scenario file; a new
    highway-env version or an edit here builds it again. The configs are JSON (a test checks the
    round trip equals :func:`default_config` for every id).
    """
    def build():
        return {}, {"envs": {e: default_config(e) for e in highway_env_ids()}}

    key = {"highway_env": highway_env_version(), "code": code_fingerprint(__name__)}
    return Cache().get_or_build("highway-env-registry", key, build)[1]["envs"]


def highway_env_ids() -> list[str]:
    """Environment ids registered by highway-env (single-agent ones)."""
    import gymnasium as gym  # lazy: see the module docstring
    import highway_env  # noqa: F401  lazy (see the module docstring); registers the ids

    return sorted(k for k, s in gym.envs.registry.items()
                  if isinstance(s.entry_point, str) and s.entry_point.startswith("highway_env.")
                  and "multi-agent" not in k)


def highway_env_version() -> str:
    """The installed highway-env's version, from its package metadata: the string its ``__version__``
    holds (a test checks), read without the import (a warm run looks up cached paths by it)."""
    return version("highway-env")


def make_env(spec, seed: int):
    """The scenario's environment, reset with ``seed``; the ego is the env's own."""
    import gymnasium as gym  # lazy: see the module docstring
    import highway_env  # noqa: F401  lazy (see the module docstring); registers the ids

    cfg = dict(spec.config)
    rate = int(spec.rate_hz)
    cfg.update(simulation_frequency=rate, policy_frequency=rate, duration=_BIG_DURATION,
               observation={"type": "AttributesObservation", "attributes": []})
    defaults = default_config(spec.env_id)
    if spec.traffic.density is not None:
        cfg["vehicles_density"] = spec.traffic.density
    if spec.traffic.vehicles is not None:
        for k in VEHICLE_COUNT_KEYS:
            if k in defaults:
                cfg[k] = spec.traffic.vehicles
                break
    ego = spec.ego
    # idm / continuous: the env builds its usual ego with its own action type (and the
    # route it plans); accelcal.sim.path.ego replaces it after reset.
    if ego.policy == "script":
        act = {"type": "DiscreteMetaAction", "longitudinal": True, "lateral": True}
        if ego.target_speeds is not None:
            act["target_speeds"] = list(ego.target_speeds)
        elif "target_speeds" in defaults.get("action", {}):
            act["target_speeds"] = defaults["action"]["target_speeds"]
        cfg["action"] = act
    with warnings.catch_warnings():
        # "-v0 is out of date" notices: the ids are the scenario file's choice, not news for stderr.
        warnings.simplefilter("ignore", DeprecationWarning)
        env = gym.make(spec.env_id, config=cfg, disable_env_checker=True, render_mode=None).unwrapped
    env.reset(seed=seed)
    return env


# -- pristine class attributes ------------------------------------------------------
# Some highway-env envs write class attributes at reset (IntersectionEnv sets
# IDMVehicle.DISTANCE_WANTED, COMFORT_ACC_MAX, ...), which would leak from one
# scenario into the next run in the same process. Each run starts from and
# restores the values at import.
def _vehicle_classes():
    from highway_env.vehicle import behavior, controller, kinematics  # lazy: see the module docstring

    return [kinematics.Vehicle, controller.ControlledVehicle, controller.MDPVehicle,
            behavior.IDMVehicle, behavior.LinearVehicle, behavior.AggressiveVehicle,
            behavior.DefensiveVehicle]


def _snapshot():
    snap = {}
    for cls in _vehicle_classes():
        snap[cls] = {k: v for k, v in vars(cls).items() if k.isupper()}
    return snap


_PRISTINE = None


@contextlib.contextmanager
def pristine_classes():
    """Run the block with highway-env's vehicle class attributes as at import, and restore them after."""
    global _PRISTINE
    if _PRISTINE is None:
        _PRISTINE = _snapshot()

    def restore():
        for cls, attrs in _PRISTINE.items():
            for k in [k for k in vars(cls) if k.isupper() and k not in attrs]:
                delattr(cls, k)
            for k, v in attrs.items():
                setattr(cls, k, v)

    restore()
    try:
        yield
    finally:
        restore()


# -- a faster, equivalent road loop -------------------------------------------------------
class _FastNeighbours:
    """Mixin for highway-env's Road: vectorised ``neighbour_vehicles`` on straight lanes.

    The original projects every vehicle onto the lane one at a time (O(n) Python
    calls per query, O(n^2) per frame); during ``act()`` positions do not change, so
    the positions are stacked once per frame and projected with one matrix product.
    Same rule as highway-env: nearest vehicle on the lane (|lateral| <= width/2 + 1,
    within the lane's length +- a vehicle length) ahead of / behind the queried one.
    """

    def act(self):
        from highway_env.vehicle.objects import Landmark  # lazy: see the module docstring

        others = [v for v in self.vehicles + self.objects if not isinstance(v, Landmark)]
        self._nb_cache = (others, np.array([v.position for v in others]).reshape(-1, 2),
                          {id(v): i for i, v in enumerate(others)})
        try:
            super().act()
        finally:
            self._nb_cache = None

    def neighbour_vehicles(self, vehicle, lane_index=None):
        from highway_env.road.lane import StraightLane  # lazy: see the module docstring

        cache = getattr(self, "_nb_cache", None)
        lane_index = lane_index or vehicle.lane_index
        if cache is None or not lane_index or self.neighbour_vehicles_connected_lanes:
            return super().neighbour_vehicles(vehicle, lane_index)
        lane = self.network.get_lane(lane_index)
        if type(lane) is not StraightLane:
            return super().neighbour_vehicles(vehicle, lane_index)
        others, pos, index = cache
        d = pos - lane.start
        s_all = d @ lane.direction
        lat = d @ lane.direction_lateral
        p = vehicle.position - lane.start
        s = float(p[0] * lane.direction[0] + p[1] * lane.direction[1])
        on = (np.abs(lat) <= lane.width / 2 + 1) & (s_all >= -lane.VEHICLE_LENGTH) \
            & (s_all < lane.length + lane.VEHICLE_LENGTH)
        me = index.get(id(vehicle))
        if me is not None:
            on[me] = False
        ahead = np.where(on & (s_all >= s), s_all, np.inf)
        behind = np.where(on & (s_all < s), s_all, -np.inf)
        i, j = int(np.argmin(ahead)), int(np.argmax(behind))
        return (others[i] if np.isfinite(ahead[i]) else None), (others[j] if np.isfinite(behind[j]) else None)


class _FastRegulation:
    """Mixin for highway-env's RegulatedRoad: the same right-of-way rules, fewer predictions.

    ``RegulatedRoad.enforce_road_rules`` tests every pair of vehicles and predicts both
    trajectories for each pair (each prediction deep-copies the vehicle and the whole
    road), O(n^2) predictions per check. A prediction depends only on the vehicle's and
    the road's state, which the check changes only by making a vehicle yield; so each
    vehicle is predicted once per check, again after it is made to yield. The loop is
    highway-env 1.12.1's, verbatim otherwise.
    """

    def enforce_road_rules(self) -> None:
        from highway_env import utils  # lazy: see the module docstring
        from highway_env.vehicle.controller import ControlledVehicle, MDPVehicle  # lazy: as above

        for v in self.vehicles:
            if getattr(v, "is_yielding", False):
                if v.yield_timer >= self.YIELD_DURATION * self.REGULATION_FREQUENCY:
                    v.target_speed = v.lane.speed_limit
                    delattr(v, "color")
                    v.is_yielding = False
                else:
                    v.yield_timer += 1
        times = np.arange(0.25, 3, 0.25)  # is_conflict_possible's horizon=3, step=0.25
        preds: dict[int, tuple] = {}

        def pred(v):
            if id(v) not in preds:
                preds[id(v)] = v.predict_trajectory_constant_speed(times)
            return preds[id(v)]

        def conflict(v1, v2) -> bool:
            (p1, h1), (p2, h2) = pred(v1), pred(v2)
            for a, ha, b, hb in zip(p1, h1, p2, h2, strict=False):
                if np.linalg.norm(b - a) > v1.LENGTH:
                    continue
                if utils.rotated_rectangles_intersect((a, 1.5 * v1.LENGTH, 0.9 * v1.WIDTH, ha),
                                                      (b, 1.5 * v2.LENGTH, 0.9 * v2.WIDTH, hb)):
                    return True
            return False

        for i in range(len(self.vehicles) - 1):
            for j in range(i + 1, len(self.vehicles)):
                if conflict(self.vehicles[i], self.vehicles[j]):
                    y = self.respect_priorities(self.vehicles[i], self.vehicles[j])
                    if y is not None and isinstance(y, ControlledVehicle) and not isinstance(y, MDPVehicle):
                        y.color = self.YIELDING_COLOR
                        y.target_speed = 0
                        y.is_yielding = True
                        y.yield_timer = 0
                        preds.pop(id(y), None)  # its IDM prediction changed


_FAST_CLASSES: dict[type, type] = {}


def speed_up(road) -> None:
    """Swap in the equivalent, faster neighbour search (and right-of-way check)."""
    from highway_env.road.regulation import RegulatedRoad  # lazy: see the module docstring

    cls = type(road)
    if cls not in _FAST_CLASSES:
        bases = (_FastRegulation, _FastNeighbours, cls) if issubclass(cls, RegulatedRoad) else (_FastNeighbours, cls)
        _FAST_CLASSES[cls] = type(f"Fast{cls.__name__}", bases, {})
    road.__class__ = _FAST_CLASSES[cls]


# -- the road -------------------------------------------------------------------------------
def road_lanes(network) -> dict:
    """``{"lanes": [{"id", "width", "points"}]}``: each lane as a polyline (1 m steps on curves), world frame."""
    from highway_env.road.lane import StraightLane  # lazy: see the module docstring

    lanes = []
    for _from, tos in network.graph.items():
        for _to, ls in tos.items():
            for i, lane in enumerate(ls):
                if type(lane) is StraightLane:
                    ss = np.array([0.0, lane.length])
                else:
                    ss = np.linspace(0.0, lane.length, max(2, int(math.ceil(lane.length / 1.0)) + 1))
                pts = np.array([lane.position(s, 0.0) for s in ss])
                pts[:, 1] = -pts[:, 1]
                lanes.append({"id": f"{_from}->{_to}:{i}", "width": float(lane.width_at(0.0)),
                              "points": np.round(pts, 3).tolist()})
    return {"lanes": lanes}
