"""`accelcal paper`: the paper's Table 1 over seeds, trained on one drive and tested on an independent
one of the same unit, stopped by rules a real user has (accelcal/evaluate/paper.py)."""
import copy
import json

import numpy as np
import pytest
import torch

from accelcal.calib.gauss_newton import GNOptions, standard_rtol, truncated_solve
from accelcal.cli import main
from accelcal.core.drive import Drive
from accelcal.evaluate import paper
from accelcal.evaluate.stats import win_rate

SHORT = ["--duration", "30"]
KEYS = {"rmse_mean", "rmse_ci95", "rmse_std", "rmse_per_seed", "iterations_mean", "iterations_per_seed",
        "trial_passes_mean", "trial_passes_per_seed", "paper_rmse", "paper_iterations"}


def test_paper_json_rows_statistics_progress_and_plot(capsys, tmp_path):
    plot = tmp_path / "paper.png"
    rc = main(["paper", "--json", "--repeat", "2", *SHORT, "--plot", str(plot)])
    out, err = capsys.readouterr()
    assert rc == 0, err
    res = json.loads(out)
    rows = {r["method"]: r for r in res["rows"]}
    assert list(rows) == ["lm", "gn", "gd", "linear", "fir"]
    for m, row in rows.items():
        assert KEYS <= set(row), m
        assert len(row["rmse_per_seed"]) == 2 and row["rmse_mean"] == pytest.approx(np.mean(row["rmse_per_seed"]))
        assert row["rmse_ci95"] > 0 and row["rmse_std"] > 0
    for m, (p_rmse, p_it) in paper.PAPER_TABLE.items():
        assert (rows[m]["paper_rmse"], rows[m]["paper_iterations"]) == (p_rmse, p_it)
        # a trial pass evaluates one candidate: at least one per epoch, exactly one for GD
        assert all(tp >= it for tp, it in zip(rows[m]["trial_passes_per_seed"], rows[m]["iterations_per_seed"]))
    assert rows["gd"]["trial_passes_per_seed"] == rows["gd"]["iterations_per_seed"]
    for m in ("linear", "fir"):
        assert rows[m]["paper_rmse"] is None and rows[m]["paper_iterations"] is None
        assert rows[m]["trial_passes_mean"] is None
    assert res["lm_wins_gn"] == win_rate(rows["lm"]["rmse_per_seed"], rows["gn"]["rmse_per_seed"])["rate"]
    assert res["lm_wins_fir"] == win_rate(rows["lm"]["rmse_per_seed"], rows["fir"]["rmse_per_seed"])["rate"]
    assert res["seeds"] == [0, 1] and [s["test_seed"] for s in res["per_seed"]] == [1000, 1001]
    assert res["verdict"].startswith("paper: LM 0.0318 in 12") and "2 seed(s)" in res["verdict"]
    assert set(res["claims"]) >= {"lm_rmse_below_gn", "lm_fewer_iterations_than_gn", "lm_below_fir"}
    assert set(res["gn_rtol_sweep"]) == {"1e-08", "1e-06"}
    assert res["gn_rank_tolerance"]["rtol"] == pytest.approx(51 * np.finfo(float).eps)
    assert res["stop_rule"]["goal"] is None and res["stop_rule"]["max_fail"] == 6
    for k in ("raw_rmse", "floor_static", "floor_filtered"):
        assert res[k]["n"] == 2 and res[k]["ci95"] is not None
    assert 0.5 < res["raw_rmse"]["mean"] < 1.2          # the preset's ~0.8 m/s^2 uncalibrated level
    lines = [ln for ln in err.splitlines() if ln.startswith("paper: seed")]
    assert len(lines) == 2 and "(2/2)" in lines[1] and all("ETA" in ln for ln in lines)
    assert plot.stat().st_size > 1000


def test_paper_text_table_prints_mean_and_ci(capsys):
    assert main(["paper", "--seeds", "3,5", *SHORT]) == 0
    out = capsys.readouterr().out
    lm = next(ln for ln in out.splitlines() if ln.startswith("lm "))
    assert " +/- " in lm and "0.0318" in lm
    assert "verdict: paper: LM 0.0318" in out and "lm_wins_gn" in out


@pytest.mark.parametrize("argv, field", [
    (["--repeat", "0"], "--repeat"), (["--repeat", "-2"], "--repeat"), (["--seeds", ""], "--seeds"),
    (["--seeds", " , "], "--seeds"), (["--seeds", "1,x"], "--seeds"), (["--seeds", "2,2"], "--seeds"),
    (["--seeds", "-1"], "--seeds"), (["--gn-rtol", "0"], "--gn-rtol"), (["--gn-rtol", "nan"], "--gn-rtol"),
])
def test_paper_bad_input_exit_2(capsys, argv, field):
    rc = main(["paper", "--json", *argv, *SHORT])
    out, err = capsys.readouterr()
    assert rc == 2
    assert json.loads(out)["error"]["field"] == field and "paper: seed" not in err   # nothing ran


