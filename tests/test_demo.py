"""`accelcal demo`, kept short through its options: train on a mix, test on an unseen scenario, repeat."""
import contextlib
import io
import json
from pathlib import Path

import pytest
from accelcal.sim.pipeline import drive_is_cheap

from accelcal.cli import main
from accelcal.core.cache import Cache
from accelcal.core.drive import Drive
from accelcal.core.errors import BadInput
from accelcal.evaluate import demo as demo_mod
from accelcal.evaluate.demo_config import DemoConfig

DEMO_ARGS = ["--duration", "8", "--repeats", "2", "--trainers", "lm,gn,fir", "--json"]


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """On two worker processes (the drives and the repeats' fits side by side); its stderr (the
    progress lines) kept for the line count."""
    out = tmp_path_factory.mktemp("demo") / "d"
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = main(["demo", "--out", str(out), *DEMO_ARGS, "--workers", "2"])
    assert rc == 0
    res = json.loads((out / "results.json").read_text())
    res["stderr"] = err.getvalue()
    return out, res


def test_the_worker_pool_changes_no_number(demo, tmp_path, same_numbers):
    """Issue 28: the pool is a schedule, not a method: the serial run in this process gives the same
    table and the same numbers, bit for bit (every fit is single-threaded and seeded in either case)."""
    out = tmp_path / "serial"
    assert main(["demo", "--out", str(out), *DEMO_ARGS, "--workers", "1"]) == 0
    serial = json.loads((out / "results.json").read_text())
    pooled = demo[1]
    assert pooled["timings"]["workers"] == 2 and serial["timings"]["workers"] == 1
    assert serial["table"] == pooled["table"]
    assert same_numbers(serial["results"], pooled["results"]) == []
    assert same_numbers(serial["repeats"], pooled["repeats"]) == []



def test_demo_writes_every_output_and_the_repeat_summary(demo):
    out, res = demo
    for name in ("drive.parquet", "results.json", "comparison.png", "recording.rrd", "lm.model.npz"):
        assert (out / name).stat().st_size > 1000, name
    assert res["n_repeats"] == 2 and res["test_scenario"] == "intersection"
    rows = {(r["trainer"], r["axis"]): r for r in res["results"]}
    assert set(rows) == {(t, a) for t in ("lm", "gn", "fir") for a in "xyz"}
    for r in rows.values():
        assert r["n"] == 2 and r["rmse_ci95"] is not None and isinstance(r["unexcited"], bool)
    assert {"lm_vs_fir", "lm_vs_gn"} == set(res["wins"])
    assert res["wins"]["lm_vs_fir"]["n"] + res["wins"]["lm_vs_fir"]["unexcited_left_out"] == 2 * 3
    lm_x = rows[("lm", "x")]
    assert f"{lm_x['rmse_mean']:.4f} +/- {lm_x['rmse_ci95']:.4f}" in res["table"]
    assert "win rate lm vs fir" in res["table"] and "win rate lm vs gn" in res["table"]


def test_demo_tests_on_unseen_independent_drives_of_one_unit(demo):
    out, res = demo
    reps = res["repeats"]
    assert [r["drive_seed"] for r in reps] == [0, 2] and {r["unit_seed"] for r in reps} == {0}
    drives = [d for r in reps for d in r["train"] + r["test"]]
    assert {d["unit_seed"] for d in drives} == {0}
    assert len({d["power_up"] for d in drives}) == len(drives)          # every drive its own power cycle
    for r in reps:
        assert r["test"][0]["scenario"] not in {d["scenario"] for d in r["train"]}
        assert [d["scenario"] for d in r["train"]] == list(DemoConfig().train)
    # drive.parquet is repeat 0's test drive; its x truth moves (the comparison plot shows it); in the
    # first 8 s of intersection the car drives straight to the line and stops: the flags follow
    # truth_rms < noise
    d = Drive.load(out / "drive.parquet")
    assert (d.meta["scenario"], d.meta["seeds"]["seed"]) == ("intersection", 0)
    for r in reps[0]["results"]:
        assert r["unexcited"] == (r["truth_rms"] < r["noise_rms"])
    x = next(r for r in reps[0]["results"] if r["axis"] == "x")
    assert x["truth_rms"] > 10 * x["noise_rms"] and not x["unexcited"]


