"""The [road] table of a scenario: validation (exit 2 naming file and key), the spec, the reference path's meta."""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from accelcal.cli import main
from accelcal.sim.path import road
from accelcal.sim.path import scenario
from accelcal.sim.path.road import RoadSpec
from accelcal.sim.path.scenario import load_scenario, reference_path

MAN = 'description = "test"\nmanoeuvre = "skidpad"\nduration = 5.0\n'
ENV = 'description = "test"\nenv_id = "racetrack-v0"\nduration = 2.0\n[ego]\npolicy = "continuous"\n' \
      'speed_profile = [[0.0, 9.0]]\n'
#: sha256 of reference_path(name) arrays + meta, recorded with the code before [road] existed: a scenario
#: without [road] must give the very same path (and so the same cache contents) as it did.
BEFORE = {("brake", None): "3fbe4e4bd5f006a7138f4868b40021abc68b26b6991f7d0803e433c0facf86d4",
          ("skidpad", 5.0): "d853478b82d9dc636264c5a97bd9670f115cf07320af58f3fe8fe7cd73a196e9"}


def write(tmp_path: Path, text: str, name: str = "bad.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def digest(ref) -> str:
    h = hashlib.sha256()
    for k in ("t", "x", "y", "heading", "speed"):
        h.update(getattr(ref, k).tobytes())
    h.update(json.dumps(ref.meta, sort_keys=True).encode())
    return h.hexdigest()


BAD = [
    ('[road]\nroughness = "F"\n', "road.roughness", "known: A, B, C, D, E"),
    ('[road]\nroughness = "c"\n', "road.roughness", "did you mean 'C'"),
    ('[road]\nroughness = 3\n', "road.roughness", "unknown ISO 8608"),
    ('[road]\ngd_n0 = -1e-6\n', "road.gd_n0", ">= 0"),
    ('[road]\ngd_n0 = "rough"\n', "road.gd_n0", "expected a number"),
    ('[road]\nwaviness = 0.0\n', "road.waviness", "> 0"),
    ('[road]\nwaviness = 9.0\n', "road.waviness", "<= 4"),
    ('[road]\ngrade = [[0.0, 0.01], [0.0, 0.02]]\n', "road.grade[1][0]", "strictly increasing"),
    ('[road]\ngrade = [[10.0, 0.01], [5.0, 0.02]]\n', "road.grade[1][0]", "strictly increasing"),
    ('[road]\ngrade = [[-1.0, 0.01]]\n', "road.grade[0][0]", ">= 0"),
    ('[road]\ngrade = [[0.0, 0.31]]\n', "road.grade[0][1]", "<= 0.3"),
    ('[road]\ngrade = [[0.0, -0.5]]\n', "road.grade[0][1]", "<= 0.3"),
    ('[road]\ngrade = [[0.0, "steep"]]\n', "road.grade[0][1]", "expected a number"),
    ('[road]\ngrade = [[0.0, true]]\n', "road.grade[0][1]", "expected a number"),
    ('[road]\ngrade = [[0.0, 0.01, 3.0]]\n', "road.grade[0]", "pair"),
    ('[road]\ngrade = 0.05\n', "road.grade", "list"),
    ('[road]\nbank = [[0.0, 16.0]]\n', "road.bank[0][1]", "<= 15.0 deg"),
    ('[road]\nbank = [[0.0, 2.0], [50.0, -15.5]]\n', "road.bank[1][1]", "<= 15.0 deg"),
    ('[road]\nbank = [[5.0, 1.0], [5.0, 2.0]]\n', "road.bank[1][0]", "strictly increasing"),
    ('[road]\nbumps = 3\n', "road.bumps", "unknown key"),
    ('road = 3\n', "road", "expected a table"),
]


@pytest.mark.parametrize("base", ["manoeuvre", "env"])
@pytest.mark.parametrize("extra, key, needle", BAD)
def test_bad_road_exits_2_naming_file_and_key(tmp_path, capsys, base, extra, key, needle):
    if extra.startswith("road ="):
        text = (MAN + extra) if base == "manoeuvre" else ENV.replace("[ego]", extra + "[ego]")
    else:
        text = (MAN if base == "manoeuvre" else ENV) + extra
    p = write(tmp_path, text)
    rc = main(["drive", "--scenario", str(p), "--out", str(tmp_path / "d.parquet")])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert str(p) in err and repr(key) in err and needle in err, err
    last = err.strip().splitlines()[-1]                  # one line says it all (after drive's banner)
    assert "Traceback" not in err and str(p) in last and repr(key) in last
    assert not (tmp_path / "d.parquet").exists()


@pytest.mark.parametrize("base", [MAN, ENV])
def test_good_road_parses_into_the_spec(tmp_path, base):
    p = write(tmp_path, base + '[road]\ngrade = [[0.0, 0.0], [100.0, 0.04]]\nbank = [[20.0, -2.5]]\n'
                               'roughness = "B"\ngd_n0 = 50e-6\nwaviness = 2.2\n', "good.toml")
    spec = load_scenario(p)
    assert spec.road == RoadSpec(grade=((0.0, 0.0), (100.0, 0.04)), bank=((20.0, -2.5),), roughness="B",
                                 gd_n0=50e-6, waviness=2.2)
    assert spec.road.gd == 50e-6 and not spec.road.is_flat
    assert spec.to_dict()["road"] == spec.road.to_dict()


def test_no_road_is_flat_and_leaves_the_canonical_form_alone(tmp_path):
    spec = load_scenario(write(tmp_path, MAN, "plain.toml"))
    assert spec.road == RoadSpec() and spec.road.is_flat
    assert "road" not in spec.to_dict()


@pytest.mark.parametrize("name, duration", sorted(BEFORE, key=str))
def test_paths_without_road_are_byte_identical_to_before(name, duration):
    ref = reference_path(name, duration=duration)
    assert "surface" not in ref.meta
    assert digest(ref) == BEFORE[(name, duration)]


def test_a_flat_road_table_adds_nothing_to_the_path(tmp_path):
    plain = reference_path(load_scenario(write(tmp_path, MAN, "plain.toml")))
    level = reference_path(load_scenario(write(tmp_path, MAN + '[road]\ngrade = [[0.0, 0.0]]\n', "level.toml")))
    assert "surface" not in level.meta
    assert plain.x.tobytes() == level.x.tobytes()


def test_the_surface_rides_in_the_reference_meta(tmp_path):
    p = write(tmp_path, MAN + '[road]\ngrade = [[0.0, 0.05]]\nroughness = "D"\n', "hill.toml")
    ref = reference_path(p)
    plain = reference_path(write(tmp_path, MAN, "plain.toml"))
    assert RoadSpec.from_dict(ref.meta["surface"]) == load_scenario(p).road
    for k in ("t", "x", "y", "heading", "speed"):      # the road does not move the path
        assert getattr(ref, k).tobytes() == getattr(plain, k).tobytes()
    json.dumps(ref.meta, allow_nan=False)


def test_shipped_road_scenarios():
    specs = {s.name: s for s in scenario.list_scenarios()}
    assert {"highway", "country-road", "rough", "grade"} <= set(specs)
    hw = specs["highway"].road
    assert hw.roughness in ("A", "B") and max(abs(g) for _, g in hw.grade) <= 0.02
    cr = specs["country-road"].road
    assert cr.roughness == "C" and max(abs(g) for _, g in cr.grade) == pytest.approx(0.06) and cr.bank
    assert specs["rough"].road.roughness == "D"
    assert specs["grade"].road == RoadSpec(grade=((0.0, 0.05),))
    ref = reference_path("grade", duration=10.0)
    assert np.all(ref.speed == ref.speed[0]) and np.all(ref.y == 0.0) and np.all(ref.heading == 0.0)
    assert 12.0 <= reference_path("rough", duration=10.0).speed.max() <= 18.0
    assert RoadSpec.from_dict(reference_path("country-road", duration=10.0).meta["surface"]) == cr


def test_scenarios_cli_lists_the_road_scenarios(capsys):
    assert main(["scenarios", "--json"]) == 0
    names = {r["name"] for r in json.loads(capsys.readouterr().out)["scenarios"]}
    assert {"country-road", "rough", "grade", "highway"} <= names


def test_road_rng_depends_on_scenario_and_seed_only():
    draw = lambda sc, sd: road.road_rng(sc, sd).uniform(size=4).tobytes()   # noqa: E731
    assert draw("rough", 0) == draw("rough", 0)
    assert draw("rough", 0) != draw("rough", 1) and draw("rough", 0) != draw("grade", 0)
    with pytest.raises(TypeError):
        road.road_rng("rough", 0, 7)     # no unit argument: every unit meets the same road
