"""Drive generation speed per scenario, with the highway-env share of the time.

    python benchmarks/scenarios.py [--json] [--duration 30] [--scenarios highway,racetrack]

* ``highway_60s_cold_s``: a 60 s ``highway`` drive end to end (highway-env + smoothing +
  kinematic truth + sensor + encoder) with an empty cache; goal < 10 s on one core;
* ``highway_60s_warm_s``: the same drive again from the warm cache (reference path and truth
  reused); goal < 1 s;
* ``warm_speedup``: cold / warm, measured in the same run;
* ``fast_road_speedup``: highway-env's own neighbour search and right-of-way check vs the
  equivalent ones of ``accelcal.sim.path.highway_adapter`` (``fast_road_identical``: bit-identical
  results), 10 s of ``highway`` and ``intersection``, same run;
* ``scenarios``: name -> {reference_s, highway_env_s, <mode>: {total_s, drive_s_per_wall_s,
  highway_env_share}} for each truth mode, at ``--duration`` seconds of drive.

Threads are pinned to one (``OMP_NUM_THREADS=1`` ...) before numpy/MuJoCo load. Prints exactly one
JSON object with ``--json``; timings on a shared machine are noisy, compare ratios within a run.
"""
from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from accelcal.core.cache import Cache  # noqa: E402
from accelcal.sim import pipeline  # noqa: E402
from accelcal.sim.path import highway_adapter
from accelcal.sim.path import scenario
from accelcal.sim.path import smoothing
from accelcal.sim.path import traffic


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--duration", type=float, default=30.0, help="seconds of drive per scenario (default 30)")
    ap.add_argument("--scenarios", default=None, help="comma-separated names (default: all)")
    ap.add_argument("--modes", default="kinematic,dynamic")
    args = ap.parse_args(argv)

    try:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # one core
    except (AttributeError, OSError):
        pass
    modes = [m for m in args.modes.split(",") if m]
    names = args.scenarios.split(",") if args.scenarios else [s.name for s in scenario.list_scenarios()]

    with tempfile.TemporaryDirectory(prefix="accelcal-bench-") as tmp:
        # Warm-up imports (highway-env, MuJoCo model compile) outside the timed runs.
        pipeline.generate_drive("racetrack", duration=2.0, seed=0)

        cache = Cache(Path(tmp) / "cache")
        _, cold = _timed(lambda: pipeline.generate_drive("highway", truth="kinematic", duration=60.0, seed=0,
                                                         cache=cache))
        _, warm = _timed(lambda: pipeline.generate_drive("highway", truth="kinematic", duration=60.0, seed=0,
                                                         cache=cache))

        speedup, identical = {}, True
        for name in ("highway", "intersection"):
            spec = scenario.load_scenario(name)
            orig = highway_adapter.speed_up
            try:
                highway_adapter.speed_up = lambda road: None
                slow = traffic.run_traffic(spec, 0, 10.0)
            finally:
                highway_adapter.speed_up = orig
            fast = traffic.run_traffic(spec, 0, 10.0)
            identical &= bool(slow.x.tobytes() == fast.x.tobytes() and slow.vehicles == fast.vehicles)
            speedup[name] = slow.highway_env_s / fast.highway_env_s

        per = {}
        for name in names:
            spec = scenario.load_scenario(name)
            st: dict = {}
            if spec.env_id is not None:
                ref, ref_s = _timed(lambda: smoothing.reference_from_traffic(spec, spec.seed, args.duration,
                                                                             base_meta={"scenario": name}, stats=st))
            else:
                ref, ref_s = _timed(lambda: scenario.reference_path(spec, duration=args.duration))
            hw = float(st.get("highway_env_s", 0.0))
            row = {"env_id": spec.env_id, "duration_s": ref.duration, "reference_s": ref_s, "highway_env_s": hw,
                   "tries": st.get("tries", 1)}
            for mode in modes:
                try:
                    _, rest = _timed(lambda: pipeline.generate_drive(ref, truth=mode, seed=spec.seed))
                except Exception as exc:  # report, keep benchmarking the others
                    row[mode] = {"error": f"{type(exc).__name__}: {exc}"}
                    continue
                total = ref_s + rest
                row[mode] = {"total_s": total, "drive_s_per_wall_s": ref.duration / total,
                             "highway_env_share": hw / total}
            per[name] = row

    result = {
        "highway_60s_cold_s": cold, "highway_60s_warm_s": warm, "warm_speedup": cold / warm,
        "goal_cold_s": 10.0, "goal_warm_s": 1.0,
        "fast_road_speedup": speedup, "fast_road_identical": identical,
        "scenarios": per,
        "duration_s": args.duration,
        "machine": {"python": platform.python_version(), "cpu_count": os.cpu_count(),
                    "load_avg_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None},
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(f"highway 60 s: cold {cold:.2f} s (goal < 10), warm {warm:.3f} s (goal < 1)")
        print(f"fast road (neighbours, right of way): {speedup}, identical={identical}")
        for name, row in per.items():
            parts = [f"{m} {row[m]['drive_s_per_wall_s']:.1f} s/s (highway-env {100 * row[m]['highway_env_share']:.0f} %)"
                     if "total_s" in row.get(m, {}) else f"{m} {row.get(m)}" for m in modes]
            print(f"{name:14s} ref {row['reference_s']:.2f} s; " + "; ".join(parts))
    return 0


if __name__ == "__main__":
    sys.exit(main())
