"""`accelcal demo`, kept short through its options: train on a mix, test on an unseen scenario, repeat."""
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
    """On two worker processes (the drives and the repeats' fits side by side)."""
    out = tmp_path_factory.mktemp("demo") / "d"
    rc = main(["demo", "--out", str(out), *DEMO_ARGS, "--workers", "2"])
    assert rc == 0
    return out, json.loads((out / "results.json").read_text())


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
    assert res["n_repeats"] == 2 and res["test_scenario"] == "u-turn"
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
    # first 8 s of u-turn the car drives straight: y is flagged, and the flags follow truth_rms < noise
    d = Drive.load(out / "drive.parquet")
    assert (d.meta["scenario"], d.meta["seeds"]["seed"]) == ("u-turn", 0)
    for r in reps[0]["results"]:
        assert r["unexcited"] == (r["truth_rms"] < r["noise_rms"])
    x = next(r for r in reps[0]["results"] if r["axis"] == "x")
    assert x["truth_rms"] > 10 * x["noise_rms"] and not x["unexcited"]


def test_demo_config_seed_mapping_and_bad_input(tmp_path, capsys):
    assert DemoConfig(seed=3).seeds(2) == {"unit_seed": 3, "drive_seed": 7, "weights_seed": 7}
    for kw, field in (({"repeats": 0}, "--repeats"), ({"test": "highway"}, "--test"), ({"train": ()}, "--train"),
                      ({"duration": -1.0}, "--duration"), ({"seed": -1}, "--seed"), ({"workers": 0}, "--workers")):
        with pytest.raises(BadInput) as e:
            DemoConfig(out=tmp_path / "x", **kw).validate()
        assert e.value.field == field
    rc = main(["demo", "--out", str(tmp_path / "never"), "--repeats", "0"])
    assert rc == 2 and "--repeats" in capsys.readouterr().err and not (tmp_path / "never").exists()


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
