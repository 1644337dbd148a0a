"""The ladder's statistics (issue 37): Holm's step-down against hand-computed cases and against its
closed-testing form, the one-sided paired p, the corrected crossover rule, the trend verdict on
monotone, flat and V-shaped ladders, and the datasheet flags of the shipped presets."""
from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from accelcal.evaluate import datasheet
from accelcal.evaluate.ladder_stats import corrected_crossover, holm, paired_p_less, trend


# -- Holm ----------------------------------------------------------------------------------------
def test_holm_hand_computed():
    # m = 4, sorted 0.005 <= 0.05/4, 0.01 <= 0.05/3, then 0.03 > 0.05/2: stop (0.04 <= 0.05 is retained too)
    h = holm([0.01, 0.04, 0.03, 0.005])
    assert h["m"] == 4 and h["reject"] == [True, False, False, True]
    np.testing.assert_allclose(h["thresholds"], [0.05 / 3, 0.05, 0.05 / 2, 0.05 / 4])
    # adjusted: 4 x 0.005, 3 x 0.01, 2 x 0.03, max(0.06, 1 x 0.04)
    np.testing.assert_allclose(h["p_adjusted"], [0.03, 0.06, 0.06, 0.02])


def test_holm_rejects_more_than_bonferroni_and_stops_at_the_first_failure():
    # Bonferroni (0.05/3 each) keeps 0.02; Holm: 0.001 <= 0.05/3, 0.013 <= 0.05/2, 0.02 <= 0.05
    assert holm([0.02, 0.013, 0.001])["reject"] == [True, True, True]
    # 0.03 > 0.05/2 fails first, so 0.04 is retained although it is below 0.05
    assert holm([0.04, 0.03])["reject"] == [False, False]
    # a rung with no test is not one of the m hypotheses
    h = holm([None, 0.03, 0.001])
    assert h["m"] == 2 and h["reject"] == [False, True, True] and h["p_adjusted"][0] is None


def _closed_testing(p, alpha=0.05):
    """Holm (1979) is the closed test of Bonferroni's local tests: reject H_i iff every intersection
    hypothesis containing i is rejected, i.e. min_{j in S} p_j <= alpha / |S| for every S containing i."""
    m = len(p)
    out = []
    for i in range(m):
        others = [j for j in range(m) if j != i]
        out.append(all(min(p[j] for j in (i, *sub)) <= alpha / (len(sub) + 1)
                       for k in range(m) for sub in itertools.combinations(others, k)))
    return out


def test_holm_equals_the_closed_test_of_bonferroni():
    rng = np.random.default_rng(37)
    for _ in range(300):
        m = int(rng.integers(1, 8))
        p = list(np.where(rng.random(m) < 0.5, rng.random(m) * 0.03, rng.random(m)))
        assert holm(p)["reject"] == _closed_testing(p), p


def test_holm_matches_statsmodels_where_installed():
    sm = pytest.importorskip("statsmodels.stats.multitest")
    rng = np.random.default_rng(1979)
    for _ in range(100):
        p = list(rng.random(7) ** 3)
        rej, adj, _, _ = sm.multipletests(p, alpha=0.05, method="holm")
        h = holm(p)
        assert h["reject"] == list(rej)
        np.testing.assert_allclose(h["p_adjusted"], adj)


# -- the per-rung p ---------------------------------------------------------------------------
def test_paired_p_is_one_sided_on_the_log_ratio():
    better = paired_p_less([0.8, 0.85, 0.9, 0.82, 0.88])
    worse = paired_p_less([1.25, 1 / 0.85, 1 / 0.9, 1 / 0.82, 1 / 0.88])
    assert better["p"] < 0.001 and worse["p"] > 0.999
    # log ratios: 2x better and 2x worse cancel, whatever the arithmetic mean of the ratios says
    tie = paired_p_less([0.5, 2.0, 0.5, 2.0])
    assert tie["log_mean"] == pytest.approx(0.0) and tie["p"] == pytest.approx(0.5)
    # the t's p against its closed form: t = mean / (s / sqrt(n)) on n - 1 degrees of freedom
    from scipy import stats
    d = np.log([0.8, 0.85, 0.9, 0.82, 0.88])
    t = d.mean() / (d.std(ddof=1) / math.sqrt(len(d)))
    assert better["p"] == pytest.approx(stats.t.cdf(t, len(d) - 1))
    # the exact signed-rank p of five negative differences is 2^-5
    assert better["p_wilcoxon"] == pytest.approx(1 / 32)
    assert paired_p_less([0.9])["p"] is None


