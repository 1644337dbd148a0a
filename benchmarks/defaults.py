"""Benchmark of the plain command: ``accelcal calibrate TRAIN --test TEST`` with no other flag, on pairs
no other test or benchmark uses, every shipped preset (issue 37).

Per pair (preset, training scenario, test scenario, unit seed): one training drive and one test drive of
the same unit (two power-ups), written with ``accelcal drive``'s defaults (kinematic truth), then the
CLI's own ``calibrate`` (its parser, so every default is the command's) with ``--trainer lm,fir,linear
--seeds 0,1,2,3,4``: the extra trainers do not move LM (one draw of the initial weights, the same for
every network trainer) and give the yardsticks beside it. Per row (pair x axis x weight seed): LM's,
fir's, linear's and raw RMSE, ``floor_blind``, LM's coverage and mean sigma.

Keys: ``rows`` (pair x axis), ``lm_below_raw`` (rows where raw > 1.2 floor_blind, and how many of them
LM is below raw on in every seed), ``lm_over_fir_p95`` (95th percentile of LM / fir over rows x seeds),
``coverage_pooled`` (LM, all rows and seeds), ``sigma_over_rmse_max`` (the worst row's mean sigma over
its RMSE), ``pass`` (the issue's four Done-when checks), ``seconds``.

    python benchmarks/defaults.py --json [--pairs N] [--seeds 0,1,2,3,4] [--cache DIR]
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import time
from pathlib import Path

import numpy as np

#: (preset, train scenario, test scenario, unit seed): the review's four failing pairs first, then one
#: per preset more; scenario pairs and unit seeds no test or other benchmark uses
PAIRS = (
    ("iim42652", "slalom", "merge", 3),
    ("paper", "racetrack", "two-way", 5),
    ("adxl355", "roundabout", "stop-and-go", 2),
    ("automotive", "merge", "roundabout", 4),
    ("consumer", "highway", "intersection", 6),
    ("tactical", "skidpad", "brake", 7),
    ("ideal", "lane-change", "exit", 1),
    ("paper", "highway-calm", "accel-brake", 8),
    ("adxl355", "country-road", "highway", 9),
    ("iim42652", "stop-and-go", "racetrack", 11),
    ("consumer", "rough", "u-turn", 12),
    ("automotive", "highway-aggressive", "grade", 13),
)
EXACT = 1e-9         # m/s^2: an error below this is rounding (the ideal part)
BLIND_MARGIN = 1.2    # the "raw > 1.2 x floor_blind": where a calibration can help


def drive_file(cache: Path, preset: str, scenario: str, unit_seed: int, seed: int) -> Path:
    """One drive of ``accelcal drive``'s defaults, written once into ``cache``."""
    from accelcal.sim.pipeline import generate_drive
    path = cache / f"{preset}_{scenario}_u{unit_seed}_s{seed}.parquet"
    if not path.exists():
        generate_drive(scenario, sensor=preset, seed=seed, unit_seed=unit_seed).save(path)
    return path


def plain_calibrate(train: Path, test: Path, seeds: str, flags=()) -> dict:
    """The CLI's calibrate, parsed as the user types it (every default the command's), as ``--json``."""
    from accelcal.cli import build_parser
    from accelcal.commands import calibrate as cmd
    args = build_parser().parse_args(["calibrate", str(train), "--test", str(test), "--trainer", "lm,fir,linear",
                                      "--seeds", seeds, "--json", "--progress", "off", *flags])
    with contextlib.redirect_stderr(io.StringIO()):
        return cmd.run(args)


def pair_rows(out: dict, pair) -> list[dict]:
    rows = []
    by = {}
    for rep in out["repeats"]:
        for r in rep["results"]:
            by.setdefault((r["axis"], r["trainer"]), []).append(r)
    for axis in sorted({a for a, _ in by}):
        lm, fir, lin = by[axis, "lm"], by[axis, "fir"], by[axis, "linear"]
        rows.append({"preset": pair[0], "train": pair[1], "test": pair[2], "unit_seed": pair[3], "axis": axis,
                     "raw": lm[0]["raw_rmse"], "floor_blind": lm[0]["floor_blind"],
                     "unexcited": lm[0]["unexcited"], "train_unexcited": lm[0]["train_unexcited"],
                     "lm": [r["rmse"] for r in lm], "fir": [r["rmse"] for r in fir],
                     "linear": [r["rmse"] for r in lin],
                     "lm_coverage": [r["coverage_2sigma"] for r in lm],
                     "lm_sigma_mean": [r["sigma_mean"] for r in lm],
                     "lm_n": lm[0].get("n_test")})
    return rows


