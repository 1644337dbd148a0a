"""The ladder's statistics: one p-value per rung for "LM beats fir", Holm's correction over the
rungs, the corrected crossover, and whether LM's advantage climbs with the rung.

**Per rung** the data are paired: seed ``s`` is one unit whose training and test drives both
calibrators see, so its ``r_s = LM/fir`` (the mean over the excited axes of the test RMSE ratio) is
one paired comparison. :func:`paired_p_less` tests H0 "median log r >= 0" against "LM/fir < 1" with
the one-sided Student t on ``log r_s`` (``log LM - log fir``: a paired difference; log because the
ratio is multiplicative, 2x better and 2x worse equally far from the tie, as the plot's axis). Why
the t and not a rank test: (1) each r_s is a ratio of RMSEs over thousands of samples, so ``log r``
is close to normal (delta method), which is what the t asks; (2) the exact p of a sign or
Wilcoxon signed-rank test cannot go below ``2^-n``: with Holm over 7 rungs (first threshold
0.05/7) a ladder of fewer than 8 seeds could never cross, whatever its data; (3) the ladder's CIs
are Student t already (:func:`accelcal.evaluate.stats.summarize`). The Wilcoxon signed-rank p on the
same ``log r`` is reported beside it (``p_wilcoxon``) as the distribution-free check.

**Holm** (:func:`holm`; Holm 1979, "A simple sequentially rejective multiple test procedure",
Scand. J. Statist. 6:65-70): with m tested rungs, sort the p-values, compare the i-th smallest with
alpha / (m - i + 1), reject until the first that fails; the family-wise error rate is <= alpha for
any dependence between the rungs (they share their seeds, so they are dependent). The family is one
preset's rungs: each preset's crossover is its own claim.

**Crossover** (:func:`corrected_crossover`): the smallest rung such that it and every rung above it
are Holm-rejected, i.e. the foot of the unbroken run of significant rungs that reaches the top of
the ladder. A rejected rung below a rung that is not (LM's advantage does not hold as the term
grows) is listed in ``rejected`` but is no crossover; when the top rung is not rejected there is none.

**Trend** (:func:`trend`): Kendall's tau of the rung level against the rung's mean ``log r``
(two-sided; Kendall 1938), and the order violations against the CIs: a pair of rungs i < j is a
significant step down when rung j's 95 % CI of the mean ``log r`` lies wholly below rung i's CI, a
step up when wholly above (two 95 % CIs that do not overlap: a difference at well under the 5 %
level, conservative over the many pairs). Verdict: steps both ways, "non-monotone"; else steps
down or a negative tau with p < alpha, "decreasing" (LM's advantage grows with the term); steps up
or a positive significant tau, "increasing"; else "no trend".
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from scipy import stats as st

ALPHA = 0.05
VERDICTS = ("decreasing", "increasing", "no trend", "non-monotone")


def paired_p_less(ratios: Sequence[float]) -> dict:
    """One-sided paired p-values for "LM/fir < 1" from per-seed ratios (module docstring).

    ``{"n", "log_mean", "log_ci95", "p", "p_wilcoxon"}``: ``p`` the one-sided Student t on the
    log ratios, ``p_wilcoxon`` the one-sided Wilcoxon signed-rank on the same (scipy's exact
    distribution when it applies), ``log_ci95`` the t interval of the mean log ratio. With fewer
    than two finite positive ratios every figure is None (no test)."""
    r = np.asarray([v for v in ratios if v is not None and math.isfinite(v) and v > 0], dtype=float)
    out = {"n": int(len(r)), "log_mean": None, "log_ci95": None, "p": None, "p_wilcoxon": None}
    if len(r) < 2:
        return out
    d = np.log(r)
    mean, sd = float(d.mean()), float(d.std(ddof=1))
    out["log_mean"] = mean
    half = float(st.t.ppf(0.975, len(d) - 1) * sd / math.sqrt(len(d)))
    out["log_ci95"] = [mean - half, mean + half]
    if sd == 0.0:
        # every seed the same ratio: no spread to test against; a tie is no evidence, a constant
        # gain on every seed is as strong as it gets
        out["p"] = 0.0 if mean < 0 else 1.0
    else:
        out["p"] = float(st.ttest_1samp(d, 0.0, alternative="less").pvalue)
    nz = d[d != 0.0]
    out["p_wilcoxon"] = 1.0 if len(nz) == 0 else float(st.wilcoxon(nz, alternative="less").pvalue)
    return out


def holm(pvalues: Sequence[float | None], alpha: float = ALPHA) -> dict:
    """Holm's step-down over the p-values (module docstring); a None (a rung with no test) is not
    one of the m hypotheses and is never rejected.

    ``{"alpha", "m", "reject": [bool], "p_adjusted": [float | None], "thresholds": [float | None]}``
    in the input's order: ``thresholds`` is the alpha / (m - i + 1) each p was compared with by its
    rank i (ties keep the input's order), ``p_adjusted`` Holm's adjusted p, max over j <= i of
    min(1, (m - j + 1) p_(j)), so ``reject`` is ``p_adjusted <= alpha``."""
    idx = [i for i, p in enumerate(pvalues) if p is not None]
    m = len(idx)
    order = sorted(idx, key=lambda i: pvalues[i])          # stable: ties keep the input's order
    reject = [False] * len(pvalues)
    thresholds: list[float | None] = [None] * len(pvalues)
    adjusted: list[float | None] = [None] * len(pvalues)
    running, stopped = 0.0, False
    for rank, i in enumerate(order, start=1):
        thresholds[i] = alpha / (m - rank + 1)
        running = max(running, min(1.0, (m - rank + 1) * pvalues[i]))
        adjusted[i] = running
        if not stopped and pvalues[i] <= thresholds[i]:
            reject[i] = True
        else:
            stopped = True          # the first failure stops it: every larger p is retained
    return {"alpha": alpha, "m": m, "reject": reject, "p_adjusted": adjusted, "thresholds": thresholds}


def corrected_crossover(reject: Sequence[bool]) -> int | None:
    """Index of the corrected crossover: the foot of the run of rejected rungs that reaches the
    top rung (module docstring); None when the top rung is not rejected."""
    k = None
    for i in range(len(reject) - 1, -1, -1):
        if not reject[i]:
            break
        k = i
    return k


def trend(levels: Sequence[float], log_ratios: Sequence[Sequence[float]], alpha: float = ALPHA) -> dict:
    """Whether LM/fir moves with the rung (module docstring): ``levels`` the rungs, ``log_ratios``
    each rung's per-seed ``log(LM/fir)``. A rung with fewer than two values takes no part.

    ``{"verdict", "kendall_tau", "p", "steps_down", "steps_up", "rungs"}``: ``steps_*`` the pairs
    ``[rung_i, rung_j]`` (i < j) whose CIs do not overlap, ``p`` Kendall's two-sided p (None with
    fewer than three rungs, or a constant mean)."""
    pts = []
    for v, d in zip(levels, log_ratios):
        d = np.asarray([x for x in d if x is not None and math.isfinite(x)], dtype=float)
        if len(d) < 2:
            continue
        half = float(st.t.ppf(0.975, len(d) - 1) * d.std(ddof=1) / math.sqrt(len(d)))
        pts.append((float(v), float(d.mean()), float(d.mean()) - half, float(d.mean()) + half))
    down = [[a[0], b[0]] for i, a in enumerate(pts) for b in pts[i + 1:] if b[3] < a[2]]
    up = [[a[0], b[0]] for i, a in enumerate(pts) for b in pts[i + 1:] if b[2] > a[3]]
    tau = p = None
    means = [q[1] for q in pts]
    if len(pts) >= 3 and len(set(means)) > 1:
        res = st.kendalltau([q[0] for q in pts], means)
        tau, p = float(res.statistic), float(res.pvalue)
    sig = p is not None and p < alpha
    falls = bool(down) or (sig and tau < 0)
    rises = bool(up) or (sig and tau > 0)
    verdict = ("non-monotone" if falls and rises else "decreasing" if falls else "increasing" if rises
               else "no trend")
    return {"verdict": verdict, "kendall_tau": tau, "p": p, "alpha": alpha, "steps_down": down, "steps_up": up,
            "rungs": len(pts)}
