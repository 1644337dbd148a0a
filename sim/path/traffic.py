"""Running highway-env: the ego's raw trajectory, the other traffic, the road, events.

One highway-env frame is recorded per simulation step (:func:`accelcal.sim.path.highway_adapter.make_env`:
``simulation_frequency == policy_frequency == rate_hz`` >= 15 Hz), so nothing between frames
is lost. Who drives the ego is :mod:`accelcal.sim.path.ego`; a crash is the ego's ``crashed``
flag, recorded as an event (:func:`accelcal.sim.path.smoothing.reference_from_traffic` retries
with the next seed).

Frames: highway-env's y axis points down the screen; the world frame of accelcal
is x east, y north, so ``y_world = -y_hw`` and ``heading_world = -heading_hw``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from accelcal.core.progress import progress
from accelcal.sim.path import highway_adapter
from accelcal.sim.path.ego import STYLES, LaneKeeper, StyleEvents, take_over


@dataclass
class TrafficRun:
    """Raw highway-env output, already in the world frame."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray       # ego body heading, unwrapped
    speed: np.ndarray
    crashed: bool
    crash_t: float | None
    vehicles: list[dict]      # other traffic: id, length, width, start, x, y, heading
    ego_size: tuple[float, float]
    road: dict
    events: list[dict]
    highway_env_s: float      # wall time inside highway-env (reset + steps)
    info: dict = field(default_factory=dict)

    def first(self, m: int) -> TrafficRun:
        """The first ``m`` frames of a run (traffic tracks and events clipped alike)."""
        vehicles = []
        for v in self.vehicles:
            keep = max(0, min(len(v["x"]), m - v["start"]))
            if keep:
                vehicles.append({**v, "x": v["x"][:keep], "y": v["y"][:keep], "heading": v["heading"][:keep]})
        t_end = float(self.t[m - 1])
        events = [e for e in self.events if e["t"] <= t_end + 1e-9]
        crashed = self.crashed and self.crash_t is not None and self.crash_t <= t_end
        return TrafficRun(t=self.t[:m].copy(), x=self.x[:m].copy(), y=self.y[:m].copy(),
                          heading=self.heading[:m].copy(), speed=self.speed[:m].copy(),
                          crashed=crashed, crash_t=self.crash_t if crashed else None,
                          vehicles=vehicles, ego_size=self.ego_size, road=self.road, events=events,
                          highway_env_s=self.highway_env_s, info=self.info)


def run_traffic(spec, seed: int, duration: float) -> TrafficRun:
    """Run the scenario's highway-env environment for ``duration`` s from ``seed``."""
    n = int(round(duration * spec.rate_hz))
    rate = int(spec.rate_hz)
    with highway_adapter.pristine_classes():
        t0 = time.perf_counter()
        env = highway_adapter.make_env(spec, seed)
        policy = spec.ego.policy
        ego = take_over(env, spec.ego)
        highway_adapter.speed_up(env.road)
        controller = LaneKeeper(env, spec.ego, rate) if policy == "continuous" else None
        events = StyleEvents(env, ego, STYLES[spec.ego.style]) if policy == "idm" else None
        script = {}
        if policy == "script":
            idx = env.action_type.actions_indexes
            for ts, label in spec.ego.actions:
                script.setdefault(int(round(ts * rate)), []).append(idx[label])
            idle = idx["IDLE"]
        only_ego = spec.traffic.collisions == "ego"

        ex, ey, eh, ev = [np.empty(n + 1) for _ in range(4)]
        lane_ids = [None] * (n + 1)
        ids: dict[int, int] = {}
        tracks: dict[int, dict] = {}

        def record(k):
            p = ego.position
            ex[k], ey[k], eh[k], ev[k] = p[0], p[1], ego.heading, ego.speed
            lane_ids[k] = ego.lane_index
            for v in env.road.vehicles:
                if v is ego:
                    continue
                key = id(v)
                if key not in ids:
                    ids[key] = len(ids) + 1
                    # "_obj" holds the vehicle so its id() is not reused by a later one (envs delete vehicles)
                    tracks[key] = {"id": ids[key], "length": float(v.LENGTH), "width": float(v.WIDTH),
                                   "start": k, "x": [], "y": [], "heading": [], "_last": k - 1, "_obj": v}
                tr = tracks[key]
                if tr["_last"] != k - 1:  # left and came back: not in highway-env, keep it simple
                    continue
                tr["x"].append(float(v.position[0]))
                tr["y"].append(float(v.position[1]))
                tr["heading"].append(float(v.heading))
                tr["_last"] = k

        record(0)
        crashed, crash_t = bool(ego.crashed), (0.0 if ego.crashed else None)
        k_end = n
        # the traffic simulation is the long stage of a long drive: a bar with ETA when asked for
        # (`--progress bar`, or a terminal), so a 1e5 s drive does not sit silent for minutes
        for k in progress(range(1, n + 1), total=n, desc="traffic", unit="step"):
            if only_ego:
                for v in env.road.vehicles:
                    if v is not ego:
                        v.check_collisions = False
            if policy == "idm":
                if events:
                    events.before_step((k - 1) / rate)
                action = None
            elif policy == "script":
                acts = script.get(k - 1, [])
                for extra in acts[:-1]:  # several events in one frame: apply all, in order
                    env.action_type.act(extra)
                action = acts[-1] if acts else idle
            else:
                action = controller.action((k - 1) / rate)
            env.step(action)
            record(k)
            if ego.crashed:
                crashed, crash_t, k_end = True, k / rate, k
                break
        road = highway_adapter.road_lanes(env.road.network)
        env.close()
        elapsed = time.perf_counter() - t0

    m = k_end + 1
    t = np.arange(m) / rate
    vehicles = []
    for tr in tracks.values():
        tr.pop("_last")
        tr.pop("_obj")
        tr["x"] = np.round(tr["x"], 3).tolist()
        tr["y"] = np.round(-np.asarray(tr["y"]), 3).tolist()
        tr["heading"] = np.round(-np.unwrap(tr["heading"]), 4).tolist() if tr["heading"] else []
        vehicles.append(tr)
    events = _lane_events(lane_ids[:m], t)
    if crashed:
        events.append({"t": float(crash_t), "kind": "crash"})
    return TrafficRun(t=t, x=ex[:m].copy(), y=-ey[:m], heading=-np.unwrap(eh[:m]), speed=ev[:m].copy(),
                      crashed=crashed, crash_t=crash_t, vehicles=vehicles,
                      ego_size=(float(ego.LENGTH), float(ego.WIDTH)), road=road, events=events,
                      highway_env_s=elapsed)


def _lane_events(lane_ids, t) -> list[dict]:
    events = []
    for k in range(1, len(lane_ids)):
        a, b = lane_ids[k - 1], lane_ids[k]
        if a and b and a[:2] == b[:2] and a[2] != b[2]:
            events.append({"t": float(t[k]), "kind": "lane_change", "edge": f"{a[0]}->{a[1]}",
                           "from_lane": int(a[2]), "to_lane": int(b[2]),
                           "direction": "left" if b[2] < a[2] else "right"})
    return events