def test_paper_bad_scenario_exit_2(capsys):
    rc = main(["paper", "--reference", "encoder", "--scenario", "no-such-scenario", "--repeat", "1"])
    _, err = capsys.readouterr()
    assert rc == 2 and "no-such-scenario" in err


def _garbage(drive):
    """The drive with its true sensor parameters (what the oracle reads) replaced by nonsense."""
    meta = copy.deepcopy(drive.meta)
    r = meta["sensor"]["realized"]
    r["bias"] = [b + 3.0 for b in r["bias"]]
    r["turn_on"] = [b - 2.0 for b in r["turn_on"]]
    r["scale"] = [1.7 * s for s in r["scale"]]
    return Drive(dict(drive.columns), meta)


def test_no_stop_rule_reads_the_true_parameters():
    """Patching the true parameters in the drives' metadata moves the floors, never the table."""
    pairs = {s: paper.seed_drives(s, duration=30.0) for s in (0, 1)}
    kw = {"sweep": (1e-6,)}
    real, _ = paper.table([0, 1], drives=pairs.__getitem__, **kw)
    fake, _ = paper.table([0, 1], drives=lambda s: tuple(_garbage(d) for d in pairs[s]), **kw)
    for a, b in zip(real["rows"], fake["rows"]):
        for k in ("rmse_per_seed", "iterations_per_seed", "trial_passes_per_seed", "stop_reasons"):
            assert a[k] == b[k], (a["method"], k)
    assert real["gn_rtol_sweep"] == fake["gn_rtol_sweep"] and real["verdict"] == fake["verdict"]
    assert real["floor_static"]["mean"] != fake["floor_static"]["mean"]


def test_trial_passes_are_the_records_tries():
    train, test = paper.seed_drives(2, duration=30.0)
    rec, report = paper.run_seed(2, drives=(train, test), sweep=())
    for m in ("lm", "gn", "gd"):
        model = report.models[m]
        assert rec["methods"][m]["trial_passes"] == sum(r["tries"] for r in model.record)
        assert rec["methods"][m]["iterations"] == model.iterations
    # GN: halvings + 1 per epoch, and the rank its step kept (<= 51 weights)
    gn = report.models["gn"].record[1:]
    assert all(r["tries"] >= 1 and 1 <= r["rank"] <= 51 for r in gn)


def test_gn_standard_rank_tolerance():
    """P * eps of the largest eigenvalue (scipy.linalg.pinvh's default): 1e-12 is kept, 1e-17 dropped."""
    assert GNOptions().rtol is None
    assert standard_rtol(51) == pytest.approx(51 * 2.220446049250313e-16)
    A = torch.diag(torch.tensor([1.0, 1e-12, 1e-17], dtype=torch.float64))
    x, rank = truncated_solve(A, torch.ones(3, dtype=torch.float64))
    assert rank == 2 and torch.allclose(x, torch.tensor([1.0, 1e12, 0.0], dtype=torch.float64))
    x, rank = truncated_solve(A, torch.ones(3, dtype=torch.float64), rtol=1e-8)
    assert rank == 1 and float(x[1]) == 0.0


def _colours(ax):
    return {ln.get_label(): ln.get_color() for ln in ax.get_lines() if not ln.get_label().startswith("_")}


def test_plot_one_colour_per_method_in_every_panel(monkeypatch, tmp_path):
    """Issue 18 saw the figure swap colours between panels; every method keeps its colour."""
    figs = []
    monkeypatch.setattr(paper, "_save", lambda fig, path: figs.append(fig))
    res, reports = paper.table([0, 1], duration=30.0, sweep=(), keep_reports=True)
    paper.plot_paper(reports, res, tmp_path / "p.png")
    top, spread, outputs, errors = figs[0].axes
    a, c = _colours(top), _colours(outputs)
    for m in paper.PAPER_TABLE:
        title = paper.TRAINERS[m].title
        assert a[title] == c[title] == paper.COLORS[m]
    # the spread panel: one point per seed per method, in the method's colour
    pts = spread.collections
    assert sum(len(p.get_offsets()) for p in pts) >= 2 * len(paper.METHODS)


