"""Scenario files: the library, validation (exit 2 naming file and key), reference paths."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from highway_env.vehicle.behavior import IDMVehicle

from accelcal.cli import main
from accelcal.core.errors import BadInput
from accelcal.sim.path import scenario
from accelcal.sim.path import smoothing
from accelcal.sim.path import traffic
from accelcal.sim.path.scenario import load_scenario, reference_path

REQUIRED = {"highway", "highway-fast", "merge", "roundabout", "intersection", "racetrack", "exit", "u-turn",
            "two-way", "static", "skidpad", "brake", "accel-brake", "slalom", "stop-and-go"}
HIGHWAY_ENV = {"highway": "highway-v0", "highway-fast": "highway-fast-v0", "merge": "merge-v0",
               "roundabout": "roundabout-v0", "intersection": "intersection-v0", "racetrack": "racetrack-v0",
               "exit": "exit-v0", "u-turn": "u-turn-v0", "two-way": "two-way-v0"}


def write(tmp_path: Path, text: str, name: str = "mine.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


TOP = 'description = "test"\nenv_id = "racetrack-v0"\nduration = 2.0\n'
EGO = '[ego]\npolicy = "continuous"\nspeed_profile = [[0.0, 9.0]]\n'
GOOD = TOP + EGO


def top(extra: str) -> str:
    """GOOD with ``extra`` at the top level (before the first table)."""
    return TOP + extra + EGO


# -- the library ---------------------------------------------------------------------
def test_library_has_every_required_scenario():
    specs = {s.name: s for s in scenario.list_scenarios()}
    assert REQUIRED <= set(specs)
    for name, env_id in HIGHWAY_ENV.items():
        assert specs[name].env_id == env_id
        assert specs[name].rate_hz >= 15
    for name in REQUIRED - set(HIGHWAY_ENV):
        assert specs[name].env_id is None and specs[name].manoeuvre == name
    assert {specs[n].ego.policy for n in HIGHWAY_ENV} == {"idm", "script", "continuous"}
    assert specs["racetrack"].ego.policy == "continuous"
    assert all(s.description for s in specs.values())


def test_scenarios_cli_json(capsys):
    assert main(["scenarios", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    rows = {r["name"]: r for r in out["scenarios"]}
    assert REQUIRED <= set(rows)
    for r in out["scenarios"]:
        assert set(r) >= {"name", "env_id", "description"}
    assert rows["highway"]["env_id"] == "highway-v0"
    assert rows["skidpad"]["env_id"] is None


def test_dropping_a_file_adds_a_scenario(tmp_path, monkeypatch, capsys):
    write(tmp_path, GOOD, "my-track.toml")
    monkeypatch.setenv("ACCELCAL_SCENARIOS", str(tmp_path))
    assert main(["scenarios", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["scenarios"]
    # issue 18: the list also holds the built-in manoeuvres `drive` accepts by name (no file: path None)
    rows = [r for r in rows if r["path"] is not None]
    assert [r["name"] for r in rows] == ["my-track"]
    assert rows[0]["env_id"] == "racetrack-v0" and rows[0]["description"] == "test"


# -- validation --------------------------------------------------------------------------
@pytest.mark.parametrize("text, key", [
    (top("colour = 3\n"), "colour"),                                           # unknown key
    (GOOD.replace("[ego]", "[ego]\nspeeed = 3"), "ego.speeed"),                  # unknown key in a table
    (GOOD + "[traffic]\nvehicles = 1\nfoo = 2\n", "traffic.foo"),
    (GOOD.replace("duration = 2.0", 'duration = "30"'), "duration"),             # wrong type
    (GOOD.replace("duration = 2.0", "duration = true"), "duration"),
    (top("seed = 1.5\n"), "seed"),
    (GOOD.replace('speed_profile = [[0.0, 9.0]]', 'speed_profile = "fast"'), "ego.speed_profile"),
    (GOOD.replace("racetrack-v0", "racetrack-v9"), "env_id"),                    # env id highway-env lacks
    (GOOD.replace("racetrack-v0", "CartPole-v1"), "env_id"),
    (GOOD.replace("duration = 2.0", "duration = 0"), "duration"),                # duration <= 0
    (GOOD.replace("duration = 2.0", "duration = -5.0"), "duration"),
    (GOOD + "[config]\nlanes_cont = 3\n", "config.lanes_cont"),                  # not a config key of the env
    (GOOD + "[config]\nspeed_limit = \"fast\"\n", "config.speed_limit"),         # wrong type vs default
    (GOOD + "[config]\npolicy_frequency = 5\n", "config.policy_frequency"),      # owned by accelcal
    (GOOD.replace('"continuous"', '"telepathy"'), "ego.policy"),
    ('description = "x"\nmanoeuvre = "skidpad"\n[ego]\npolicy = "idm"\n', "ego"),
    ('description = "x"\nmanoeuvre = "donut"\n', "manoeuvre"),
    ('env_id = "racetrack-v0"\n', "description"),
    ('description = "x"\nenv_id = "highway-v0"\n[ego]\npolicy = "script"\nactions = [[1.0, "JUMP"]]\n',
     "ego.actions[0][1]"),
])
def test_bad_files_name_the_file_and_key(tmp_path, text, key):
    p = write(tmp_path, text)
    with pytest.raises(BadInput) as ei:
        load_scenario(p)
    msg = str(ei.value)
    assert str(p) in msg and repr(key) in msg, msg


def test_bad_toml_syntax(tmp_path):
    p = write(tmp_path, 'description = "x\n')
    with pytest.raises(BadInput, match="not valid TOML"):
        load_scenario(p)


def test_unknown_scenario_name():
    with pytest.raises(BadInput, match="unknown scenario 'nowhere'.*highway"):
        load_scenario("nowhere")


def test_manoeuvre_errors_name_the_file(tmp_path):
    p = write(tmp_path, 'description = "x"\nmanoeuvre = "brake"\n[params]\nwheelbase = 3.0\n')
    with pytest.raises(BadInput) as ei:
        reference_path(p, duration=10.0)
    assert str(p) in str(ei.value) and "wheelbase" in str(ei.value)


def test_duration_argument_must_be_positive():
    for bad in (0, -1.0, float("nan"), "3"):
        with pytest.raises(BadInput, match="duration"):
            reference_path("racetrack", duration=bad)


@pytest.mark.parametrize("argv_tail, needle", [
    (["--scenario", "nowhere"], "unknown scenario 'nowhere'"),
    (["--scenario", "racetrack", "--duration", "0"], "duration"),
    (["--scenario", "racetrack", "--duration", "-3"], "duration"),
])
def test_drive_cli_bad_input_exits_2(tmp_path, capsys, argv_tail, needle):
    rc = main(["drive", *argv_tail, "--out", str(tmp_path / "d.parquet")])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert needle in err and "Traceback" not in err
    assert not (tmp_path / "d.parquet").exists()


@pytest.mark.parametrize("text, key", [
    (top("wheels = 4\n"), "wheels"),
    (GOOD.replace("duration = 2.0", 'duration = "long"'), "duration"),
    (GOOD.replace("racetrack-v0", "moon-v0"), "env_id"),
    (GOOD.replace("duration = 2.0", "duration = 0.0"), "duration"),
])
def test_drive_cli_bad_file_exits_2_naming_file_and_key(tmp_path, capsys, text, key):
    p = write(tmp_path, text)
    rc = main(["drive", "--scenario", str(p), "--out", str(tmp_path / "d.parquet")])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert str(p) in err and repr(key) in err, err


def test_scenarios_cli_bad_file_exits_2(tmp_path, monkeypatch, capsys):
    write(tmp_path, top("colour = 1\n"), "broken.toml")
    monkeypatch.setenv("ACCELCAL_SCENARIOS", str(tmp_path))
    assert main(["scenarios", "--json"]) == 2
    err = capsys.readouterr().err
    assert "broken.toml" in err and "'colour'" in err


# -- reference paths ---------------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(REQUIRED))
def test_reference_path_of_every_scenario(name):
    """Short run of each: valid, at the recording rate, with traffic/road/events for highway-env."""
    spec = load_scenario(name)
    dur = 2.0 if spec.env_id else 8.0
    ref = reference_path(name, seed=0, duration=dur)
    ref.validate()
    assert ref.t[0] == 0.0 and ref.duration == pytest.approx(dur, abs=0.02)
    assert ref.meta["scenario"] == name
    if spec.env_id:
        assert np.allclose(np.diff(ref.t), 1.0 / spec.rate_hz)
        assert ref.meta["env_id"] == spec.env_id
        tr = ref.meta["traffic"]
        assert len(tr["t"]) == len(ref.t)
        for v in tr["vehicles"]:
            assert len(v["x"]) == len(v["y"]) == len(v["heading"]) <= len(ref.t) - v["start"]
        assert ref.meta["road"]["lanes"] and all(len(ln["points"]) >= 2 for ln in ref.meta["road"]["lanes"])
        assert isinstance(ref.meta["events"], list)
        sm = ref.meta["smoothing"]
        assert sm["max_deviation_m"] <= smoothing.MAX_DEVIATION_M and sm["max_accel"] < smoothing.MAX_ACCEL
    json.dumps(ref.meta, allow_nan=False)


def test_reference_path_is_deterministic_and_seeded():
    a = reference_path("racetrack", seed=3, duration=4.0)
    b = reference_path("racetrack", seed=3, duration=4.0)
    c = reference_path("racetrack", seed=4, duration=4.0)
    for k in ("t", "x", "y", "heading", "speed"):
        assert getattr(a, k).tobytes() == getattr(b, k).tobytes()
    assert a.meta == b.meta
    assert a.x.tobytes() != c.x.tobytes()
    assert a.meta["seed"] == 3 and c.meta["seed"] == 4


def test_crash_retries_with_the_next_seed(monkeypatch):
    real = traffic.run_traffic

    def crash_on_seed_5(spec, seed, duration):
        run = real(spec, seed, duration)
        if seed == 5:
            run.crashed, run.crash_t = True, 1.0
        return run

    monkeypatch.setattr(traffic, "run_traffic", crash_on_seed_5)
    ref = reference_path("racetrack", seed=5, duration=2.0)
    assert ref.meta["seed_requested"] == 5 and ref.meta["seed"] == 6
    assert ref.meta["failed_tries"][0]["seed"] == 5 and "crashed" in ref.meta["failed_tries"][0]["reason"]
    same = reference_path("racetrack", seed=6, duration=2.0)
    assert same.x.tobytes() == ref.x.tobytes()


def test_a_scenario_that_always_crashes_fails_clearly(tmp_path):
    # A scripted ego (no car following) flooring it into dense traffic.
    p = write(tmp_path, 'description = "kamikaze"\nenv_id = "highway-fast-v0"\nmax_retries = 1\n'
                        '[traffic]\ndensity = 3.0\nvehicles = 10\n[ego]\npolicy = "script"\n'
                        'target_speeds = [25.0, 40.0]\nactions = [[0.0, "FASTER"]]\n')
    with pytest.raises(smoothing.ScenarioFailed) as ei:
        reference_path(p, seed=0, duration=20.0)
    msg = str(ei.value)
    assert str(p) in msg and "seed 0: ego crashed" in msg and "seed 1: ego crashed" in msg
    assert isinstance(ei.value, BadInput)  # -> exit code 2


def test_class_attributes_do_not_leak_between_scenarios():
    """IntersectionEnv writes IDMVehicle class attributes at reset; runs must not see them."""
    before = reference_path("highway", seed=1, duration=1.5)
    dist, acc = IDMVehicle.DISTANCE_WANTED, IDMVehicle.COMFORT_ACC_MAX
    reference_path("intersection", seed=0, duration=0.5)
    assert (IDMVehicle.DISTANCE_WANTED, IDMVehicle.COMFORT_ACC_MAX) == (dist, acc)
    after = reference_path("highway", seed=1, duration=1.5)
    assert before.x.tobytes() == after.x.tobytes() and before.y.tobytes() == after.y.tobytes()


def test_env_registry_is_highway_envs_own_and_a_warm_check_never_imports_it(tmp_path, monkeypatch):
    """The registry scenario files are checked against (ids, default configs) equals what highway-env
    gives, through the cache's JSON; the version a cached path is keyed by is highway-env's own; and
    with the registry in the cache folder a fresh process checks a highway-env scenario file without
    importing highway-env (the warm demo's 0.9 s, issue 37)."""
    import os
    import subprocess
    import sys

    import highway_env

    from accelcal.sim.path import highway_adapter as ha

    env = {**os.environ, "ACCELCAL_CACHE": str(tmp_path / "cache")}
    code = ("import sys, json; from accelcal.sim.path.highway_adapter import env_registry; "
            "from accelcal.sim.path.scenario import load_scenario; s = load_scenario('intersection'); "
            "print(json.dumps({'env_id': s.env_id, 'imported': 'highway_env' in sys.modules, "
            "'n': len(env_registry())}))")
    runs = [json.loads(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                                      check=True).stdout) for _ in range(2)]
    assert runs[0]["imported"] and not runs[1]["imported"], runs     # built cold, read warm
    assert runs[1]["env_id"] == "intersection-v0" and runs[1]["n"] == runs[0]["n"]
    monkeypatch.setenv("ACCELCAL_CACHE", env["ACCELCAL_CACHE"])
    reg = ha.env_registry()
    assert sorted(reg) == ha.highway_env_ids() and len(reg) >= 9
    for e in ha.highway_env_ids():
        assert reg[e] == ha.default_config(e), e
    assert ha.highway_env_version() == highway_env.__version__