# -- the crossover rule -----------------------------------------------------------------------
@pytest.mark.parametrize("reject,want", [
    ([False, True, False, True, True], 3),      # an isolated rejection below a retained rung is no crossover
    ([True, True, True], 0),
    ([False, False, True], 2),
    ([True, True, False], None),                # the advantage does not hold to the top rung
    ([False, False], None),
])
def test_the_crossover_is_the_foot_of_the_rejected_run_reaching_the_top(reject, want):
    assert corrected_crossover(reject) == want


# -- the trend --------------------------------------------------------------------------------
def _ladder(means, sd=0.02, seeds=10, seed=0):
    rng = np.random.default_rng(seed)
    return [list(m + sd * rng.standard_normal(seeds)) for m in means]


LEVELS = [0.0, 0.05, 0.1, 0.2, 0.5, 1.0, 4.0]


def test_trend_on_a_monotone_ladder():
    t = trend(LEVELS, _ladder([0.0, -0.01, -0.03, -0.09, -0.4, -0.8, -1.8]))
    assert t["verdict"] == "decreasing" and t["kendall_tau"] < -0.9 and t["p"] < 0.01
    assert t["steps_down"] and not t["steps_up"]
    up = trend(LEVELS, _ladder([0.0, 0.01, 0.03, 0.09, 0.4, 0.8, 1.8]))
    assert up["verdict"] == "increasing"


def test_trend_on_a_flat_ladder():
    t = trend(LEVELS, _ladder([0.0] * 7, sd=0.05))
    assert t["verdict"] == "no trend" and t["p"] > 0.05 and not t["steps_down"] and not t["steps_up"]


def test_trend_on_a_v_shaped_ladder():
    t = trend(LEVELS, _ladder([0.0, -0.2, -0.4, -0.6, -0.4, -0.2, 0.0]))
    assert t["verdict"] == "non-monotone"
    assert [0.0, 0.2] in t["steps_down"] and [0.2, 4.0] in t["steps_up"]
    assert abs(t["kendall_tau"]) < 0.5 and t["p"] > 0.05     # the rank correlation alone sees nothing


# -- the datasheet ranges ---------------------------------------------------------------------
def test_rungs_past_the_datasheet_nonlinearity_are_flagged():
    base = {"scale.quadratic_3sigma_pct_fs": 0.0, "scale.cubic_3sigma_pct_fs": 0.0}
    got = {v: datasheet.rung_outside("adxl355", {**base, "scale.quadratic_pct_fs": v}, "scale.quadratic_pct_fs")
           for v in (0.0, 0.1, 0.2, 4.0)}
    assert [got[v]["outside"] for v in (0.0, 0.1, 0.2, 4.0)] == [False, False, True, True]
    assert got[0.2]["limit"] == 0.1 and got[0.2]["value"] == pytest.approx(0.2)
    # the unit spread counts: a mean at the figure with a spread on top is past it
    spread = datasheet.rung_outside("adxl355", {"scale.quadratic_pct_fs": 0.1}, "scale.quadratic_pct_fs")
    assert spread["value"] == pytest.approx(0.2) and spread["outside"]
    # no figure on record: not judged
    assert datasheet.rung_outside("automotive", base, "scale.quadratic_pct_fs")["outside"] is None
    assert datasheet.rung_outside("adxl355", base, "noise.density_ug")["outside"] is None
    temp = datasheet.rung_outside("adxl355", base, "drive.temp_swing_c", (-3.0, 130.0))
    assert temp["outside"] and temp["limit"] == [-40.0, 125.0]


def _shared():
    for p in (Path(__file__).resolve().parents[1] / "shared", Path(__file__).resolve().parents[2] / "shared",
              Path("/work/shared")):
        if (p / "datasheets").is_dir():
            return p
    return None


def test_the_adxl355_figures_are_the_datasheet_tables():
    shared = _shared()
    if shared is None:
        pytest.skip("no shared/datasheets beside the checkout")
    rows = {}
    for line in (shared / "datasheets" / "adxl355.md").read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 6:
            rows.setdefault(cells[0], cells)
    ds = datasheet.DATASHEET_RANGES["adxl355"]
    assert float(rows["nonlinearity"][3]) == ds.nonlinearity_pct_fs and rows["nonlinearity"][5] == "% FS"
    op = rows["operating temperature"]
    assert (float(op[2]), float(op[4].lstrip("+"))) == ds.operating_c


def test_every_preset_with_a_nonlinear_term_has_an_entry():
    from accelcal.evaluate.ladder import nonlinear_presets
    got = nonlinear_presets()
    assert set(got) == set(datasheet.DATASHEET_RANGES) and "ideal" not in got and "adxl355" in got
