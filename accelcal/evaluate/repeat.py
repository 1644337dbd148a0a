"""One calibration, repeated: per-repeat reports, their spread per trainer and axis, and win rates.

``calibrate --repeat N`` (or ``--seeds 0,3,7``) and the demo report every figure through
:func:`aggregate`; a notebook calls :func:`repeat_calibrate` the way it calls
:func:`accelcal.calib.api.calibrate`::

    rep = repeat_calibrate([train], test=[test], seeds=[0, 1, 2], trainers="lm,fir,linear")
    rep.rows       # per trainer and axis: rmse_mean, rmse_std, rmse_ci95, n, and the means of the others
    rep.wins       # {"lm_vs_fir": {"wins", "ties", "losses", "n", "rate", "per_axis": {...}}, ...}
    rep.reports    # the CalibrationReport of each repeat
    print(rep.table())

:func:`repeat_calibrate` varies the ``seed`` of ``calibrate`` (the shared initial weights and the
white-noise input of the ``paper`` features) on the same drives, which measures how much a result
owes to the initialization; the demo repeats the whole train/test on independent drives as well
(:mod:`accelcal.evaluate.demo`). Spreads are :func:`accelcal.evaluate.stats.summarize` (mean, sample
standard deviation, Student-t 95 % half-width), pairwise claims :func:`accelcal.evaluate.stats.win_rate`
over (repeat, axis) pairs. An axis whose test truth varies less than the noise (``unexcited``
in a row) is left out of the win rates: a calibrator that predicts a constant there "wins" on
nothing.
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Sequence

from accelcal.calib.api import calibrate
from accelcal.calib.report import CalibrationReport, floor_ratio, protocol_ratio
from accelcal.core.errors import BadInput
from accelcal.evaluate.seeds import check_seeds, seeds_for  # noqa: F401 (seeds_for: the API's, here too)
from accelcal.evaluate.stats import fmt, summarize, win_rate

#: Numeric row keys averaged over repeats (those a row lacks are skipped; rmse gets the full spread).
MEAN_KEYS = ("rmse", "raw_rmse", "reduction_pct", "floor_static", "floor_filtered", "floor_blind", "max_error",
             "iterations", "seconds", "truth_rms", "noise_rms", "out_of_envelope_pct", "sigma_mean", "coverage_2sigma")


@dataclass
class RepeatReport:
    """The repeats of one calibration and their summary."""

    rows: list[dict]                 # per trainer and axis, over the repeats
    repeats: list[dict]              # per repeat: its labels (seed, drives, ...) and its rows ("results")
    wins: dict                       # "<reference>_vs_<other>": win_rate(...) + "per_axis"
    reports: list[CalibrationReport] = field(default_factory=list)
    reference_trainer: str | None = None

    def to_dict(self) -> dict:
        """``{"results": rows, "repeats": [...], "wins": {...}}`` (``calibrate --json`` with --repeat)."""
        return {"results": self.rows, "repeats": self.repeats, "wins": self.wins,
                "n_repeats": len(self.repeats)}

    def table(self) -> str:
        return repeat_table(self.rows, self.wins,
                            [r.get("label") or f"seed {r.get('seed')}" for r in self.repeats])


def aggregate(reports: Sequence[CalibrationReport], labels: Sequence[dict] | None = None,
              reference_trainer: str = "lm") -> RepeatReport:
    """Summarize repeats of the same calibration (same trainers and axes).

    ``labels``: one dict per repeat (e.g. ``{"seed": 3, "train": [...], "test": [...]}``) stored with
    its rows. Each summary row keeps the keys every repeat's row agrees on (``trainer``, ``axis``,
    ``scored_against``, ...); ``rmse_mean``,
    ``rmse_std``, ``rmse_ci95``, ``rmse_min``, ``rmse_max``, ``n``; the mean over repeats of every key
    of :data:`MEAN_KEYS` the rows have (under its own name, so a reader of ``rmse`` gets the mean; with
    one repeat, the value itself); ``rmse_over_ff`` (summary of rmse / floor_filtered); ``rmse_over_fp``
    (of rmse / the protocol's floor, :func:`accelcal.calib.report.protocol_ratio`); ``stop_reason``
    (the most common) and ``stop_reasons`` (counts); ``unexcited`` (the axis is unexcited in every
    repeat) and ``unexcited_n`` (in how many). ``wins``: ``reference_trainer`` (when present, else the
    first trainer) against every other trainer over (repeat, excited axis) pairs.
    """
    if not reports:
        raise BadInput("no repeat to aggregate", field="--repeat")
    labels = list(labels) if labels is not None else [{"seed": r.info.get("seed")} for r in reports]
    if len(labels) != len(reports):
        raise ValueError(f"{len(labels)} labels for {len(reports)} reports")
    per = [[dict(row) for row in r.rows] for r in reports]
    keys = [(r["trainer"], r["axis"]) for r in per[0]]
    for p in per[1:]:
        if [(r["trainer"], r["axis"]) for r in p] != keys:
            raise ValueError("repeats differ in their trainers or axes")
    rows = [_summary_row([p[i] for p in per]) for i in range(len(keys))]
    trainers = list(dict.fromkeys(t for t, _ in keys))
    ref = reference_trainer if reference_trainer in trainers else trainers[0]
    wins = {f"{ref}_vs_{t}": _wins(per, ref, t) for t in trainers if t != ref}
    repeats = [{**lab, "results": p} for lab, p in zip(labels, per)]
    return RepeatReport(rows, repeats, wins, list(reports), ref)


def _summary_row(rows: Sequence[dict]) -> dict:
    first = rows[0]
    # what every repeat agrees on (trainer, axis, scored_against, noise_source, ...) is kept as it is
    out = {k: v for k, v in first.items() if all(r.get(k) == v for r in rows[1:])}
    s = summarize([r.get("rmse") for r in rows])
    out.update(rmse_mean=s["mean"], rmse_std=s["std"], rmse_ci95=s["ci95"], rmse_min=s["min"], rmse_max=s["max"],
               n=s["n"])
    for k in MEAN_KEYS:
        if k in first:
            # one repeat: the value itself (an int stays an int); more: the mean of the finite ones
            out[k] = first[k] if len(rows) == 1 else summarize([r.get(k) for r in rows])["mean"]
    out["raw_rmse_ci95"] = summarize([r.get("raw_rmse") for r in rows])["ci95"]
    out["rmse_over_ff"] = summarize([floor_ratio(r) for r in rows])
    out["rmse_over_fp"] = summarize([protocol_ratio(r) for r in rows])
    stops = Counter(r.get("stop_reason") for r in rows)
    out["stop_reason"] = stops.most_common(1)[0][0]
    out["stop_reasons"] = {str(k): v for k, v in stops.items()}
    # in how many repeats the network was replaced by its linear part (calib/linear_part.py)
    out["linear_part_n"] = sum(r.get("model_kept") == "linear part" for r in rows)
    flags = [r.get("unexcited") for r in rows]
    out["unexcited_n"] = sum(bool(f) for f in flags)
    out["unexcited"] = None if all(f is None for f in flags) else all(bool(f) for f in flags)
    return out


def _wins(per: Sequence[Sequence[dict]], a: str, b: str) -> dict:
    """``a`` vs ``b`` over every (repeat, axis) pair whose axis is not unexcited; also per axis."""
    pairs: dict[str, tuple[list, list]] = {}
    left_out = 0
    for rows in per:
        by = {(r["trainer"], r["axis"]): r for r in rows}
        for (t, ax), ra in by.items():
            if t != a or (b, ax) not in by:
                continue
            if ra.get("unexcited"):
                left_out += 1
                continue
            xa, xb = pairs.setdefault(ax, ([], []))
            xa.append(ra.get("rmse"))
            xb.append(by[(b, ax)].get("rmse"))
    every_a = [v for xa, _ in pairs.values() for v in xa]
    every_b = [v for _, xb in pairs.values() for v in xb]
    out = win_rate(every_a, every_b)
    out["unexcited_left_out"] = left_out
    out["per_axis"] = {ax: win_rate(xa, xb) for ax, (xa, xb) in pairs.items()}
    return out


def repeat_table(rows: Sequence[dict], wins: dict, labels: Sequence | None = None) -> str:
    """Mean +/- 95 % CI per trainer and axis, the raw RMSE and floors beside, unexcited flags, win rates."""
    n = max((r["n"] for r in rows), default=0)
    lines = [f"repeats: {n}" + (f" ({', '.join(str(x) for x in labels)})" if labels else "")
             + f"   scored against: {rows[0].get('scored_against') if rows else '-'}   "
             "(m/s^2; mean +/- 95 % CI over the repeats)"]
    head = (f"{'trainer':<8} {'axis':<4} {'rmse':>19} {'raw':>19} {'floor_st':>9} {'rmse/fp':>15} {'rmse/ff':>15} "
            f"{'truth_rms':>9} {'cov2s':>6} {'ooe%':>6} {'iters':>7}  stop")
    lines.append(head)
    lines.insert(1, "cov2s: fraction of the test truth inside the prediction +/- 2 sigma; ooe%: test rows outside "
                    "the training envelope (means over the repeats)")
    lines.insert(2, "rmse/fp: over the protocol's floor (floor_blind offline: what earlier power-ups allow; "
                    "floor_static with an online estimate); rmse/ff: over floor_filtered")

    def g(v, w):   # '-' where a row has no such number (None, NaN: no band, no coverage; issue 37)
        return f"{'-':>{w}}" if v is None or not math.isfinite(v) else f"{v:>{w}.3g}"

    for r in rows:
        flag = "  UNEXCITED" if r.get("unexcited") else (f"  unexcited in {r['unexcited_n']}/{r['n']}"
                                                         if r.get("unexcited_n") else "")
        lines.append(f"{r['trainer']:<8} {r['axis']:<4} {fmt(_spread(r, 'rmse')):>19} "
                     f"{fmt({'mean': r.get('raw_rmse'), 'ci95': r.get('raw_rmse_ci95')}):>19} {g(r.get('floor_static'), 9)} "
                     f"{fmt(r.get('rmse_over_fp') or {}, 2):>15} {fmt(r['rmse_over_ff'], 2):>15} {g(r.get('truth_rms'), 9)} {g(r.get('coverage_2sigma'), 6)} "
                     f"{g(r.get('out_of_envelope_pct'), 6)} "
                     f"{g(r.get('iterations'), 7)}  {r.get('stop_reason') or ''}{flag}")
    if any(r.get("unexcited") or r.get("unexcited_n") for r in rows):
        lines.append("UNEXCITED: the test truth's RMS about its mean is below the noise (floor_st) on that "
                     "axis; left out of the win rates")
    for name, w in wins.items():
        if w["n"]:
            per = ", ".join(f"{ax} {v['wins']}/{v['n']}" for ax, v in w["per_axis"].items())
            lines.append(f"win rate {name.replace('_vs_', ' vs ')}: {w['rate']:.2f} ({w['wins']} wins, "
                         f"{w['ties']} ties, {w['losses']} losses over {w['n']} repeat-axis pairs; {per})")
        else:
            lines.append(f"win rate {name.replace('_vs_', ' vs ')}: - (no excited pair)")
    return "\n".join(lines)


def _spread(row: dict, key: str) -> dict:
    return {"mean": row.get(f"{key}_mean"), "ci95": row.get(f"{key}_ci95")}


def repeat_calibrate(train: Sequence, *, test: Sequence | None = None, seeds: Sequence[int] = (0, 1, 2),
                     **calibrate_kwargs) -> RepeatReport:
    """``calibrate(train, test=test, seed=s, **calibrate_kwargs)`` for every ``s`` in ``seeds``,
    aggregated (:func:`aggregate`). The drives stay the same; the seed moves the initial weights
    (and the ``paper`` features' noise input)."""
    seeds = check_seeds(seeds)
    if "seed" in calibrate_kwargs:
        raise TypeError("give the seeds as seeds=[...], not seed=")
    reports = [calibrate(train, test=test, seed=s, **calibrate_kwargs) for s in seeds]
    return aggregate(reports, [{"seed": s} for s in seeds])
