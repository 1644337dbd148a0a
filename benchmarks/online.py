"""Benchmark of the online protocol: what an online estimate of the new power-up's offset buys.

Pairs of independent drives of ONE unit (train seed, test seed: another power-up, another draw of
the scenario), highway-env scenarios and manoeuvres with and without stops, consumer and automotive
units. On each pair ``calibrate`` trains LM (the default residual network on ``taps`` features, 3
hidden units: the demo's), ``fir``, ``linear`` and ``none`` on the training drive and scores them on
every row of the test drive, against ``f_band``, under three protocols:

* ``offline``: the static map alone;
* ``standstill``: the map plus zero-velocity updates at the test drive's stops
  (:mod:`accelcal.calib.standstill`);
* ``kalman``: the map plus the encoder-aided Kalman filter with grade and bank states
  (:mod:`accelcal.calib.bias_kalman`).

The prior of both estimators, and the band's between-power-up spread offline, is the preset's
datasheet turn-on repeatability (what a user knows). Per protocol: ``lm_over_floor_static_median``
and ``_max`` (LM's RMSE over the floor with the unit's true parameters), ``lm_over_floor_blind_median``
(over the floor without the test drive's own turn-on: below 1 is what an online estimate can buy),
``lm_over_raw_max`` over excited rows, ``lm_over_fir_mean`` (geometric mean), ``coverage_min`` /
``coverage_max`` over excited rows and ``coverage_pooled`` (the fraction of all excited test rows
inside +/- 2 sigma). Kinematic truth (the dynamic one costs 30x more and adds suspension pitch to the
grade the filter must follow); mean over the weight seeds. Ratios are measured in the same run, on
the same rows.

    python benchmarks/online.py --json [--seeds 0,1,2] [--pairs highway:consumer:3:4:3,...] [--set KEY=VALUE ...]

``--set KEY=VALUE`` (repeatable, dotted sensor spec key, as ``accelcal drive --set``) changes the unit
of every drive of every pair (e.g. ``--set vibration.profile=`` for both presets without their mount's
vibration), validated on every pair's preset before anything runs (exit 2, one line naming the preset
and key) and recorded in ``config.sensor_overrides``; the cached paths and truths are shared.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np
import torch

from accelcal.calib.api import calibrate
from accelcal.commands.sensors import sensor_overrides
from accelcal.core.errors import BadInput
from accelcal.core.cache import Cache
from accelcal.evaluate.datasheet import drive_turn_on_sigma
from accelcal.evaluate.oracle import oracle_floor
from accelcal.sim.pipeline import generate_drive

PROTOCOLS = ("offline", "standstill", "kalman")
TRAINERS = "lm,fir,linear,none"
#: (scenario, preset, train seed, test seed, unit seed): the scenarios of issue 26, half with stops
PAIRS = (("highway", "consumer", 3, 4, 3), ("merge", "automotive", 7, 8, 1),
         ("roundabout", "consumer", 1, 2, 4), ("exit", "automotive", 1, 2, 5),
         ("stop-and-go", "consumer", 0, 1, 0), ("intersection", "automotive", 0, 1, 2),
         ("country-road", "consumer", 0, 1, 6), ("racetrack", "automotive", 0, 1, 7))


def _pairs(text: str | None):
    if not text:
        return PAIRS
    out = []
    for item in text.split(","):
        sc, preset, a, b, u = item.split(":")
        out.append((sc, preset, int(a), int(b), int(u)))
    return tuple(out)


def pair_rows(pair, seeds, cache, overrides: dict | None = None) -> list[dict]:
    scenario, preset, s_tr, s_te, unit = pair
    kw = dict(sensor=preset, truth="kinematic", unit_seed=unit, cache=cache, sensor_overrides=overrides or None)
    train, test = generate_drive(scenario, seed=s_tr, **kw), generate_drive(scenario, seed=s_te, **kw)
    turn_on = drive_turn_on_sigma([train], "xyz")
    gravity = train.record.gravity
    rows = []
    for proto in PROTOCOLS:
        online = "none" if proto == "offline" else proto
        per_seed = [calibrate([train], trainers=TRAINERS, axes="xyz", test=[test], features="taps", hidden=(3,),
                              seed=s, floor=oracle_floor, turn_on_sigma=turn_on, online=online, gravity=gravity)
                    for s in seeds]
        for ax in "xyz":
            got = {t: [rep.row(t, ax) for rep in per_seed] for t in ("lm", "fir", "linear", "none")}
            lm, first = got["lm"], got["lm"][0]
            mean = lambda rs, k: float(np.mean([r[k] for r in rs])) if all(r[k] is not None for r in rs) else None  # noqa: E731
            rows.append({"pair": f"{scenario} {preset} {s_tr}->{s_te} unit {unit}", "protocol": proto, "axis": ax,
                         "unexcited": bool(first["unexcited"]), "rmse": mean(lm, "rmse"), "raw_rmse": first["raw_rmse"],
                         "fir_rmse": mean(got["fir"], "rmse"), "linear_rmse": mean(got["linear"], "rmse"),
                         "floor_static": first["floor_static"], "floor_blind": first["floor_blind"],
                         "coverage_2sigma": mean(lm, "coverage_2sigma"), "sigma_mean": mean(lm, "sigma_mean"),
                         "grade_or_bank": bool("grade" in test and np.max(np.abs(test["grade"])) > 1e-3),
                         "n_rows": int(test.n)})
    return rows


def summary(rows: list[dict]) -> dict:
    out = {}
    for proto in PROTOCOLS:
        ex = [r for r in rows if r["protocol"] == proto and not r["unexcited"] and r["coverage_2sigma"] is not None]
        if not ex:
            out[proto] = None
            continue
        over_fs = [r["rmse"] / r["floor_static"] for r in ex if r["floor_static"]]
        over_fb = [r["rmse"] / r["floor_blind"] for r in ex if r["floor_blind"]]
        over_raw = [r["rmse"] / r["raw_rmse"] for r in ex]
        over_fir = [r["rmse"] / r["fir_rmse"] for r in ex if r["fir_rmse"]]
        cov = [r["coverage_2sigma"] for r in ex]
        worst = max(ex, key=lambda r: r["rmse"] / r["raw_rmse"])
        out[proto] = {"excited_rows": len(ex),
                      "lm_over_floor_static_median": float(np.median(over_fs)),
                      "lm_over_floor_static_max": float(np.max(over_fs)),
                      "lm_over_floor_blind_median": float(np.median(over_fb)) if over_fb else None,
                      "lm_over_raw_max": float(np.max(over_raw)), "lm_over_raw_max_at": f"{worst['pair']} {worst['axis']}",
                      "lm_over_fir_mean": float(math.exp(np.mean(np.log(over_fir)))),
                      "coverage_min": float(np.min(cov)), "coverage_max": float(np.max(cov)),
                      "coverage_pooled": float(np.average(cov, weights=[r["n_rows"] for r in ex])),
                      "rows_raw_above_1_5_floor_static": sum(r["raw_rmse"] > 1.5 * r["floor_static"] for r in ex),
                      "lm_beats_raw_there": sum(r["rmse"] < r["raw_rmse"] for r in ex
                                                if r["raw_rmse"] > 1.5 * r["floor_static"])}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pairs", default=None, help="SCENARIO:PRESET:TRAIN_SEED:TEST_SEED:UNIT_SEED,... (default: 8 pairs)")
    ap.add_argument("--seeds", default="0,1,2", help="calibrate's weight seeds, comma list (default 0,1,2)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="sensor spec override of every drive's unit, dotted TOML key (repeatable), e.g. "
                         "vibration.profile= (no mount vibration); checked on every pair's preset")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    seeds = [int(s) for s in args.seeds.split(",")]
    try:
        overrides = sensor_overrides(args.set, dict.fromkeys(p[1] for p in _pairs(args.pairs)))
    except BadInput as exc:     # the CLI's contract: exit 2, one line, nothing run
        print(f"online: error: {exc}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    cache = Cache()
    rows = []
    for i, pair in enumerate(_pairs(args.pairs)):
        print(f"online: pair {i + 1}: {pair}" + (f" with --set {overrides}" if overrides else ""), file=sys.stderr)
        rows += pair_rows(pair, seeds, cache, overrides)
    out = {"pairs": len(_pairs(args.pairs)), "seeds": seeds, **summary(rows), "rows": rows,
           "config": {"truth": "kinematic", "features": "taps", "hidden": [3], "trainers": TRAINERS,
                      "scored_against": "f_band", "prior": "datasheet turn-on repeatability",
                      "sensor_overrides": overrides},
           "wall_s": time.perf_counter() - t0}
    print(json.dumps(out, indent=None if args.json else 1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