def _ci95(vals):
    """Half-width of the 95 % CI of the mean, Student's t with n - 1 degrees of freedom (written here
    apart from accelcal.evaluate.stats.summarize, which the table uses)."""
    from scipy.stats import t as student_t
    return float(student_t.ppf(0.975, len(vals) - 1) * np.std(vals, ddof=1) / np.sqrt(len(vals)))


def _same_spread(summary, vals, what):
    assert summary["n"] == len(vals) == 10, (what, summary)
    assert summary["mean"] == pytest.approx(np.mean(vals), rel=1e-12), (what, summary)
    assert summary["std"] == pytest.approx(np.std(vals, ddof=1), rel=1e-9), (what, summary)
    assert summary["ci95"] == pytest.approx(_ci95(vals), rel=1e-9), (what, summary)


@pytest.mark.slow
def test_paper_ten_seed_table(capsys):
    """The real table: 10 seeds, full 180 s drives (measured: ~1-2 min on 2 shared cores). Each figure of
    the table is recomputed here from the ten seeds' own results, in seed order."""
    assert main(["paper", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    rows = {r["method"]: r for r in res["rows"]}
    assert res["n_seeds"] == 10 and res["seeds"] == list(range(10)) and res["unexcited_seeds"] == []
    assert [s["seed"] for s in res["per_seed"]] == list(range(10))
    assert [s["test_seed"] for s in res["per_seed"]] == [1000 + s for s in range(10)]
    assert res["protocol"]["duration_s"] == pytest.approx(180.0, abs=0.1)
    for m, row in rows.items():
        per_seed = [s["methods"][m]["rmse"] for s in res["per_seed"]]
        assert row["rmse_per_seed"] == per_seed and all(np.isfinite(per_seed)), m
        assert row["rmse_mean"] == pytest.approx(np.mean(per_seed), rel=1e-12), m
        assert row["rmse_std"] == pytest.approx(np.std(per_seed, ddof=1), rel=1e-9), m
        # the figures the printed table shows (row["rmse"]: mean +/- ci95, the online column, the iteration,
        # trial-pass and reduction means), each recomputed from the ten seeds (issue 35: a wrong CI passed)
        _same_spread(row["rmse"], per_seed, f"{m} rmse")
        assert row["rmse_ci95"] == pytest.approx(_ci95(per_seed), rel=1e-9), m
        _same_spread(res["online"]["rmse"][m], [s["online"][m]["rmse"] for s in res["per_seed"]], f"{m} online")
        for k in ("iterations", "trial_passes", "reduction_pct"):
            vals = [s["methods"][m][k] for s in res["per_seed"]]
            assert row[f"{k}_per_seed"] == vals, (m, k)
            want = None if all(v is None for v in vals) else pytest.approx(np.mean(vals), rel=1e-12)
            assert row[f"{k}_mean"] == want, (m, k)
    # LM's win rates are the fraction of the ten seeds on which its test RMSE is the lower (a tie half)
    for other in ("gn", "fir"):
        lm, ot = rows["lm"]["rmse_per_seed"], rows[other]["rmse_per_seed"]
        wins, ties = sum(a < b for a, b in zip(lm, ot)), sum(a == b for a, b in zip(lm, ot))
        assert res[f"lm_wins_{other}"] == (wins + ties / 2) / 10, other
        assert res[f"lm_vs_{other}"]["wins"] == wins and res[f"lm_vs_{other}"]["n"] == 10, other
    lm_gn, lm_fir = res["lm_vs_gn"]["wins"], res["lm_vs_fir"]["wins"]
    assert "Measured over 10 seed(s)" in res["verdict"]
    assert f"LM lower on {lm_gn}/10 seeds" in res["verdict"] and f"LM lower than fir on {lm_fir}/10" in res["verdict"]
    # what does not hang on one setting: LM and the closed forms reduce the raw error by > 90 %, GD
    # runs to the epoch cap far above LM
    assert rows["lm"]["reduction_pct_mean"] > 90 and rows["fir"]["reduction_pct_mean"] > 90
    assert rows["gd"]["rmse_mean"] > 2 * rows["lm"]["rmse_mean"]


def test_paper_on_two_workers_is_the_serial_table(capsys, same_numbers):
    """Issue 28: the seeds side by side on the sweeps' pool give the serial loop's numbers (to 1e-12: BLAS)."""
    res = {}
    for w in ("1", "2"):
        assert main(["paper", "--json", "--seeds", "3,5", "--duration", "20", "--workers", w]) == 0
        res[w] = json.loads(capsys.readouterr()[0])
    assert same_numbers(res["1"]["per_seed"], res["2"]["per_seed"]) == []
    assert res["1"]["verdict"] == res["2"]["verdict"]