def test_demo_config_seed_mapping_and_bad_input(tmp_path, capsys):
    assert DemoConfig(seed=3).seeds(2) == {"unit_seed": 3, "drive_seed": 7, "weights_seed": 7}
    for kw, field in (({"repeats": 0}, "--repeats"), ({"test": "highway"}, "--test"), ({"train": ()}, "--train"),
                      ({"duration": -1.0}, "--duration"), ({"seed": -1}, "--seed"), ({"workers": 0}, "--workers"),
                      ({"first_order_epochs": -1}, "--first-order-epochs")):
        with pytest.raises(BadInput) as e:
            DemoConfig(out=tmp_path / "x", **kw).validate()
        assert e.value.field == field
    rc = main(["demo", "--out", str(tmp_path / "never"), "--repeats", "0"])
    assert rc == 2 and "--repeats" in capsys.readouterr().err and not (tmp_path / "never").exists()
    rc = main(["demo", "--out", str(tmp_path / "never"), "--first-order-epochs", "many"])
    err = capsys.readouterr().err
    assert rc == 2 and "--first-order-epochs" in err and "'many'" in err and not (tmp_path / "never").exists()
    rc = main(["demo", "--out", str(tmp_path / "never"), "--trainers", "lm,fir", "--first-order-epochs", "10"])
    err = capsys.readouterr().err
    assert rc == 2 and "--first-order-epochs" in err and "would do nothing" in err
    from accelcal.commands.demo import parse_epochs
    assert parse_epochs("none") is None and parse_epochs("60") == 60


def test_makefile_demo_runs_the_defaults():
    # `make demo` is `accelcal demo --out out/demo`: the defaults are the cross-drive protocol
    text = (Path(__file__).resolve().parent.parent / "Makefile").read_text()
    assert "accelcal demo --out out/demo\n" in text
    d = DemoConfig()
    assert d.repeats >= 3 and d.test not in d.train and d.duration is None


def test_auto_workers_pool_only_drives_that_need_simulating(demo, tmp_path, monkeypatch):
    """Issue 28: a pool's start-up (seconds of imports per worker) costs more than it saves when every
    drive's highway-env path and dynamic truth are cached, so the default runs those in-process."""
    cfg = DemoConfig(out=tmp_path / "x", duration=8.0, repeats=2, trainers="lm,gn,fir")
    assert demo_mod._auto_workers(cfg) == 1                     # the fixture's run cached all of them
    monkeypatch.setenv("ACCELCAL_CACHE", str(tmp_path / "empty"))
    empty = Cache()
    assert not drive_is_cheap("highway", seed=0, duration=8.0, truth="kinematic", cache=empty)   # highway-env
    assert drive_is_cheap("slalom", seed=0, duration=8.0, truth="kinematic", cache=empty)        # a manoeuvre
    assert not drive_is_cheap("slalom", seed=0, duration=8.0, truth="dynamic", cache=empty)
    assert demo_mod._auto_workers(cfg) == demo_mod.AUTO_WORKERS


def test_the_demos_test_drive_stops_and_the_online_table_moves(demo):
    """Issue 37: the online protocol must have something to use: its test drive stands still in every
    repeat (u-turn never did: 0 standstill rows in 5 of 5, and the online table equalled the offline
    one to 8.7e-18 m/s^2), so the online rows differ from the offline ones."""
    _, res = demo
    rest = [d["standstill_rows"] for d in res["online"]["estimator"]]
    assert len(rest) == res["n_repeats"] and all(n > 0 for n in rest), rest
    moved = max(abs(a["rmse"] - b["rmse"]) for on, off in zip(res["online"]["repeats"], res["repeats"])
                for a, b in zip(on["results"], off["results"]))
    assert moved > 1e-4, moved
    online = res["summary"]["protocols"][1]
    assert online["standstill_rows"] == rest and online["claims"]["largest_rmse_change"] == pytest.approx(moved)
    assert f"standstill rows per repeat {', '.join(map(str, rest))}" in online["verdict"][0]


