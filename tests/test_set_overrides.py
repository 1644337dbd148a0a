"""`--set KEY=VALUE` on demo, paper, ladder and benchmarks/online.py (issue 36 item 5): a sensor spec
override of every simulated drive's unit, validated once per preset at the boundary (exit 2, one line naming
the preset and the key), recorded in the JSON and the first line, and part of nothing cached but what it
changes: the sensor's output is never cached, the reference paths and truths are shared with the run
without it, and without --set every drive is the one the API makes without overrides."""
from __future__ import annotations

import json
import runpy
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from accelcal.cli import main
from accelcal.commands.sensors import describe_overrides, sensor_overrides
from accelcal.core.cache import Cache
from accelcal.core.errors import BadInput

ROOT = Path(__file__).resolve().parents[1]
#: the phone mount's measured vibration (the profile stands in for the preset's flat band and engine orders):
#: the "real car" world of issue 36 item 5
REAL_VIB = {"vibration.enabled": True, "vibration.profile": "windshield-phone"}
SETS = [x for k, v in REAL_VIB.items() for x in ("--set", f"{k}={json.dumps(v)}")]
RAW = [f"a_raw_{a}" for a in "xyz"]


def _cli(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def _entries(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*.json")}


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("cache")


# -- the boundary ---------------------------------------------------------------------------------
def test_overrides_parsed_and_checked_on_every_preset():
    assert sensor_overrides([], ["consumer"]) == {}
    assert sensor_overrides(SETS[1::2], ["consumer", "automotive", "paper"]) == REAL_VIB
    with pytest.raises(BadInput, match=r"preset 'automotive'.*key 'vibration.profil'"):
        sensor_overrides(["vibration.profil=x"], ["automotive"])
    with pytest.raises(BadInput, match=r"preset 'consumer'.*unknown vibration profile 'nope'"):
        sensor_overrides(["vibration.profile=nope"], ["consumer"])
    # a key of a section a preset leaves off changes nothing there: refused, naming that preset
    with pytest.raises(BadInput, match=r"vibration.profile=.*would do nothing.*preset 'consumer'.*vibration.enabled=true"):
        sensor_overrides(["vibration.profile=chassis-ecu"], ["consumer"])
    with pytest.raises(BadInput, match=r"gyro.density_mdps=.*would do nothing.*preset 'adxl355'.*gyro.enabled=true"):
        sensor_overrides(["gyro.density_mdps=[1, 1, 1]"], ["consumer", "adxl355"])    # consumer has a gyro
    assert sensor_overrides(["vibration.enabled=true", "vibration.profile=chassis-ecu"], ["adxl355"])
    assert describe_overrides({"vibration.profile": "", "noise.density_ug": [1, 2]}) == \
        '--set vibration.profile="" --set noise.density_ug=[1, 2]'


@pytest.mark.parametrize("argv, key", [
    (["demo", "--set", "vibration.profil=x"], "vibration.profil"),
    (["demo", "--set", "vibration.profile="], "vibration.profile"),                   # off in 'consumer'
    (["demo", "--set", "noise.density_ug=loud"], "noise.density_ug"),
    (["paper", "--set", "vibration.profile=windshield-phone"], "vibration.profile"),   # off in 'paper'
    (["paper", "--set", "nonsense"], "nonsense"),
    (["ladder", "nonlinearity-ladder", "--set", "scale.quadratic_pct_fs=1"], "scale.quadratic_pct_fs"),
    (["ladder", "nonlinearity-ladder", "--set", "scale.quadratic_3sigma_pct_fs=1"], "scale.quadratic_3sigma_pct_fs"),
    (["ladder", "nonlinearity-ladder", "--presets", "adxl355,consumer", "--set", "noise.density_u=1"], "noise.density_u"),
])
def test_bad_set_is_exit_2_one_line_nothing_written(capsys, tmp_path, argv, key):
    out = tmp_path / "out"
    rc, stdout, err = _cli(capsys, *argv, *(["--out", str(out)] if argv[0] != "paper" else []))
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and key in lines[0] and "--set" in lines[0], err
    assert not out.exists()


def test_ladder_names_its_own_keys_and_the_preset():
    from accelcal.evaluate import ladder

    spec = ladder.load_ladder("nonlinearity-ladder")
    with pytest.raises(BadInput, match="climbs"):
        ladder.check_collisions(spec, {spec.vary: 1.0})
    with pytest.raises(BadInput, match=r"\[base\]"):
        ladder.check_collisions(spec, {next(iter(spec.base)): 1.0})
    got = ladder.with_overrides(spec, {"noise.density_ug": 30.0}, ("adxl355",))
    over, _ = ladder.rung_inputs(got, spec.rungs[-1])
    assert over == {**spec.base, "noise.density_ug": 30.0, spec.vary: spec.rungs[-1]}
    assert ladder.rung_inputs(spec, spec.rungs[-1])[0] == {**spec.base, spec.vary: spec.rungs[-1]}
    # a value one preset's rungs refuse: the preset and the rung named
    with pytest.raises(BadInput, match=r"preset 'adxl355', rung"):
        ladder.with_overrides(spec, {"output.range_g": -1.0}, ("adxl355",))


# -- the commands hand it on ----------------------------------------------------------------------
def test_demo_command_hands_the_overrides_on(capsys, tmp_path, monkeypatch):
    import accelcal.evaluate.demo as demo

    seen = []

    def fake(cfg):
        seen.append(cfg)
        raise BadInput("stop here", field="--test")

    monkeypatch.setattr(demo, "run_demo", fake)
    for extra, want in (([], {}), (SETS, REAL_VIB)):
        rc, _, _ = _cli(capsys, "demo", "--out", str(tmp_path / "d"), *extra)
        assert rc == 2 and seen[-1].sensor_overrides == want


def test_online_benchmark_hands_the_overrides_on(capsys):
    ns = runpy.run_path(str(ROOT / "benchmarks" / "online.py"), run_name="online_under_test")
    got = []

    def fake(*a, **kw):
        got.append(kw.get("sensor_overrides"))
        raise KeyboardInterrupt          # the first drive's arguments are all this test needs

    g = ns["pair_rows"].__globals__
    g["generate_drive"] = fake
    for extra, want in (([], None), (SETS, REAL_VIB)):
        with pytest.raises(KeyboardInterrupt):
            ns["main"](["--pairs", "brake:consumer:0:1:0", "--seeds", "0", *extra])
        assert got[-1] == want
    capsys.readouterr()
    assert ns["main"](["--pairs", "brake:consumer:0:1:0,brake:adxl355:0:1:0",
                       "--set", "gyro.density_mdps=[1, 1, 1]"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "adxl355" in err[0] and "gyro.density_mdps" in err[0]


# -- what it changes, and what it does not ----------------------------------------------------------
def test_demo_drives_under_set_own_world_shared_truth(cache_dir, monkeypatch):
    """The demo's drive with --set: another a_raw, the same truth; a second run bit-identical to the first
    and served by the same cached path and truth (no entry added: the override keys nothing it does not
    change); without --set the drive the API makes without overrides."""
    from accelcal.evaluate.demo import _drive
    from accelcal.evaluate.demo_config import DemoConfig
    from accelcal.sim.pipeline import generate_drive

    monkeypatch.setenv("ACCELCAL_CACHE", str(cache_dir))
    cfg = DemoConfig(train=("slalom",), test="brake", duration=8.0, truth="kinematic", repeats=1)
    seeds = cfg.seeds(0)
    plain = _drive(cfg, "brake", seeds, Cache())
    entries = _entries(cache_dir)
    assert entries and {e.split("/")[0] for e in entries} <= {"reference", "truth"}   # no sensor output cached
    c0 = Cache()
    _drive(cfg, "brake", seeds, c0)             # what a warm run without --set reads: its path and truth
    world = replace(cfg, sensor_overrides=dict(REAL_VIB))
    c1, c2 = Cache(), Cache()
    a, b = _drive(world, "brake", seeds, c1), _drive(world, "brake", seeds, c2)
    assert c0.hits >= 2 and c0.misses == 0
    assert (c1.hits, c1.misses) == (c2.hits, c2.misses) == (c0.hits, 0) and _entries(cache_dir) == entries
    for col in RAW:
        assert not np.array_equal(plain[col], a[col])
        assert np.array_equal(a[col], b[col])
    for col in ("f_true_x", "f_true_z", "f_band_x", "a_kin_x", "v"):
        assert np.array_equal(plain[col], a[col])       # the truth is the run's without --set
    assert a.meta["sensor"]["spec"]["vibration"]["profile"] == "windshield-phone"
    today = generate_drive("brake", sensor=cfg.sensor, truth=cfg.truth, duration=cfg.duration,
                           seed=seeds["drive_seed"], unit_seed=seeds["unit_seed"], cache=Cache())
    for col in RAW + ["a_enc", "temp"]:
        assert np.array_equal(plain[col], today[col])


def test_paper_drives_under_set(cache_dir):
    from accelcal.evaluate.paper import seed_drives

    cache = Cache(cache_dir)
    plain = seed_drives(0, duration=20.0, cache=cache)
    world = seed_drives(0, duration=20.0, cache=cache, sensor_overrides=REAL_VIB)
    for p, w in zip(plain, world):
        assert not np.array_equal(p["a_raw_x"], w["a_raw_x"])
        assert np.array_equal(p["f_true_x"], w["f_true_x"])
        assert w.meta["sensor"]["spec"]["vibration"]["profile"] == "windshield-phone"


def test_paper_pool_task_carries_the_overrides(cache_dir):
    """The seeds on the pool (``paper --workers 2``) take the overrides with their task."""
    from accelcal.evaluate import paper

    def task(over):
        return (0, "truth", "instant", None, paper.PAPER_SCENARIO, 20.0, Cache(cache_dir), (), (), over)

    world, plain = paper._seed_task(task(REAL_VIB))[0], paper._seed_task(task({}))[0]
    ref = paper.run_seed(0, drives=paper.seed_drives(0, duration=20.0, cache=Cache(cache_dir),
                                                     sensor_overrides=REAL_VIB), sweep=())[0]
    assert world["raw_rmse"] == ref["raw_rmse"] != plain["raw_rmse"]


def test_paper_records_its_world(capsys, cache_dir, monkeypatch):
    monkeypatch.setenv("ACCELCAL_CACHE", str(cache_dir))
    base = ["paper", "--seeds", "0", "--duration", "20", "--workers", "1"]
    rc, out, _ = _cli(capsys, *base, *SETS, "--json")
    assert rc == 0
    world = json.loads(out)
    assert world["sensor_overrides"] == REAL_VIB and world["protocol"]["sensor_overrides"] == REAL_VIB
    rc, out, _ = _cli(capsys, *base, "--json")
    plain = json.loads(out)
    assert plain["sensor_overrides"] == {}
    assert world["raw_rmse"]["mean"] != plain["raw_rmse"]["mean"]
    from accelcal.commands.paper import render

    assert 'vibration.profile="windshield-phone"' in render(world).splitlines()[0]
    assert "--set" not in render(plain).splitlines()[0]


@pytest.mark.slow
def test_demo_cli_end_to_end(capsys, tmp_path, cache_dir, monkeypatch):
    """The demo's written test drive: --set changes a_raw, twice the same bytes, and the first line and
    results.json say which world."""
    import pyarrow.parquet as pq

    monkeypatch.setenv("ACCELCAL_CACHE", str(cache_dir))
    args = ["demo", "--repeats", "1", "--train", "slalom", "--test", "brake", "--duration", "8", "--truth",
            "kinematic", "--trainers", "fir,linear", "--online", "none", "--workers", "1"]
    runs = {}
    for name, extra in (("plain", []), ("set1", SETS), ("set2", SETS)):
        rc, out, _ = _cli(capsys, *args, *extra, "--out", str(tmp_path / name))
        assert rc == 0
        runs[name] = (out.splitlines()[0], pq.read_table(tmp_path / name / "drive.parquet").to_pandas(),
                      json.loads((tmp_path / name / "results.json").read_text()))
    assert '--set vibration.profile="windshield-phone"' in runs["set1"][0] and "--set" not in runs["plain"][0]
    assert runs["set1"][2]["sensor_overrides"] == REAL_VIB and runs["plain"][2]["sensor_overrides"] == {}
    for col in RAW:
        assert not np.array_equal(runs["plain"][1][col], runs["set1"][1][col])
        assert np.array_equal(runs["set1"][1][col], runs["set2"][1][col])


def test_ladder_end_to_end(capsys, tmp_path, cache_dir, monkeypatch):
    monkeypatch.setenv("ACCELCAL_CACHE", str(cache_dir))
    spec = tmp_path / "tiny.toml"
    spec.write_text('kind = "ladder"\nname = "tiny"\nsensor = "consumer"\nvary = "scale.quadratic_pct_fs"\n'
                    'rungs = [0.0, 1.0]\ntrain = ["slalom"]\ntest = "brake"\nseeds = 2\nhidden = 2\n'
                    'duration = 8.0\naxes = "x"\n')
    got = {}
    for name, extra in (("plain", []), ("set", SETS)):
        rc, out, err = _cli(capsys, "ladder", str(spec), "--out", str(tmp_path / name), "--workers", "1", *extra)
        assert rc == 0, err
        got[name] = (json.loads((tmp_path / name / "ladder.json").read_text()),
                     (tmp_path / name / "ladder.md").read_text())
    assert got["set"][0]["sensor_overrides"] == REAL_VIB and got["plain"][0]["sensor_overrides"] == {}
    assert "--set {'vibration.enabled': True, 'vibration.profile': 'windshield-phone'" in got["set"][1] and "--set" not in got["plain"][1]
    lm = {k: [a["lm"] for c in v[0]["cells"] for a in c["axes"]] for k, v in got.items()}
    assert lm["plain"] != lm["set"]
