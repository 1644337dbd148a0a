"""Benchmark of generalization: is the default network worse than no calibration on the NEXT drive?

A calibration is trained on one drive and used on the drives that follow. This benchmark takes
pairs of independent drives of ONE unit (``generate_drive(scenario, sensor=..., truth="dynamic",
seed=train_seed / test_seed, unit_seed=u)``: the same manufacturing draw, another power cycle,
independent noise and another traffic / trajectory draw, :mod:`accelcal.sim.seeds`), trains
``calibrate``'s DEFAULT network (features ``paper``: n(k), a_o(k), a_o(k-1) of the axis; 3-10-1,
tanh; default LM options) on the first drive (cut 85 / 15 into training / validation) and scores
it on every row of the second, beside ``fir`` (least squares on the same inputs), ``linear`` (bias,
scale, misalignment) and ``none`` (the raw output), all against the band-limited truth ``f_band``.

The pairs are highway-family scenarios with consumer and automotive units; on several of them the
test drive's accelerations leave the training drive's range (``ranges``: a_raw min / max per axis of
both drives and the fraction of test rows outside the training range), which is where a network
without an envelope guard extrapolates its tanh units: on main 8d48ef5 the issue measured LM 0.290
against raw 0.073 on highway seeds 3 -> 4, consumer.

Goals (issue 16): ``lm_over_raw_max`` < 1 (LM never worse than no calibration) and
``lm_over_fir_max`` <= 1.10 (never far worse than its own linear part), maxima over every pair and
axis whose truth is excited (a row that ``calibrate`` flags ``unexcited``, truth RMS below the noise,
is listed but left out of the maxima; ``*_all`` include it). Rows carry ``out_of_envelope_pct`` (% of
the test rows with an input outside the training envelope) where ``calibrate`` reports it.

Prints ONE JSON object with ``--json``: ``lm_over_raw_max``, ``lm_over_fir_max`` (each with
``*_at``: the pair and axis), ``goals``, ``pass`` (both goals and each), ``pairs`` (per pair: its
drives, ``ranges`` and per axis the rows of every trainer with ``rmse``, ``raw_rmse``,
``over_raw``, ``over_fir``, ``out_of_envelope_pct``, ``iterations``, ``stop_reason``), ``config``
and ``wall_s``. Ratios are measured in the same run, on the same test rows.

    python benchmarks/generalize.py --json [--axes xyz] [--pairs highway:consumer:3:4:3,...]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Sequence

import numpy as np
import torch

from accelcal.core.cache import Cache
from accelcal.core.vocab import AXES

from accelcal.calib.api import calibrate
from accelcal.calib.metrics import rmse
from accelcal.evaluate.oracle import blind_estimate
from accelcal.sim.pipeline import generate_drive

GOAL_RAW = 1.0      # lm / raw must stay below
GOAL_FIR = 1.10     # lm / fir must stay at or below
TRAINERS = ("lm", "fir", "linear", "none")

#: (scenario, preset, train seed, test seed, unit seed). The ranges of a_raw_x / a_raw_y of each
#: drive (consumer, dynamic truth; measured on this code) decide which pairs go out of range:
#: highway seed 3 cruises (x -1.4 .. 0.0) while seed 4 brakes and accelerates (-3.6 .. 2.7);
#: highway seed 4 -> 1 brakes harder (-7.2); exit seeds 1, 2 stay in lane (x -0.9 .. -0.1) while
#: 3, 4 change speed (-3.9 .. 1.9); roundabout seed 2 -> 3 (x -1.6 .. 0.7 -> -5.1 .. 1.9);
#: racetrack seed 2 -> 1 corners harder on y (5.7 -> 7.4). two-way 1 -> 2 and highway-fast 1 -> 2
#: repeat the same manoeuvres (in range), merge 2 -> 4 narrows y.
PAIRS = (
    ("highway", "consumer", 3, 4, 3),
    ("highway", "automotive", 4, 1, 5),
    ("exit", "consumer", 1, 3, 7),
    ("roundabout", "automotive", 2, 3, 11),
    ("two-way", "consumer", 1, 2, 13),
    ("highway-fast", "automotive", 1, 2, 17),
    ("merge", "consumer", 2, 4, 19),
    ("racetrack", "automotive", 2, 1, 23),
)


def parse_pairs(text: str) -> tuple:
    """``highway:consumer:3:4:3,exit:consumer:1:3:7`` -> PAIRS-like tuples."""
    out = []
    for item in (s for s in text.split(",") if s.strip()):
        p = item.strip().split(":")
        if len(p) != 5:
            raise SystemExit(f"--pairs: {item!r} is not SCENARIO:PRESET:TRAIN_SEED:TEST_SEED:UNIT_SEED")
        out.append((p[0], p[1], int(p[2]), int(p[3]), int(p[4])))
    return tuple(out)


def ranges(train, test, axes: str) -> dict:
    """Per axis: a_raw min / max of both drives and the % of test rows outside the training range."""
    out = {}
    for ax in axes:
        a, b = np.asarray(train[f"a_raw_{ax}"]), np.asarray(test[f"a_raw_{ax}"])
        lo, hi = float(a.min()), float(a.max())
        out[ax] = {"train": [lo, hi], "test": [float(b.min()), float(b.max())],
                   "test_outside_pct": float(100.0 * np.mean((b < lo) | (b > hi)))}
    return out


def blind_floor(train, test, axis: str) -> float | None:
    """RMSE on the test drive of its raw output corrected with the unit's TRUE parameters but the
    turn-on bias of the TRAINING drive's power cycle: the best any calibration fitted on the training
    drive can do about the bias (it cannot know the next power-up's), against ``f_band``. Where the raw
    output is closer to the truth than this, no calibration from that drive beats raw on the axis
    (a unit whose fixed offset happens to be smaller than its turn-on change). A yardstick for the
    bias, not a floor: it corrects sample by sample, so a fit that averages drift can land a little
    under it (measured: linear 0.0053 against 0.0056 on racetrack, automotive, x); the argument rests
    on the size of the turn-on change itself (highway automotive unit 5, z: 0.0159 m/s^2 against a
    raw RMSE of 0.0074). None without a unit."""
    if f"f_band_{axis}" not in test:
        return None
    est = blind_estimate([train])(test)
    if est is None:
        return None
    return float(rmse(np.asarray(test[f"f_band_{axis}"]), est[:, AXES.index(axis)]))


def axis_rows(train, test, axis: str, *, seed: int | Sequence[int], trainers=TRAINERS, hidden=None) -> list[dict]:
    """The rows of one pair and axis: every trainer on the same test rows, with its ratios to raw and fir.

    ``seed``: one weight seed or several; with several, ``rmse``, ``over_raw`` and ``over_fir`` are
    the means over them and ``*_per_seed`` keep each (a ratio from one seed is an anecdote)."""
    seeds = [int(seed)] if np.isscalar(seed) else [int(s) for s in seed]
    kw = {} if hidden is None else {"hidden": hidden}
    reps = [calibrate([train], test=[test], trainers=tuple(trainers), axes=axis, seed=s, **kw) for s in seeds]
    floor_blind = blind_floor(train, test, axis)
    rows = []
    for name in trainers:
        per = [rep.row(name, axis) for rep in reps]
        firs = [rep.row("fir", axis)["rmse"] if "fir" in trainers else None for rep in reps]
        r = per[0]
        over_raw = [p["rmse"] / p["raw_rmse"] if p["raw_rmse"] else None for p in per]
        over_fir = [p["rmse"] / f if f else None for p, f in zip(per, firs)]
        rows.append({"trainer": name, "axis": axis, "rmse": float(np.mean([p["rmse"] for p in per])),
                     "rmse_per_seed": [p["rmse"] for p in per], "raw_rmse": r["raw_rmse"],
                     "over_raw": _mean(over_raw), "over_raw_per_seed": over_raw,
                     "over_fir": _mean(over_fir), "over_fir_per_seed": over_fir,
                     "blind_floor": floor_blind,
                     "raw_beats_blind_floor": None if floor_blind is None else bool(r["raw_rmse"] < floor_blind),
                     "out_of_envelope_pct": r.get("out_of_envelope_pct"),
                     "train_unexcited": r.get("train_unexcited"),
                     "truth_rms": r.get("truth_rms"), "noise_rms": r.get("noise_rms"),
                     "unexcited": r.get("unexcited"), "iterations": r.get("iterations"),
                     "stop_reason": r.get("stop_reason"), "scored_against": r.get("scored_against"),
                     "seeds": seeds})
    return rows


def _mean(values) -> float | None:
    vals = [v for v in values if v is not None]
    return float(np.mean(vals)) if vals else None


def headline(pairs: list[dict], key: str, trainer: str = "lm", where=None) -> tuple[dict | None, dict | None]:
    """(max over excited rows, max over all rows) of ``key`` for ``trainer``, each with where;
    ``where(row)`` narrows the rows considered."""
    found = [(r[key], p["name"], r["axis"], bool(r.get("unexcited")))
             for p in pairs for r in p["rows"] if r["trainer"] == trainer and r[key] is not None
             and (where is None or where(r))]

    def top(items):
        if not items:
            return None
        v, name, ax, unex = max(items)
        return {"value": v, "pair": name, "axis": ax, "unexcited": unex}
    return top([f for f in found if not f[3]]), top(found)


def run(pairs=PAIRS, *, axes: str = "xyz", duration: float | None = None, seed=(0, 1, 2), cache=None,
        progress=None) -> dict:
    """Every pair's rows and the headline (the ``--json`` object)."""
    cache = cache if cache is not None else Cache()
    t0 = time.perf_counter()
    out_pairs = []
    for scenario, preset, s_train, s_test, unit in pairs:
        if s_train == s_test:
            raise ValueError(f"{scenario}: the test drive needs another seed than the training drive")
        kw = dict(sensor=preset, truth="dynamic", duration=duration, unit_seed=unit, cache=cache)
        tr = generate_drive(scenario, seed=s_train, **kw)
        te = generate_drive(scenario, seed=s_test, **kw)
        rows = [r for ax in axes for r in axis_rows(tr, te, ax, seed=seed)]
        rg = ranges(tr, te, axes)
        name = f"{scenario}/{preset} {s_train}->{s_test} (unit {unit})"
        out_pairs.append({"name": name, "scenario": scenario, "preset": preset, "train_seed": s_train,
                          "test_seed": s_test, "unit_seed": unit, "n_train": tr.n, "n_test": te.n,
                          "ranges": rg, "out_of_range_axes": [a for a in axes if rg[a]["test_outside_pct"] > 1.0],
                          "rows": rows})
        if progress:
            lm = {r["axis"]: r for r in rows if r["trainer"] == "lm"}
            progress(f"{name}: " + ", ".join(f"{a} lm/raw {lm[a]['over_raw']:.2f} lm/fir {lm[a]['over_fir']:.2f}"
                                             for a in axes) + f" ({time.perf_counter() - t0:.0f} s)")
    raw, raw_all = headline(out_pairs, "over_raw")
    fir, fir_all = headline(out_pairs, "over_fir")
    attainable, _ = headline(out_pairs, "over_raw", where=lambda r: not r.get("raw_beats_blind_floor"))
    any_raw = _any_seed(out_pairs, "over_raw_per_seed")
    any_fir = _any_seed(out_pairs, "over_fir_per_seed")
    ok_raw = raw is not None and raw["value"] < GOAL_RAW
    ok_fir = fir is not None and fir["value"] <= GOAL_FIR
    beaten = [f"{p['name']} {r['axis']}" for p in out_pairs for r in p["rows"]
              if r["trainer"] == "lm" and r.get("raw_beats_blind_floor")]
    return {"lm_over_raw_max": None if raw is None else raw["value"], "lm_over_raw_at": raw,
            "lm_over_fir_max": None if fir is None else fir["value"], "lm_over_fir_at": fir,
            "lm_over_raw_max_all": None if raw_all is None else raw_all["value"],
            "lm_over_fir_max_all": None if fir_all is None else fir_all["value"],
            "lm_over_raw_max_any_seed": any_raw, "lm_over_fir_max_any_seed": any_fir,
            "lm_over_raw_max_attainable": None if attainable is None else attainable["value"],
            "lm_over_raw_attainable_at": attainable,
            "raw_beats_blind_floor": beaten,
            "goals": {"lm_over_raw_max": f"< {GOAL_RAW}", "lm_over_fir_max": f"<= {GOAL_FIR}",
                      "note": "maxima over pairs and excited axes of the mean over the weight seeds; "
                              "*_any_seed: the worst single seed; *_attainable: leaving out the rows where "
                              "the raw output beats blind_floor (no calibration from that power cycle can)"},
            "pass": {"lm_over_raw": ok_raw, "lm_over_fir": ok_fir, "both": ok_raw and ok_fir,
                     "lm_over_raw_attainable": attainable is not None and attainable["value"] < GOAL_RAW},
            "pairs_out_of_range": sum(1 for p in out_pairs if p["out_of_range_axes"]),
            "config": {"axes": axes, "truth": "dynamic", "duration_s": duration, "seeds": list(np.atleast_1d(seed).tolist()),
                       "features": "paper (calibrate's default)", "hidden": "calibrate's default",
                       "trainers": list(TRAINERS), "reference": "truth", "timing": "band",
                       "pairs": [list(p) for p in pairs]},
            "pairs": out_pairs, "wall_s": time.perf_counter() - t0}


def _any_seed(pairs: list[dict], key: str) -> dict | None:
    """The worst single-seed ratio of LM over excited rows, with where."""
    found = [(v, p["name"], r["axis"], r["seeds"][i]) for p in pairs for r in p["rows"]
             if r["trainer"] == "lm" and not r.get("unexcited") for i, v in enumerate(r[key]) if v is not None]
    if not found:
        return None
    v, name, ax, seed = max(found)
    return {"value": v, "pair": name, "axis": ax, "seed": seed}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--axes", default="xyz", help="axes to calibrate, one network each (default xyz)")
    ap.add_argument("--pairs", default=None, help="SCENARIO:PRESET:TRAIN_SEED:TEST_SEED:UNIT_SEED,... "
                                                   "(default: the 8 built-in pairs)")
    ap.add_argument("--duration", type=float, default=None, help="seconds per drive (default: the scenario's)")
    ap.add_argument("--seeds", default="0,1,2", help="calibrate's seeds (initial weights, n(k)), comma list; "
                                                     "ratios are their means (default 0,1,2)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    out = run(parse_pairs(a.pairs) if a.pairs else PAIRS, axes="".join(x for x in a.axes if x in AXES),
              duration=a.duration, seed=[int(x) for x in a.seeds.split(",") if x.strip()], progress=lambda s: print(s, file=sys.stderr, flush=True))
    if a.json:
        print(json.dumps(out, allow_nan=False))
    else:
        print(json.dumps({k: v for k, v in out.items() if k != "pairs"}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
