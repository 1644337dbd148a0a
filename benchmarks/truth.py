"""Real-time factors of the truth stage, measured in one run.

    python benchmarks/truth.py [--json] [--duration 60] [--repeat 3] [--scenario lane-change] [--road C]

* ``kinematic_rtf``: simulated seconds per wall second of ``compute_truth(ref, "kinematic")``
  (spline fit + batched mj_inverse), after one warm-up call that compiles the replay model;
* ``dynamic_rtf``: the same for ``"dynamic"`` (controller at 50 Hz + mujoco.rollout, the slip
  tyres' schedule, and the road patches moved at every physics step) on an ISO 8608 road of class
  ``--road`` (issue 17: class C), counting the recorded seconds only (the 3 s settling pre-roll is
  extra work it pays for); ``dynamic_flat_rtf``: the same path on a flat road;
* ``mj_step_rtf``: raw ``mj_step(model, data, nstep=N)`` on the same car model coasting on the
  flat road (no controls, no road input);
* ``replay_rtf``: the dynamic run's own physics replayed open loop: its initial state, its
  control vectors (commands and road patches at every step) and its tyre damping per control
  period (logged by ``compute_truth(..., log=)``), one ``mujoco.rollout`` call per period, so the
  same model does the same contact work on the same rough road without the controller;
* ``dynamic_fraction_of_mj_step``: physics steps per second of the dynamic mode (pre-roll
  included) over those of raw mj_step (issue 17's yardstick, >= 0.6);
  ``dynamic_fraction_of_ceiling`` the same against the replay -- what the controller, the tyre
  schedule's ramp and the recording cost.

Best of ``--repeat`` interleaved runs for each (timings on a shared machine are noisy; ratios are
measured in the same process). Prints exactly one JSON object with ``--json``.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import mujoco
from mujoco import rollout

from accelcal.sim.vehicle import control

from accelcal.sim.path import manoeuvres

from accelcal.sim.path import road

from accelcal.sim.vehicle import truth

from accelcal.sim.vehicle import car as vehicle


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--scenario", default="lane-change")
    ap.add_argument("--road", default="C", choices=sorted(road.ISO8608), help="ISO 8608 class of the dynamic run's road")
    args = ap.parse_args(argv)

    veh = vehicle.load()
    flat = manoeuvres.build(args.scenario, args.duration, {}, 0)
    # the same path on a rough road: what a scenario's [road] puts into the path's meta
    ref = type(flat)(flat.t, flat.x, flat.y, flat.heading, flat.speed,
                     {**flat.meta, "scenario": args.scenario, "seed": 0,
                      "surface": road.RoadSpec(roughness=args.road).to_dict()})
    hz = 1000.0

    t0 = time.perf_counter()
    truth.compute_truth(ref, "kinematic", physics_hz=hz, vehicle=veh)       # warm-up: compiles replay model
    first_kin = time.perf_counter() - t0

    m = veh.model
    d = mujoco.MjData(m)

    def kin():
        return truth.compute_truth(ref, "kinematic", physics_hz=hz, vehicle=veh)

    def dyn():
        return truth.compute_truth(ref, "dynamic", physics_hz=hz, vehicle=veh)

    def dyn_flat():
        return truth.compute_truth(flat, "dynamic", physics_hz=hz, vehicle=veh)

    log: dict = {}
    tr = truth.compute_truth(ref, "dynamic", physics_hz=hz, vehicle=veh, log=log)   # warm-up, and its log
    preroll = tr.tracking["preroll_s"]
    n_steps = int(round((args.duration + preroll) * hz))
    rm = log["model"]
    rd = mujoco.MjData(rm)
    n_log = len(log["control"])

    sched = control._tyre.Schedule(rm, rd)
    k_log = log["k"]
    spec = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
    init = log["initial_state"][None].copy()

    def replay():
        # one rollout call per control period with that period's tyre damping: the closed loop's
        # physics without its Python (the controller, the ramp's sub-blocks, the recording)
        mujoco.mj_setState(rm, rd, log["initial_state"], spec)
        with rollout.Rollout(nthread=0) as ro:
            for c in range(n_log // k_log):
                sched.apply(log["tyre_b"][c])
                mujoco.mj_getState(rm, rd, init[0], spec)
                ro.rollout([rm], [rd], init, log["control"][None, c * k_log:(c + 1) * k_log],
                           control_spec=log["control_spec"], skip_checks=True, nstep=k_log, chunk_size=1)

    def raw():
        d.qpos[:] = control.settled_state(m, veh)
        d.qvel[:] = 0.0
        d.qvel[0] = 25.0
        for w in vehicle.WHEELS:
            d.qvel[m.joint(f"{w}_spin").dofadr[0]] = 25.0 / veh.params.wheel_radius
        d.ctrl[:] = 0.0
        mujoco.mj_forward(m, d)
        mujoco.mj_step(m, d, nstep=n_steps)

    # interleaved repeats, best of each: load from other processes hits all three alike
    walls = {"kinematic": [], "dynamic": [], "dynamic_flat": [], "mj_step": [], "replay": []}
    for _ in range(max(1, args.repeat)):
        for name, fn in (("kinematic", kin), ("dynamic", dyn), ("dynamic_flat", dyn_flat), ("mj_step", raw),
                         ("replay", replay)):
            t = time.perf_counter()
            fn()
            walls[name].append(time.perf_counter() - t)
    kin_wall, dyn_wall, flat_wall, raw_wall, rep_wall = (min(walls[k]) for k in (
        "kinematic", "dynamic", "dynamic_flat", "mj_step", "replay"))
    sim_s = args.duration
    result = {
        "scenario": args.scenario, "road_class": args.road, "duration_s": sim_s, "physics_hz": hz,
        "repeat": args.repeat,
        "kinematic_rtf": sim_s / kin_wall,
        "dynamic_rtf": sim_s / dyn_wall,
        "dynamic_flat_rtf": sim_s / flat_wall,
        "mj_step_rtf": (n_steps / hz) / raw_wall,
        "replay_rtf": (n_log / hz) / rep_wall,
        "dynamic_fraction_of_ceiling": (n_steps / dyn_wall) / (n_log / rep_wall),
        "dynamic_fraction_of_mj_step": (n_steps / dyn_wall) / (n_steps / raw_wall),
        "kinematic_first_call_s": first_kin,
        "wall_s": {"kinematic": kin_wall, "dynamic": dyn_wall, "dynamic_flat": flat_wall, "mj_step": raw_wall,
                   "replay": rep_wall},
        "dynamic_preroll_s": preroll,
        "dynamic_tracking": {k: v for k, v in tr.tracking.items() if k in ("lateral_rms", "speed_rms")},
        "dynamic_surface": {k: tr.surface.get(k) for k in ("class", "rms_left", "rms_right")},
        "dynamic_encoder_slip_rms": float((tr.extra["slip"] ** 2).mean() ** 0.5),
        "goals": {"kinematic_rtf": 500, "dynamic_rtf": 30, "dynamic_fraction_of_mj_step": 0.6},
        "machine": {"python": platform.python_version(), "mujoco": mujoco.__version__,
                    "cpus": os.cpu_count(), "processor": platform.processor() or platform.machine()},
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(f"kinematic {result['kinematic_rtf']:.0f}x, dynamic {result['dynamic_rtf']:.1f}x, "
              f"raw mj_step {result['mj_step_rtf']:.1f}x "
              f"(dynamic at {100 * result['dynamic_fraction_of_ceiling']:.0f} % of the ceiling)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
