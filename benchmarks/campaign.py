"""Cells per hour of a calibration campaign: the cross-drive protocol over seeds, measured in one run.

    python benchmarks/campaign.py [--json] [--seeds 10] [--duration 30] [--scenario accel-brake]

The campaign is a stress sweep (:mod:`accelcal.evaluate.stress`): ``--seeds`` seeds x the trainers
``lm``, ``fir`` and ``linear``, axes x, y and z, each cell trained on one drive of its unit and tested on
another (``protocols = ["cross-drive"]``), dynamic truth. It is run three times on the same spec, each
into a fresh folder and against a fresh cache, so that every run makes its own drives:

* ``sequential``: ``--workers 1`` (one worker process, the serial reference);
* ``pool``: ``--workers 2`` on the local spawn pool;
* ``ray``: two local Ray workers where the optional ``ray`` extra is installed, else
  ``"not installed"``.

Prints ONE JSON object with ``--json``. Per run it gives ``cells_per_hour`` and ``wall_s``, and
``pool_over_sequential`` (and ``ray_over_sequential``) is the speed-up on this machine.
``batched`` is ``null``: :func:`accelcal.calib.lm_batched.train_lm_batched` is not yet wired into
``calibrate``, so a campaign cannot use it (``benchmarks/lm.py`` measures it on its own:
``batched_speedup_b30``). ``same_numbers`` checks that the runs' records agree, wall-clock keys left out.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import os
import sys
import tempfile
import time
from pathlib import Path

from accelcal.evaluate.stress.run import run_sweep
from accelcal.evaluate.stress.spec import spec_from_mapping


def _spec(args):
    return spec_from_mapping({
        "name": "campaign benchmark", "scenarios": [args.scenario], "sensors": ["consumer"],
        "seeds": args.seeds, "trainers": ["lm", "fir", "linear"], "protocols": ["cross-drive"],
        "truth": "dynamic", "duration": args.duration, "axes": ["x", "y", "z"], "features": "taps",
        "reference": "truth"}, source="benchmarks/campaign.py")


def _run(spec, workers: int, backend: str, root: Path) -> tuple[dict, list]:
    out, cache = root / f"{backend}-{workers}", root / f"cache-{backend}-{workers}"
    t = time.perf_counter()
    outcome = run_sweep(spec, out, workers=workers, backend=backend, cache_dir=cache, log=None)
    wall = time.perf_counter() - t
    n = len(outcome.cells)
    rows = sorted((cid, [{k: v for k, v in r.items() if k != "seconds"} for r in rec["rows"]])
                  for cid, rec in outcome.records.items())
    return {"workers": workers, "backend": backend, "cells": n, "failed": outcome.failed, "wall_s": wall,
            "cells_per_hour": 3600.0 * n / wall}, rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--scenario", default="accel-brake")
    args = ap.parse_args(argv)
    spec = _spec(args)
    with tempfile.TemporaryDirectory(prefix="accelcal-campaign-") as tmp:
        root = Path(tmp)
        seq, seq_rows = _run(spec, 1, "local", root)
        pool, pool_rows = _run(spec, 2, "local", root)
        ray = "not installed"
        ray_rows = None
        if importlib.util.find_spec("ray") is not None:
            ray, ray_rows = _run(spec, 2, "ray", root)
    result = {"protocol": "cross-drive", "seeds": args.seeds, "trainers": ["lm", "fir", "linear"], "axes": "xyz",
              "scenario": args.scenario, "duration_s": args.duration, "sequential": seq, "pool": pool, "ray": ray,
              "batched": None, "batched_note": "train_lm_batched is not wired into calibrate (benchmarks/lm.py "
                                               "batched_speedup_b30 measures it alone)",
              "pool_over_sequential": pool["cells_per_hour"] / seq["cells_per_hour"],
              "ray_over_sequential": (ray["cells_per_hour"] / seq["cells_per_hour"]) if isinstance(ray, dict) else None,
              "same_numbers": seq_rows == pool_rows and (ray_rows is None or ray_rows == seq_rows),
              "machine": {"cpus": os.cpu_count()}}
    if args.json:
        print(json.dumps(result))
    else:
        print(f"sequential {seq['cells_per_hour']:.0f} cells/h, pool {pool['cells_per_hour']:.0f} cells/h "
              f"({result['pool_over_sequential']:.2f}x), ray: {ray if isinstance(ray, str) else ray['cells_per_hour']}")
    return 0 if result["same_numbers"] and not seq["failed"] and not pool["failed"] else 1


if __name__ == "__main__":
    sys.exit(main())