def summarize(rows: list[dict]) -> dict:
    """The issue's four checks over ``rows``. Rows whose raw error is rounding (below :data:`EXACT`: the ideal
    part) count nowhere: a ratio or a coverage of errors of 1e-16 m/s^2 measures float64, not a calibration."""
    rows = [r for r in rows if r["raw"] > EXACT]
    helped = [r for r in rows if r["floor_blind"] is not None and r["raw"] > BLIND_MARGIN * r["floor_blind"]]
    worse = [f"{r['preset']} {r['train']}->{r['test']} {r['axis']}" for r in helped
             if max(r["lm"]) >= r["raw"]]
    ratios = np.concatenate([np.asarray(r["lm"]) / np.asarray(r["fir"]) for r in rows if min(r["fir"]) > EXACT])
    cov = [c for r in rows for c in r["lm_coverage"] if c is not None]
    banded = [r for r in rows if r["lm_sigma_mean"][0] is not None]
    sig = [float(np.mean(r["lm_sigma_mean"]) / np.mean(r["lm"])) for r in banded]
    worst = banded[int(np.argmax(sig))] if banded else None
    p95 = float(np.percentile(ratios, 95))
    pooled = float(np.mean(cov)) if cov else None
    # the same rows, where the closed form on the same inputs (linear) is below raw too: a map from the
    # training drive can help there, so LM has no excuse (the proposed wording, issue 37's closing note)
    fixable = [r for r in helped if max(r["linear"]) < r["raw"]]
    worse_fixable = [f"{r['preset']} {r['train']}->{r['test']} {r['axis']}" for r in fixable if max(r["lm"]) >= r["raw"]]
    wide = [f"{r['preset']} {r['train']}->{r['test']} {r['axis']}" for r, v in zip(banded, sig) if v > 2.0]
    checks = {"lm_below_raw": not worse, "lm_over_fir_p95": p95 <= 1.05,
              "coverage_pooled": pooled is not None and 0.90 <= pooled <= 0.98,
              "sigma_over_rmse": bool(sig) and max(sig) <= 2.0}
    return {"lm_below_raw": {"rows": len(helped), "lm_worse_rows": worse},
            "lm_below_raw_where_linear_is": {"rows": len(fixable), "lm_worse_rows": worse_fixable},
            "sigma_over_rmse_above_2": {"rows": len(banded), "wide_rows": wide},
            "lm_over_fir_p95": p95, "lm_over_fir_max": float(ratios.max()),
            "coverage_pooled": pooled, "coverage_min_row": min(float(np.mean(r["lm_coverage"])) for r in banded)
            if banded else None,
            "sigma_over_rmse_max": max(sig) if sig else None,
            "sigma_over_rmse_worst_row": None if worst is None else
            f"{worst['preset']} {worst['train']}->{worst['test']} {worst['axis']}",
            "checks": checks, "pass": all(checks.values())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object (the default output)")
    ap.add_argument("--pairs", type=int, default=len(PAIRS), help=f"the first N pairs (default all {len(PAIRS)})")
    ap.add_argument("--seeds", default="0,1,2,3,4", help="LM's weight seeds (default 0,1,2,3,4)")
    ap.add_argument("--flags", default="", help="more calibrate flags, to compare with the plain command "
                    "(e.g. '--features paper --axes x')")
    ap.add_argument("--cache", default=".cache/bench-defaults", help="folder of the drives (made if missing)")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    cache = Path(args.cache)
    cache.mkdir(parents=True, exist_ok=True)
    rows = []
    for i, pair in enumerate(PAIRS[:args.pairs]):
        preset, tr, te, u = pair
        train = drive_file(cache, preset, tr, u, seed=100 + u)
        test = drive_file(cache, preset, te, u, seed=200 + u)
        rows += pair_rows(plain_calibrate(train, test, args.seeds, args.flags.split()), pair)
        print(f"[{i + 1}/{args.pairs}] {preset} {tr} -> {te}", file=sys.stderr)
    print(json.dumps({"rows": rows, **summarize(rows), "seeds": args.seeds, "flags": args.flags,
                      "seconds": round(time.perf_counter() - t0, 1)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
