"""Sweep spec parsing/validation and cell expansion (no evaluation)."""
from __future__ import annotations

import hashlib
import json
import math
import sys
import tomllib

import pytest

from accelcal.cli import main
from accelcal.core.errors import BadInput
from accelcal.evaluate.stress import expand, load_spec_file, spec_from_mapping
from accelcal.evaluate.stress.grid import cell_id
from accelcal.evaluate.stress.spec import canonical_json

BASE = {"scenarios": ["brake", "slalom"], "sensors": ["automotive", "consumer"], "seeds": 2,
        "trainers": ["lm", "linear"], "evaluator": "synthetic"}


def spec(**kw):
    return spec_from_mapping({**BASE, **kw})


def test_toml_round_trip(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text("""
name = "t"
scenarios = ["brake"]
sensors = ["automotive", {preset = "consumer", overrides = {noise = {density_ug = 200.0}}}]
seeds = [3, 7]
trainers = ["lm"]
protocols = ["same", "cross-unit"]
axes = ["x", "y"]
evaluator = "synthetic"
[[vary]]
key = "noise.density_ug"
min = 50.0
max = 500.0
steps = 4
[[vary]]
key = "bias.instability_ug"
values = [10.0, 40.0]
""")
    s = load_spec_file(p)
    assert s.seeds == (3, 7) and s.axes == ("x", "y")
    assert s.sensors[1].overrides == (("noise.density_ug", 200.0),)
    assert s.sensors[1].name == "consumer[noise.density_ug=200]"
    assert s.vary[0].values == (50.0, 200.0, 350.0, 500.0)
    assert s.vary[1].values == (10.0, 40.0)
    # the hash is the sha256 of the canonical JSON of the spec without name/source (and without the
    # offline protocol's online = "none", so folders written before the key existed still resume)
    d = s.to_dict()
    d.pop("name")
    assert d.pop("online") == "none"
    assert s.hash == hashlib.sha256(canonical_json(d).encode()).hexdigest()
    # the name does not change the numbers, so not the hash either; a seed does
    assert spec_from_mapping({**_raw(p), "name": "other"}, source="x").hash == s.hash
    assert spec_from_mapping({**_raw(p), "seeds": [3, 8]}).hash != s.hash
    # sweep.json stores to_dict(); it parses back to the same spec
    again = spec_from_mapping(json.loads(json.dumps(d | {"name": "t"})))
    assert again.hash == s.hash and again.to_dict() == s.to_dict()


def _raw(p):
    return tomllib.loads(p.read_text())


def test_log_spacing_is_geometric():
    s = spec(vary=[{"key": "noise.density_ug", "min": 10.0, "max": 1000.0, "steps": 3, "spacing": "log"}])
    v = s.vary[0].values
    assert v[0] == 10.0 and v[-1] == 1000.0 and math.isclose(v[1], 100.0, rel_tol=1e-12)


def test_oat_and_grid_cell_counts():
    vary = [{"key": "noise.density_ug", "values": [50.0, 100.0, 300.0]},
            {"key": "bias.instability_ug", "values": [10.0, 40.0]}]
    oat = expand(spec(vary=vary))
    # per base sensor: itself + 3 + 2 one-at-a-time variants
    assert len(oat) == 2 * (2 * (1 + 3 + 2)) * 2 * 2
    grid = expand(spec(vary=vary, design="grid"))
    assert len(grid) == 2 * (2 * 3 * 2) * 2 * 2
    assert len({c.id for c in oat}) == len(oat) and len({c.id for c in grid}) == len(grid)
    one = [c for c in oat if c.sensor.swept == ("noise.density_ug",)]
    assert {dict(c.sensor.params)["noise.density_ug"] for c in one} == {50.0, 100.0, 300.0}
    assert all("bias.instability_ug" not in dict(c.sensor.params) for c in one)


def test_cell_ids_are_stable_and_position_independent():
    a = expand(spec())
    b = expand(spec(sensors=["consumer", "automotive"], scenarios=["slalom", "brake"]))
    key = lambda c: (c.scenario, c.sensor.label, c.seed, c.trainer, c.protocol)
    assert {key(c): c.id for c in a} == {key(c): c.id for c in b}
    assert [c.id for c in a] == [c.id for c in expand(spec())]
    # independent oracle for one id: sha256 of the canonical JSON of coordinates + settings
    s = spec()
    c = a[0]
    coords = {"scenario": c.scenario, "sensor": c.sensor.preset, "params": {}, "seed": c.seed,
              "trainer": c.trainer, "protocol": c.protocol, "train_scenarios": []}
    settings = {**s.settings(), "evaluator": "synthetic", "options": {}}
    blob = json.dumps({"coords": coords, "settings": settings}, sort_keys=True, separators=(",", ":"))
    assert c.id == hashlib.sha256(blob.encode()).hexdigest()[:16] == cell_id(coords, settings)
    # a setting that changes the numbers changes every id
    assert not {x.id for x in a} & {x.id for x in expand(spec(duration=30.0))}


def test_cross_scenario_is_leave_one_out_or_explicit():
    cells = expand(spec(scenarios=["brake", "slalom", "merge"], protocols=["cross-scenario"]))
    by = {c.scenario: c.train_scenarios for c in cells}
    assert by == {"brake": ("slalom", "merge"), "slalom": ("brake", "merge"), "merge": ("brake", "slalom")}
    cells = expand(spec(scenarios=["brake", "slalom", "merge"], protocols=["cross-scenario"],
                        train_scenarios=["brake"]))
    assert {c.scenario for c in cells} == {"slalom", "merge"}
    assert all(c.train_scenarios == ("brake",) for c in cells)


@pytest.mark.parametrize("bad, field", [
    ({"scenarios": []}, "scenarios"),
    ({"sensors": []}, "sensors"),
    ({"trainers": []}, "trainers"),
    ({"seeds": 0}, "seeds"),
    ({"seeds": []}, "seeds"),
    ({"seeds": [1, 1]}, "seeds"),
    ({"vary": [{"key": "noise.density_ug", "min": 500.0, "max": 50.0, "steps": 3}]}, "vary[0].min"),
    ({"vary": [{"key": "noise.density_ug", "min": 0.0, "max": 50.0, "steps": 3, "spacing": "log"}]},
     "vary[0].min"),
    ({"vary": [{"key": "noise.density_ug", "values": []}]}, "vary[0].values"),
    ({"protocols": ["sideways"]}, "protocols"),
    ({"scenarios": ["brake"], "protocols": ["cross-scenario"]}, "protocols"),
    ({"train_fraction": 1.0}, "train_fraction"),
    ({"duration": -1.0}, "duration"),
    ({"unit_offset": 0}, "unit_offset"),
    ({"colour": "red"}, "colour"),
])
def test_bad_specs_name_the_field(bad, field):
    with pytest.raises(BadInput) as exc:
        spec(**bad)
    assert exc.value.field == field


def _write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


GOOD = """scenarios = ["brake", "slalom"]
sensors = ["automotive"]
seeds = 2
trainers = ["lm"]
evaluator = "synthetic"
"""


@pytest.mark.parametrize("text, needle", [
    (GOOD.replace('"slalom"', '"moon-landing"'), "moon-landing"),
    (GOOD.replace('"automotive"', '"potato"'), "potato"),
    (GOOD.replace('["lm"]', '["lm", "sgd9000"]'), "sgd9000"),
    (GOOD.replace('["brake", "slalom"]', "[]"), "no cells"),
    (GOOD + '[[vary]]\nkey = "noise.density_ug"\nmin = 500.0\nmax = 50.0\nsteps = 3\n', "min 500.0 > max 50.0"),
    (GOOD + "seeds_typo = 3\n", "seeds_typo"),
    ("scenarios = [", "not valid TOML"),
])
def test_bad_spec_exits_2_before_any_work(tmp_path, capsys, text, needle):
    p = _write(tmp_path, text)
    out = tmp_path / "out"
    assert main(["stress", str(p), "--out", str(out), "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()   # nothing was created: no work started


def test_folder_of_another_sweep_exits_2_and_is_untouched(tmp_path, capsys):
    p = _write(tmp_path, GOOD)
    out = tmp_path / "out"
    assert main(["stress", str(p), "--out", str(out), "--workers", "1", "--backend", "inline"]) == 0
    before = {f.name: f.read_bytes() for f in out.iterdir() if f.is_file()}
    capsys.readouterr()
    other = _write(tmp_path, GOOD.replace("seeds = 2", "seeds = 3"), "other.toml")
    for extra in ([], ["--resume"]):
        assert main(["stress", str(other), "--out", str(out), "--backend", "inline", *extra]) == 2
        assert "different sweep" in capsys.readouterr().err
    # the same sweep again without --resume: refused too, nothing overwritten
    assert main(["stress", str(p), "--out", str(out), "--backend", "inline"]) == 2
    assert "--resume" in capsys.readouterr().err
    assert {f.name: f.read_bytes() for f in out.iterdir() if f.is_file()} == before


def test_foreign_folder_and_missing_ray(tmp_path, capsys, monkeypatch):
    p = _write(tmp_path, GOOD)
    foreign = tmp_path / "photos"
    foreign.mkdir()
    (foreign / "cat.jpg").write_bytes(b"x")
    assert main(["stress", str(p), "--out", str(foreign), "--backend", "inline"]) == 2
    assert "holds no sweep.json" in capsys.readouterr().err
    monkeypatch.setitem(sys.modules, "ray", None)   # import ray -> ImportError
    assert main(["stress", str(p), "--out", str(tmp_path / "r"), "--backend", "ray"]) == 2
    err = capsys.readouterr().err
    assert "pip install" in err and not (tmp_path / "r").exists()


def test_flags_only_and_flags_override_spec(tmp_path, capsys):
    out = tmp_path / "o"
    rc = main(["stress", "--scenarios", "brake", "--sensors", "automotive", "--seeds", "3:5", "--trainers",
               "lm,linear", "--evaluator", "synthetic", "--vary", "noise.density_ug=100,200", "--out", str(out),
               "--backend", "inline", "--json"])
    assert rc == 0
    res = json.loads(capsys.readouterr().out)
    assert res["cells"] == 1 * 3 * 2 * 2 and {r["seed"] for r in res["rows"]} == {3, 4}
    p = _write(tmp_path, GOOD)
    rc = main(["stress", str(p), "--seeds", "1", "--out", str(tmp_path / "o2"), "--backend", "inline", "--json"])
    assert rc == 0 and json.loads(capsys.readouterr().out)["cells"] == 2


def test_default_protocol_is_cross_drive_and_same_stays_available():
    """Issue 16: a spec that names no protocol tests on an independent drive of the unit."""
    s = spec()
    assert s.protocols == ("cross-drive",) and {c.protocol for c in expand(s)} == {"cross-drive"}
    assert spec(protocols=["same"]).protocols == ("same",)
    from accelcal.evaluate.stress.grid import drive_keys
    cells = expand(spec(scenarios=["brake"], seeds=[0, 3]))
    # the cross-drive cell reads its training drive and its test drive (seed + drive_offset)
    assert drive_keys(cells[0], spec(scenarios=["brake"], seeds=[0, 3])) == [("brake", 0), ("brake", 1000)]
    assert drive_keys(expand(spec(protocols=["same"]))[0], spec(protocols=["same"])) == [("brake", 0)]


def test_repeat_is_seeds_n_and_is_validated(tmp_path, capsys):
    assert spec_from_mapping({**{k: v for k, v in BASE.items() if k != "seeds"}, "repeat": 3}).hash == \
        spec(seeds=3).hash
    for bad in (0, -2, True, "3"):
        with pytest.raises(BadInput) as exc:
            spec_from_mapping({**{k: v for k, v in BASE.items() if k != "seeds"}, "repeat": bad})
        assert exc.value.field == "repeat"
    with pytest.raises(BadInput) as exc:
        spec(repeat=2)   # seeds and repeat both given
    assert exc.value.field == "repeat"
    # repeat = 0 in a file: exit 2, one line naming the file and the key, nothing written
    p = _write(tmp_path, GOOD.replace("seeds = 2", "repeat = 0"))
    out = tmp_path / "out"
    assert main(["stress", str(p), "--out", str(out), "--backend", "inline"]) == 2
    err = capsys.readouterr().err
    assert "s.toml" in err and "repeat" in err and len(err.strip().splitlines()) == 1 and not out.exists()
    # --repeat on the command line replaces the file's seeds
    p = _write(tmp_path, GOOD, "good.toml")
    assert main(["stress", str(p), "--repeat", "3", "--out", str(out), "--backend", "inline", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["cells"] == 2 * 3


def test_drive_offset_must_not_map_a_repeat_onto_another():
    with pytest.raises(BadInput) as exc:
        spec(seeds=[0, 5], drive_offset=5)   # seed 0's test drive would be seed 5's training drive
    assert exc.value.field == "drive_offset"
    assert spec(seeds=[0, 5], drive_offset=6).drive_offset == 6
    assert spec(seeds=[0, 5], drive_offset=5, protocols=["same"]).drive_offset == 5   # unused there
