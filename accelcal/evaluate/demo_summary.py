"""What the demo prints by default (issue 37): per protocol one short table -- trainer by axis, the
test RMSE over the protocol's floor and the +/- 2 sigma coverage -- and the verdict lines that say
what the table shows. The full tables (:func:`accelcal.evaluate.repeat.repeat_table`) are behind
``demo --verbose``; every number of either is in ``results.json``.

The verdict's claims are tests over the repeats, not readings of a mean:

* "LM beats X" / "X beats LM": a two-sided sign test over the (repeat, excited axis) pairs of
  :func:`accelcal.evaluate.repeat.aggregate`'s win rates, ties (the same weights) left out, at the
  5 % level (Dixon & Mood, "The statistical sign test", JASA 41, 1946; exact binomial p). With 15
  pairs and no ties it takes 12 of 15 to claim anything; fewer: "no difference shown".
* the online protocol's effect: per trainer and axis the mean over the repeats of online RMSE /
  offline RMSE (the same models, the same rows, :func:`accelcal.calib.online.rescore`).
* a band that under-covers: a mean +/- 2 sigma coverage below :data:`UNDER_COVER` (a Gaussian band
  covers 0.954).
"""
from __future__ import annotations

import math
from typing import Sequence

from accelcal.evaluate.stats import fmt, summarize

#: a sign test's level for the verdict's "beats"
ALPHA = 0.05
#: below this mean coverage the verdict calls a +/- 2 sigma band too narrow (a Gaussian's is 0.954)
UNDER_COVER = 0.90


def sign_test_p(wins: int, losses: int) -> float:
    """Exact two-sided sign-test p of ``wins`` against ``losses`` (ties left out): the binomial
    probability, under p = 1/2, of a split at least this uneven."""
    n = wins + losses
    if n == 0:
        return 1.0
    k = min(wins, losses)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2.0 ** n
    return min(1.0, 2.0 * tail)


def _cov(v, w: int = 5) -> str:
    return f"{'-':>{w}}" if v is None or not math.isfinite(v) else f"{v:>{w}.2f}"


def short_table(rows: Sequence[dict], axes: Sequence[str]) -> list[str]:
    """Trainer by axis: rmse / the protocol's floor (mean +/- 95 % CI over the repeats,
    :func:`accelcal.calib.report.protocol_ratio`) and the mean coverage ('-': the row has no band);
    ``!`` after the ratio of an axis whose test truth moved less than the noise in every repeat; the
    stop reasons over the repeats and the mean epochs."""
    by = {(r["trainer"], r["axis"]): r for r in rows}
    trainers = list(dict.fromkeys(r["trainer"] for r in rows))
    head = (f"{'trainer':<8} " + " ".join(f"{'rmse/fp ' + a:>15}" for a in axes) + "  "
            + " ".join(f"{'cov ' + a:>5}" for a in axes) + "  stop")
    lines = [head]
    for t in trainers:
        cells, covs = [], []
        for a in axes:
            r = by.get((t, a)) or {}
            cell = fmt(r.get("rmse_over_fp") or {}, 2) + ("!" if r.get("unexcited") else "")
            cells.append(f"{cell:>15}")
            covs.append(_cov(r.get("coverage_2sigma")))
        first = by.get((t, axes[0])) or {}
        lines.append(f"{t:<8} " + " ".join(cells) + "  " + " ".join(covs) + f"  {_stop(first)}")
    return lines


def _stop(row: dict) -> str:
    """The stop reasons over the repeats, most common first (``max_fail 4, epochs 1``), and the mean
    epochs; closed forms say what they are."""
    reasons = row.get("stop_reasons") or {}
    if set(reasons) <= {"closed_form", "identity"}:
        return next(iter(reasons), "")
    it = row.get("iterations")
    text = ", ".join(f"{k} {v}x" for k, v in sorted(reasons.items(), key=lambda kv: -kv[1]))
    text = f"{text}, mean {it:.3g} epoch{'' if it == 1 else 's'}" if it is not None else text
    # a network replaced by its linear part (calib/linear_part.py) is fir's closed form: a tie with fir by design
    kept = row.get("linear_part_n")
    return f"{text}; linear part {kept}/{row.get('n')}" if kept else text


def _range(vals) -> str:
    vals = [v for v in vals if v is not None and math.isfinite(v)]
    if not vals:
        return "-"
    lo, hi = min(vals), max(vals)
    return f"{lo:.2f}" if f"{lo:.2f}" == f"{hi:.2f}" else f"{lo:.2f}-{hi:.2f}"


