"""Benchmark of `make demo` warm (every drive's path and truth cached): its wall and CPU time and the
lines it prints, against a baseline measured in the same run (issue 37).

The demo is ``accelcal demo`` on its defaults (test drive ``intersection``, gd and adam at most
``DemoConfig.first_order_epochs`` epochs, the short tables). The baseline is the protocol the demo
had before issue 37, run by today's code: ``--test u-turn --first-order-epochs none --verbose`` (the
test drive that never stops, gd and adam on their own caps of 1000 and 3000 epochs, the full tables).
Both run first once to fill the cache (untimed), then alternately ``--runs`` times each, in a fresh
process each time (imports counted: that is what `make demo` costs), all in one process pool-free
run (``--workers 1``: the default when every drive is cached). Wall times on a shared machine move
with its load: compare the ratio, which both sides of one run share, and read ``loadavg``.

Keys: ``demo`` and ``baseline``, each ``wall_s`` and ``cpu_s`` (per run: the child's user + system
time), ``wall_median_s``, ``cpu_median_s``, ``lines`` (stdout + stderr lines of the last run: the demo's
progress lines are on stderr) and ``stdout_lines``; ``wall_ratio`` and ``cpu_ratio`` (demo median over
baseline median); from the demo's results.json: ``standstill_rows`` (per repeat),
``largest_online_offline_change`` (m/s^2, over every trainer, axis and repeat), ``first_order_budget``,
``took_s`` (the demo's own "took", imports left out: the last run's);
``loadavg`` (1, 5, 15 min, before and after); ``seconds``.

    python benchmarks/demo.py --json [--runs 3]
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEMO: list[str] = []
BASELINE = ["--test", "u-turn", "--first-order-epochs", "none", "--verbose"]


def run_once(out: Path, extra: list[str]) -> dict:
    """One `accelcal demo` in a fresh process: wall, CPU (user + system of the child) and its output lines."""
    cmd = [sys.executable, "-m", "accelcal.cli", "demo", "--out", str(out), "--force", "--workers", "1", *extra]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"demo {' '.join(extra)} failed (exit {proc.returncode}): {proc.stderr.strip()[-500:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_s": wall, "cpu_s": cpu, "stdout_lines": len(proc.stdout.splitlines()),
            "lines": len(proc.stdout.splitlines()) + len(proc.stderr.splitlines())}


def _side(runs: list[dict]) -> dict:
    return {"wall_s": [r["wall_s"] for r in runs], "cpu_s": [r["cpu_s"] for r in runs],
            "wall_median_s": statistics.median(r["wall_s"] for r in runs),
            "cpu_median_s": statistics.median(r["cpu_s"] for r in runs),
            "lines": runs[-1]["lines"], "stdout_lines": runs[-1]["stdout_lines"]}


def _from_results(path: Path) -> dict:
    res = json.loads(path.read_text())
    on = res.get("online") or {}
    change = 0.0
    for on_rep, off_rep in zip(on.get("repeats") or [], res["repeats"]):
        off = {(r["trainer"], r["axis"]): r["rmse"] for r in off_rep["results"]}
        change = max([change] + [abs(r["rmse"] - off[r["trainer"], r["axis"]]) for r in on_rep["results"]])
    return {"test_scenario": res["test_scenario"], "took_s": res["timings"]["total_s"],
            "standstill_rows": [d.get("standstill_rows") for d in on.get("estimator") or []],
            "largest_online_offline_change": change,
            "first_order_budget": (res.get("summary") or {}).get("budget")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object on one line")
    ap.add_argument("--runs", type=int, default=3, help="timed runs of each side (default 3)")
    args = ap.parse_args(argv)
    if args.runs < 1:
        raise SystemExit("--runs must be >= 1")
    t0 = time.perf_counter()
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="accelcal-bench-demo-") as tmp:
        demo_out, base_out = Path(tmp) / "demo", Path(tmp) / "baseline"
        for out, extra in ((demo_out, DEMO), (base_out, BASELINE)):     # fill the cache, untimed
            run_once(out, extra)
        demo, base = [], []
        for i in range(args.runs):
            base.append(run_once(base_out, BASELINE))
            demo.append(run_once(demo_out, DEMO))
            print(f"run {i + 1}/{args.runs}: demo {demo[-1]['wall_s']:.1f} s, baseline {base[-1]['wall_s']:.1f} s",
                  file=sys.stderr, flush=True)
        out = {"demo": {**_side(demo), **_from_results(demo_out / "results.json")},
               "baseline": {**_side(base), **_from_results(base_out / "results.json"), "args": BASELINE}}
    out["wall_ratio"] = out["demo"]["wall_median_s"] / out["baseline"]["wall_median_s"]
    out["cpu_ratio"] = out["demo"]["cpu_median_s"] / out["baseline"]["cpu_median_s"]
    out["loadavg"] = {"before": list(load0), "after": list(os.getloadavg())}
    out["cores"] = os.cpu_count()
    out["seconds"] = time.perf_counter() - t0
    print(json.dumps(out, indent=None if args.json else 2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
