"""Benchmark of the floors: does any calibrator beat ``floor_filtered``? (It must not.)

A floor is only a floor if nothing scores below it. ``floor_filtered``
(:mod:`accelcal.evaluate.oracle`) is the best non-causal linear filter of the raw output
corrected with the unit's TRUE parameters, fitted in hindsight on the scored rows; every
calibrator here is causal, sees only the raw output and is fitted on another drive. So on every
row ``rmse / floor_filtered`` should be >= 1 (up to the in-sample bias of the floor's own fit,
sqrt(1 - p/N) with p = 154 coefficients: 0.987 on 6000 rows); goal: the minimum over the grid
>= 0.97.

The grid: scenarios x sensor presets x the three axes x trainers. For each (scenario, preset)
ONE unit (``--unit-seed``) drives twice: a training drive (``--train-seed``) and a test drive
(``--test-seed``): another power cycle (turn-on bias) and independent noise
(:mod:`accelcal.sim.seeds`), scored on all of the test drive's rows against the band-limited truth
``f_band`` (``calibrate(..., timing="band")``, reference ``truth``). The training drive is cut
85 / 15 (training / validation for early stopping). Trainers:

* ``lm``, ``gn``: the paper's network per axis (features ``paper``: n(k), a_o(k), a_o(k-1) of that
  axis; 3-10-1, tanh; Nguyen-Widrow start shared by both; default options: 1000 epochs,
  6 validation failures);
* ``fir``: least squares on the same ``paper`` inputs (the network's linear part alone);
* ``linear``: bias + scale + misalignment on the three current raw axes;
* ``lm-taps``: LM on features ``taps`` (a_o(k), a_o(k-1) of all three axes), axes x, y, z in one
  network with 3 hidden units (``calibrate``'s measured choice for 3 axes; the residual network:
  skip part fixed at its least-squares fit, hidden units on the envelope-clamped inputs);
* ``fir-taps``: that skip part alone (``fir`` on the ``taps`` features).

Truth ``dynamic`` by default (the vehicle model's response: more realistic excitation than the
kinematic path, about 1-2 s more per drive, once: reference paths and truths come from the cache,
:class:`accelcal.core.cache.Cache`, ``$ACCELCAL_CACHE``); ``--truth kinematic`` is cheaper. The
default grid (3 x 3 x 3 axes x 6 trainers, 60 s drives) takes 15 s with a warm cache on an idle
core (85 s while other jobs shared the 2 cores of the machine).

Prints ONE JSON object with ``--json``: ``min_rmse_over_floor`` (and where: ``argmin``),
``goal_met``, ``ratio`` (the spread over the grid and per trainer: min / median / max),
``floor_static_over_filtered``, ``lm_vs_fir`` (LM's RMSE over fir's on the same inputs, per
(scenario, preset, axis) cell: where LM beats its own linear part and by how much), ``config``
and ``rows`` (scenario, preset, axis, trainer, rmse, floor_static, floor_filtered, ratio,
scored_against, ...). A row whose truth is constant on the test drive (accel-brake's y: a
straight line) has a floor at rounding level and no ratio (``rows_without_floor``).

    python benchmarks/floors.py --json [--scenarios highway,slalom,accel-brake]
        [--presets consumer,automotive,tactical] [--duration 60] [--truth dynamic]
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
import torch

from accelcal.core.cache import Cache
from accelcal.core.vocab import AXES

from accelcal.calib.api import calibrate
from accelcal.calib.report import floor_ratio
from accelcal.evaluate.oracle import oracle_floor
from accelcal.sim.pipeline import generate_drive

GOAL = 0.97
SCENARIOS = ("highway", "slalom", "accel-brake")
PRESETS = ("consumer", "automotive", "tactical")

#: The two calls behind the rows (one per axis for the paper features, one for all axes with taps);
#: ``linear`` ignores the features (its inputs are the three raw axes), so it runs in the first only.
PAPER_CALL = {"trainers": ("lm", "gn", "fir", "linear"), "features": "paper", "hidden": (10,)}
TAPS_CALL = {"trainers": ("lm", "fir"), "features": "taps", "hidden": (3,), "suffix": "-taps"}


def cell_rows(train, test, *, scenario: str, preset: str, epochs: int | None = None, axes: str = "xyz",
              trainers=PAPER_CALL["trainers"], taps: bool = True, seed: int = 0, floor=oracle_floor) -> list[dict]:
    """The rows of one (scenario, preset) cell: the paper-feature ``trainers`` per axis, and the
    taps network over all ``axes`` at once; ``floor``: the hook of ``calibrate``."""
    def opts(names):
        return {t: {"epochs": epochs} for t in names if t in ("lm", "gn")} if epochs is not None else None

    out = []
    calls = [({**PAPER_CALL, "trainers": tuple(trainers)}, a) for a in axes] + ([(TAPS_CALL, axes)] if taps else [])
    for call, ax in calls:
        rep = calibrate([train], test=[test], trainers=call["trainers"], features=call["features"], axes=ax,
                        hidden=call["hidden"], options=opts(call["trainers"]), seed=seed, reference="truth",
                        timing="band", floor=floor)
        for r in rep.rows:
            out.append({"scenario": scenario, "preset": preset, "axis": r["axis"],
                        "trainer": r["trainer"] + call.get("suffix", ""), "features": call["features"],
                        "rmse": r["rmse"], "raw_rmse": r["raw_rmse"], "floor_static": r["floor_static"],
                        "floor_filtered": r["floor_filtered"], "ratio": floor_ratio(r),
                        "scored_against": r["scored_against"], "iterations": r["iterations"],
                        "stop_reason": r["stop_reason"], "seconds": r["seconds"]})
    return out


def drives(scenario: str, preset: str, *, truth: str, duration: float | None, unit_seed: int,
           train_seed: int, test_seed: int, cache):
    """One unit, two drives of the scenario: different seeds, so another power cycle and noise."""
    kw = dict(sensor=preset, truth=truth, duration=duration, unit_seed=unit_seed, cache=cache)
    return (generate_drive(scenario, seed=train_seed, **kw), generate_drive(scenario, seed=test_seed, **kw))


def spread(values) -> dict:
    v = np.asarray([x for x in values if x is not None], dtype=np.float64)
    if not len(v):
        return {"min": None, "median": None, "max": None, "n": 0}
    return {"min": float(v.min()), "median": float(np.median(v)), "max": float(v.max()), "n": int(len(v))}


def summarize(rows: list[dict], goal: float = GOAL) -> dict:
    """The headline over ``rows``: the minimum of rmse / floor_filtered and where it occurs, the
    spread, and how LM compares with fir on the same inputs."""
    scored = [r for r in rows if r["ratio"] is not None]
    worst = min(scored, key=lambda r: r["ratio"]) if scored else None
    trainers = list(dict.fromkeys(r["trainer"] for r in rows))
    by_key = {(r["scenario"], r["preset"], r["axis"], r["trainer"]): r for r in rows}
    lm_vs_fir = {}
    for lm, fir in (("lm", "fir"), ("lm-taps", "fir-taps")):
        # cells with a floor only: where the truth is constant (no floor) both are at rounding level
        pairs = [(k[:3], r["rmse"] / by_key[(*k[:3], fir)]["rmse"]) for k, r in by_key.items()
                 if k[3] == lm and r["ratio"] is not None and (*k[:3], fir) in by_key]
        if not pairs:
            continue
        best = min(pairs, key=lambda p: p[1])
        lm_vs_fir[f"{lm}/{fir}"] = {**spread(p[1] for p in pairs),
                                    "cells_lm_better": int(sum(p[1] < 1.0 for p in pairs)),
                                    "cells_lm_better_by_1pct": int(sum(p[1] < 0.99 for p in pairs)),
                                    "best_at": dict(zip(("scenario", "preset", "axis"), best[0])),
                                    "cells": [{"scenario": c[0], "preset": c[1], "axis": c[2], "ratio": v}
                                              for c, v in pairs]}
    m = worst["ratio"] if worst else None
    return {"min_rmse_over_floor": m, "goal": goal, "goal_met": m is not None and m >= goal,
            "argmin": None if worst is None else {k: worst[k] for k in ("scenario", "preset", "axis", "trainer",
                                                                         "rmse", "floor_filtered")},
            "rows_below_goal": int(sum(r["ratio"] < goal for r in scored)),
            "rows_without_floor": int(len(rows) - len(scored)),
            "ratio": {"all": spread(r["ratio"] for r in scored),
                      **{t: spread(r["ratio"] for r in scored if r["trainer"] == t) for t in trainers}},
            "floor_static_over_filtered": spread(r["floor_static"] / r["floor_filtered"] for r in scored),
            "lm_vs_fir": lm_vs_fir}


def run(scenarios=SCENARIOS, presets=PRESETS, *, truth: str = "dynamic", duration: float | None = 60.0,
        unit_seed: int = 7, train_seed: int = 1, test_seed: int = 2, epochs: int | None = None,
        axes: str = "xyz", taps: bool = True, cache=None, progress=None) -> dict:
    """The whole grid and its summary (the ``--json`` object)."""
    if train_seed == test_seed:
        raise ValueError("the test drive needs another seed than the training drive (independent noise)")
    cache = cache if cache is not None else Cache()
    t0 = time.perf_counter()
    rows, sim_s = [], 0.0
    for sc in scenarios:
        for preset in presets:
            t1 = time.perf_counter()
            tr, te = drives(sc, preset, truth=truth, duration=duration, unit_seed=unit_seed,
                            train_seed=train_seed, test_seed=test_seed, cache=cache)
            sim_s += time.perf_counter() - t1
            rows += cell_rows(tr, te, scenario=sc, preset=preset, epochs=epochs, axes=axes, taps=taps)
            if progress:
                progress(f"{sc} {preset}: {time.perf_counter() - t0:.0f} s")
    out = summarize(rows)
    out["config"] = {"scenarios": list(scenarios), "presets": list(presets), "axes": axes, "truth": truth,
                     "duration_s": duration, "unit_seed": unit_seed, "train_seed": train_seed,
                     "test_seed": test_seed, "reference": "truth", "timing": "band",
                     "epochs": epochs if epochs is not None else "default (1000, 6 validation failures)",
                     "trainers": {"lm, gn, fir, linear": PAPER_CALL, "lm-taps, fir-taps": TAPS_CALL}}
    out["wall_s"] = time.perf_counter() - t0
    out["sim_s"] = sim_s
    out["rows"] = rows
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", default=",".join(SCENARIOS))
    ap.add_argument("--presets", default=",".join(PRESETS))
    ap.add_argument("--axes", default="xyz")
    ap.add_argument("--truth", default="dynamic", choices=("kinematic", "dynamic"))
    ap.add_argument("--duration", type=float, default=60.0, help="seconds per drive (default 60)")
    ap.add_argument("--unit-seed", type=int, default=7)
    ap.add_argument("--train-seed", type=int, default=1)
    ap.add_argument("--test-seed", type=int, default=2)
    ap.add_argument("--epochs", type=int, default=None, help="cap for lm / gn (default: their own, 1000)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    out = run(tuple(s for s in a.scenarios.split(",") if s), tuple(p for p in a.presets.split(",") if p),
              truth=a.truth, duration=a.duration, unit_seed=a.unit_seed, train_seed=a.train_seed,
              test_seed=a.test_seed, epochs=a.epochs, axes="".join(x for x in a.axes if x in AXES),
              progress=lambda s: print(s, file=sys.stderr, flush=True))
    if a.json:
        print(json.dumps(out, allow_nan=False))
    else:
        print(json.dumps({k: v for k, v in out.items() if k != "rows"}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