def test_demo_prints_short_tables_and_verdicts_within_40_lines_and_the_full_ones_with_verbose(demo):
    """Issue 37: per protocol one short table and its verdict lines, progress lines included <= 40;
    the full tables only with --verbose; every number in the JSON either way."""
    from accelcal.commands import demo as cmd

    _, res = demo
    short = cmd.render({**res, "verbose": False})
    lines = short.splitlines() + res["stderr"].splitlines()
    assert len(lines) <= 40, len(lines)
    assert res["table"] not in short and res["online"]["table"] not in short
    for p in res["summary"]["protocols"]:
        assert p["table"] in short and all(v in short for v in p["verdict"])
    assert short.count("verdict:") == 2
    full = cmd.render({**res, "verbose": True})
    assert res["table"] in full and res["online"]["table"] in full
    for key in ("results", "repeats", "wins", "table", "online", "first_repeat", "timings"):
        assert key in res


def test_the_default_demo_fits_40_lines(tmp_path):
    """The line count of the default shape (7 trainers, 5 repeats, offline and online), rendered from
    rows of that shape, plus the progress lines it logs (one, and one per repeat)."""
    from accelcal.calib.report import CalibrationReport
    from accelcal.commands import demo as cmd
    from accelcal.evaluate.demo import FIRST_ORDER
    from accelcal.evaluate.demo_summary import summarize_demo
    from accelcal.evaluate.repeat import aggregate

    d = DemoConfig()
    names = ("lm", "gn", "gd", "adam", "linear", "fir", "none")

    def rep(r, online):
        rows = [{"trainer": t, "axis": a, "rmse": 0.01 + 1e-4 * (r + k), "raw_rmse": 0.05, "floor_static": 0.005,
                 "floor_filtered": 0.004, "floor_blind": 0.01, "iterations": 3, "stop_reason": "max_fail",
                 "scored_against": "f_band", "truth_rms": 1.0, "unexcited": False, "online": online,
                 "coverage_2sigma": None if t == "none" else 0.95} for k, t in enumerate(names) for a in d.axes]
        return CalibrationReport(rows, {}, tuple(d.axes), "truth", {"name": "taps"}, info={})

    labels = [{"repeat": r, **d.seeds(r)} for r in range(d.repeats)]
    off = aggregate([rep(r, "none") for r in range(d.repeats)], labels).to_dict()
    on = aggregate([rep(r, d.online) for r in range(d.repeats)], labels).to_dict()
    res = {**off, "axes": d.axes, "train_scenarios": list(d.train), "test_scenario": d.test, "sensor": d.sensor,
           "seed": d.seed, "drive": "out/demo/drive.parquet", "plot": "out/demo/comparison.png",
           "recording": "out/demo/recording.rrd", "model": "out/demo/lm.model.npz", "table": "FULL",
           "timings": {"total_s": 9.0, "drive_s": 1.0, "calibrate_s": 5.0, "outputs_s": 3.0},
           "online": {"method": d.online, **on, "estimator": [{"standstill_rows": 100}] * d.repeats, "table": "FULL"}}
    budget = {"epochs": d.first_order_epochs, "trainers": {t: {"n": 5, "capped": 5, "improving": 1, "best_min": 0,
                                                              "best_max": 60} for t in FIRST_ORDER}}
    res["summary"] = summarize_demo(res, budget)
    printed = cmd.render({**res, "verbose": False}).splitlines()
    progress = 1 + d.repeats
    assert len(printed) + progress <= 40, len(printed) + progress
    assert sum(ln.startswith(tuple(names)) for ln in printed) >= 2 * len(names)   # both short tables


@pytest.mark.slow
def test_the_default_demo_stops_in_every_repeat_and_prints_at_most_40_lines(tmp_path, capsys):
    """The default protocol itself (`make demo`; its 20 drives take ~60 s of one core to simulate when
    not cached): standstill rows in each of the 5 test drives, an online table that differs from the
    offline one, at most 40 printed lines with the progress lines."""
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out)]) == 0
    o, e = capsys.readouterr()
    assert len(o.splitlines()) + len(e.splitlines()) <= 40, (len(o.splitlines()), len(e.splitlines()))
    res = json.loads((out / "results.json").read_text())
    rest = [d["standstill_rows"] for d in res["online"]["estimator"]]
    assert len(rest) == 5 and all(n > 0 for n in rest), rest
    assert res["summary"]["protocols"][1]["claims"]["largest_rmse_change"] > 1e-3