def _calibrators(rows: Sequence[dict]) -> list[dict]:
    """The rows of trainers that calibrate (not ``none``) on excited axes."""
    return [r for r in rows if r["trainer"] != "none" and not r.get("unexcited")]


def pair_ratio(repeats: Sequence[dict], a: str, b: str) -> float | None:
    """Mean over the excited (repeat, axis) pairs of RMSE(a) / RMSE(b): how much a claim is worth."""
    vals = []
    for rep in repeats:
        by = {(r["trainer"], r["axis"]): r for r in rep["results"]}
        for (t, ax), r in by.items():
            o = by.get((b, ax))
            if t == a and o is not None and not r.get("unexcited") and o.get("rmse"):
                vals.append(r["rmse"] / o["rmse"])
    return summarize(vals)["mean"]


def pairwise(wins: dict, repeats: Sequence[dict], capped: Sequence[str] = ()) -> tuple[str, dict]:
    """One line of LM against every other trainer (wins/ties/losses over the excited repeat-axis
    pairs) and its sign-test verdict, each claim with its size (mean RMSE ratio, :func:`pair_ratio`);
    ``capped``: trainers the demo's epoch cap stopped in some repeat, marked ``*`` (the budget line
    says more). The claims: ``{other: {"claim": "beats" | "loses" | "no difference", "p", "ratio",
    "wins", "ties", "losses", "n"} | None}`` (None: no excited pair)."""
    parts, claims, beat, lost = [], {}, [], []
    ref = None
    for name, w in wins.items():
        ref, other = name.split("_vs_", 1)
        mark = other + ("*" if other in capped else "")
        if not w["n"]:
            claims[other] = None
            parts.append(f"{mark} -")
            continue
        p = sign_test_p(w["wins"], w["losses"])
        claim = ("beats" if w["wins"] > w["losses"] else "loses") if p < ALPHA else "no difference"
        ratio = pair_ratio(repeats, ref, other)
        claims[other] = {"claim": claim, "p": p, "ratio": ratio, "wins": w["wins"], "ties": w["ties"],
                         "losses": w["losses"], "n": w["n"]}
        size = "" if ratio is None else f" ({ratio:.3g} x)"
        (beat if claim == "beats" else lost if claim == "loses" else []).append(mark + size)
        parts.append(f"{mark} {w['wins']}/{w['ties']}/{w['losses']}")
    if ref is None:
        return "", claims
    said = "; ".join(x for x in ((f"beats {', '.join(beat)}" if beat else ""),
                                  (f"loses to {', '.join(lost)}" if lost else "")) if x) or "no difference"
    return f"{ref} vs {', '.join(parts)}: {said}", claims


def offline_verdict(rows: Sequence[dict], wins: dict, repeats: Sequence[dict],
                    capped: Sequence[str] = ()) -> tuple[list[str], dict]:
    """The offline protocol's verdict lines and claims: how far every calibrator is from what a static
    map of earlier power-ups allows (``floor_blind``: rmse/fp 1), raw beside it, and LM against each."""
    cal = _calibrators(rows)
    raw = [r for r in rows if r["trainer"] == "none" and not r.get("unexcited")]
    ratio = [(r.get("rmse_over_fp") or {}).get("mean") for r in cal]
    line, claims = pairwise(wins, repeats, capped)
    raw_at = _range([(r.get("rmse_over_fp") or {}).get("mean") for r in raw])
    lines = [f"verdict: every calibrator at {_range(ratio)} x floor_bl (what a static map of earlier power-ups "
             "allows)" + (f", raw at {raw_at} x" if raw_at != "-" else ""), line]
    return [x for x in lines if x], {"rmse_over_fp_range": _span(ratio), "lm_vs": claims}


