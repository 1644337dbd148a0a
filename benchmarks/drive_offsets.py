"""Benchmark of the per-drive offsets: LM against ``fir`` on a part with something nonlinear to learn,
with and without one offset per training power-up (:mod:`accelcal.calib.drive_offsets`).

The unit is a +-2 g part with a 2 % FS quadratic nonlinearity (the ``consumer`` preset with
``output.range_g = 2``, ``scale.quadratic_pct_fs = 2`` and the +-2 g LSB, 0.061 mg; every other
term as the preset, the 1 mg turn-on repeatability included). Per seed s (one unit per seed, unit
seed s): three training drives (highway, slalom, accel-brake: three power-ups) and one test drive
(u-turn: a fourth power-up, a scenario none of them is), kinematic truth, scored against ``f_band``
on x and y (z: the flat drives hardly move it). ``calibrate`` trains LM (the demo's residual network,
``taps`` features, 3 hidden units) and ``fir`` (least squares on the same inputs) from the same start,
offline (no online estimate): the test RMSE then also carries the new power-up's turn-on, which no
training drive can know, so the ratio is diluted toward 1 by it.

Keys: per protocol ``with_offsets`` / ``pooled``: ``lm_over_fir_mean`` (mean over seeds of the
per-seed mean of LM/fir over x and y) with ``ci95`` (Student t over the seeds), ``wins`` (rows with
LM below fir) of ``rows``, ``lm_over_floor_blind_median``; and ``offsets``: the fraction of fitted
offset differences (LM, x and y) within 3 sigma of the true turn-on differences, and the median
|error| / sigma. ``seconds`` is the wall time.

    python benchmarks/drive_offsets.py --json [--seeds 10] [--first-seed 0] [--hidden 3]
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
import torch
from scipy import stats

from accelcal.calib.api import calibrate
from accelcal.evaluate.oracle import add_true_turn_on, oracle_floor
from accelcal.sim.pipeline import generate_drive

#: the +-2 g, 2 % FS part (module docstring); LSB of a 16-bit +-2 g output (e.g. LSM6DSO at FS = 2 g:
#: 0.061 mg/LSB, DS12140 Table 2)
PART = {"output.range_g": 2.0, "scale.quadratic_pct_fs": [2.0, 2.0, 2.0], "quantization.lsb_mg": 0.061}
TRAIN = ("highway", "slalom", "accel-brake")
TEST = "u-turn"
AXES = "xy"


def one_seed(s: int, hidden=(3,)) -> dict:
    kw = dict(sensor="consumer", sensor_overrides=PART, truth="kinematic", unit_seed=s)
    train = [generate_drive(sc, seed=10 * s + i, **kw) for i, sc in enumerate(TRAIN)]
    test = [generate_drive(TEST, seed=10 * s + 5, **kw)]
    out = {}
    for name, on in (("with_offsets", True), ("pooled", False)):
        rep = calibrate(train, test=test, trainers=("lm", "fir"), axes=AXES, features="taps", hidden=hidden,
                        seed=s, floor=oracle_floor, drive_offsets=on, with_uncertainty=False)
        rows = {(r["trainer"], r["axis"]): r for r in rep.rows}
        out[name] = [{"axis": a, "lm": rows["lm", a]["rmse"], "fir": rows["fir", a]["rmse"],
                      "floor_blind": rows["lm", a]["floor_blind"], "unexcited": rows["lm", a]["unexcited"]}
                     for a in AXES]
        if on:
            # the drawn turn-on beside the fitted offsets: the oracle's, not the calibrator's
            fit = add_true_turn_on(rep, train).models["lm"].info["drive_offsets"]
            est, std, true = (np.asarray(fit[k]) for k in ("turn_on_est", "offset_std", "turn_on_true"))
            z = [(est[d] - est[0] - (true[d] - true[0])) / np.hypot(std[d], std[0]) for d in range(1, len(est))]
            out["offset_z"] = np.abs(np.concatenate(z)).tolist()
    return out


def summarize(per_seed: list[dict], name: str) -> dict:
    ratios, wins, rows, blind = [], 0, 0, []
    for r in per_seed:
        keep = [x for x in r[name] if not x["unexcited"]]
        ratios.append(float(np.mean([x["lm"] / x["fir"] for x in keep])))
        wins += sum(x["lm"] < x["fir"] for x in keep)
        rows += len(keep)
        blind += [x["lm"] / x["floor_blind"] for x in keep if x["floor_blind"]]
    m = float(np.mean(ratios))
    half = float(stats.t.ppf(0.975, len(ratios) - 1) * np.std(ratios, ddof=1) / np.sqrt(len(ratios))) \
        if len(ratios) > 1 else float("nan")
    return {"lm_over_fir_mean": m, "ci95": [m - half, m + half], "per_seed": ratios, "wins": int(wins),
            "rows": int(rows), "lm_over_floor_blind_median": float(np.median(blind)) if blind else None}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--seeds", type=int, default=10, help="number of seeds (units), default 10")
    ap.add_argument("--first-seed", type=int, default=0, help="seeds run from this one (default 0)")
    ap.add_argument("--hidden", type=int, default=3, help="hidden units of LM's network (default 3, the demo's)")
    args = ap.parse_args(argv)
    # one thread: the same numbers whatever else runs (two threads reorder LM's sums under load, and
    # early stopping then picks another epoch)
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    per_seed = []
    for s in range(args.first_seed, args.first_seed + args.seeds):
        per_seed.append(one_seed(s, (args.hidden,)))
        print(f"seed {s} done ({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)
    z = np.concatenate([r["offset_z"] for r in per_seed])
    out = {"part": PART, "train": list(TRAIN), "test": TEST, "axes": AXES, "seeds": args.seeds,
           "first_seed": args.first_seed, "hidden": args.hidden,
           "with_offsets": summarize(per_seed, "with_offsets"), "pooled": summarize(per_seed, "pooled"),
           "offsets": {"within_3_sigma": float(np.mean(z <= 3.0)), "median_abs_z": float(np.median(z)),
                       "n": int(len(z))},
           "seconds": time.perf_counter() - t0}
    print(json.dumps(out, indent=None if args.json else 2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