def online_verdict(online: dict, offline: dict, method: str, standstill_rows: Sequence,
                   capped: Sequence[str] = ()) -> tuple[list[str], dict]:
    """The online protocol's verdict (``online``, ``offline``: :meth:`accelcal.evaluate.repeat.RepeatReport.to_dict`
    of the same models under each protocol): what the estimate bought (per calibrator and axis the mean
    over the repeats of online / offline RMSE, shown per axis as its range over the calibrators), the
    floor it reaches toward (``floor_static``), the bands that under-cover, and LM against each."""
    ratios: dict[tuple, list[float]] = {}
    changed = 0.0
    for on_rep, off_rep in zip(online["repeats"], offline["repeats"]):
        off = {(r["trainer"], r["axis"]): r["rmse"] for r in off_rep["results"]}
        for r in on_rep["results"]:
            key = (r["trainer"], r["axis"])
            if key in off:
                changed = max(changed, abs(r["rmse"] - off[key]))
                if off[key]:
                    ratios.setdefault(key, []).append(r["rmse"] / off[key])
    rows = online["results"]
    cal = _calibrators(rows)
    per_axis: dict[str, list[float]] = {}
    for r in cal:
        v = ratios.get((r["trainer"], r["axis"]))
        if v:
            per_axis.setdefault(r["axis"], []).append(summarize(v)["mean"])
    ratio_fp = [(r.get("rmse_over_fp") or {}).get("mean") for r in cal]
    seen = ", ".join("-" if n is None else str(n) for n in standstill_rows)
    bought = ", ".join(f"{a} {_range(v)}" for a, v in per_axis.items())
    narrow: dict[str, list] = {}
    for r in cal:
        c = r.get("coverage_2sigma")
        if c is not None and math.isfinite(c) and c < UNDER_COVER:
            narrow.setdefault(r["axis"], []).append((r["trainer"], c))
    every = {r["trainer"] for r in cal}
    thin = "; ".join(f"{a} {_range([c for _, c in v])}"
                     + ("" if {t for t, _ in v} == every else f" ({', '.join(t for t, _ in v)})")
                     for a, v in narrow.items())
    lines = [f"verdict: {method} rows per repeat {seen}; online / offline RMSE {bought}",
             f"every calibrator at {_range(ratio_fp)} x floor_st (the new power-up's offset known)"
             + (f"; +/- 2 sigma covers < {UNDER_COVER:.2f} on {thin}" if narrow else "")]
    line, claims = pairwise(online["wins"], online["repeats"], capped)
    if line:
        lines.append(line)
    return lines, {"online_over_offline": {a: _span(v) for a, v in per_axis.items()},
                   "rmse_over_fp_range": _span(ratio_fp), "largest_rmse_change": changed,
                   "under_covered": {a: dict(v) for a, v in narrow.items()}, "lm_vs": claims}


def _span(vals) -> dict | None:
    vals = [v for v in vals if v is not None and math.isfinite(v)]
    return {"min": min(vals), "max": max(vals)} if vals else None


def budget_line(budget: dict | None) -> str | None:
    """The first-order trainers' budget, and what it did: in how many repeats the cap stopped each,
    and in how many of those it was still improving (its best validation epoch the last), so a reader
    knows whether their rows are what they reach or what the cap allowed."""
    if not budget or not budget.get("trainers"):
        return None
    parts = [f"{name} in {b['capped']}/{b['n']} repeats ({b['improving']} still improving)"
             for name, b in budget["trainers"].items()]
    cap = "their own epoch caps" if budget["epochs"] is None else f"<= {budget['epochs']} epochs"
    return f"*budget: {', '.join(budget['trainers'])} {cap} (--first-order-epochs); the cap stopped " + ", ".join(parts)


def capped_trainers(budget: dict | None) -> list[str]:
    """The trainers the epoch cap stopped in at least one repeat."""
    return [t for t, b in ((budget or {}).get("trainers") or {}).items() if b["capped"]]


def summarize_demo(result: dict, budget: dict | None) -> dict:
    """The demo's short form, from its result (``finish_demo``'s object before this key):
    ``{"protocols": [{"name", "title", "test_scenario", "table", "verdict": [lines], "claims"}, ...],
    "budget": budget, "budget_line"}``. One entry per protocol, each scored on its own test drive:
    offline and the online estimator on the test drive that stops (a later issue adds a GNSS-aided
    protocol on a drive that never stops: one more entry here, with its own ``test_scenario``)."""
    axes = list(result["axes"])
    capped = capped_trainers(budget)
    offline = {"results": result["results"], "repeats": result["repeats"], "wins": result["wins"]}
    lines, claims = offline_verdict(result["results"], result["wins"], result["repeats"], capped)
    protocols = [{"name": "offline", "title": "offline: the static map of the training power-ups alone",
                  "test_scenario": result["test_scenario"], "table": "\n".join(short_table(result["results"], axes)),
                  "verdict": lines, "claims": claims}]
    on = result.get("online")
    if on:
        rest = [d.get("standstill_rows") for d in on.get("estimator") or []]
        lines, claims = online_verdict(on, offline, on["method"], rest, capped)
        protocols.append({"name": on["method"],
                          "title": f"online ({on['method']}): the same models, each test output less a causal "
                                   "estimate of the new power-up's offset",
                          "test_scenario": result["test_scenario"], "standstill_rows": rest,
                          "table": "\n".join(short_table(on["results"], axes)), "verdict": lines, "claims": claims})
    return {"protocols": protocols, "budget": budget, "budget_line": budget_line(budget)}
