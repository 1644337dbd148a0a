"""The content-addressed cache: hits, misses, corrupt and stale entries, atomic writes."""
from __future__ import annotations

import json

import numpy as np
import pytest

import accelcal.core.cache as cache_mod
from accelcal.core.cache import Cache
from accelcal.sim.path.scenario import reference_path


def _builder(counter, value=1.0):
    def build():
        counter.append(1)
        return {"a": np.arange(5, dtype=np.float64) * value, "b": np.array([1, 2], dtype=np.int64)}, \
            {"note": "x", "n": [1, 2.5]}
    return build


def test_miss_then_hit(tmp_path):
    c, calls = Cache(tmp_path), []
    a1, m1 = c.get_or_build("k", {"seed": 1}, _builder(calls))
    a2, m2 = c.get_or_build("k", {"seed": 1}, _builder(calls))
    assert len(calls) == 1 and (c.hits, c.misses) == (1, 1)
    assert a1.keys() == a2.keys() and all(a1[k].tobytes() == a2[k].tobytes() for k in a1)
    assert a2["b"].dtype == np.int64 and m1 == m2 == {"note": "x", "n": [1, 2.5]}


def test_key_and_software_version_address_entries(tmp_path, monkeypatch):
    c, calls = Cache(tmp_path), []
    c.get_or_build("k", {"seed": 1}, _builder(calls))
    c.get_or_build("k", {"seed": 2}, _builder(calls))
    c.get_or_build("other", {"seed": 1}, _builder(calls))
    assert len(calls) == 3
    assert c.address("k", {"a": 1, "b": 2}) == c.address("k", {"b": 2, "a": 1})  # canonical JSON
    monkeypatch.setattr(cache_mod, "__version__", "99.0")
    c.get_or_build("k", {"seed": 1}, _builder(calls))
    assert len(calls) == 4


def test_default_root_is_documented_env_var(tmp_path, monkeypatch):
    monkeypatch.setenv("ACCELCAL_CACHE", str(tmp_path / "here"))
    assert Cache().root == tmp_path / "here"
    monkeypatch.delenv("ACCELCAL_CACHE")
    assert str(Cache().root).endswith(".cache/accelcal")


@pytest.mark.parametrize("damage", ["flip_npz", "truncate_npz", "delete_npz", "garbage_json", "stale_key",
                                    "stale_version", "json_not_object"])
def test_corrupt_or_stale_entries_are_reported_and_rebuilt(tmp_path, capsys, damage):
    c, calls = Cache(tmp_path), []
    key = {"seed": 7}
    c.get_or_build("k", key, _builder(calls))
    npz, js = c.paths("k", key)
    if damage == "flip_npz":
        b = bytearray(npz.read_bytes())
        b[len(b) // 2] ^= 0xFF
        npz.write_bytes(bytes(b))
    elif damage == "truncate_npz":
        npz.write_bytes(npz.read_bytes()[:40])
    elif damage == "delete_npz":
        npz.unlink()
    elif damage == "garbage_json":
        js.write_text("{not json")
    elif damage in ("stale_key", "stale_version"):
        head = json.loads(js.read_text())
        if damage == "stale_key":
            head["key"] = {"seed": 8}
        else:
            head["software_version"] = "0.0.0-old"
        js.write_text(json.dumps(head))
    elif damage == "json_not_object":
        js.write_text("[1, 2]")
    capsys.readouterr()
    arrays, meta = c.get_or_build("k", key, _builder(calls, value=2.0))
    err = capsys.readouterr().err
    assert len(calls) == 2, "a damaged entry must be rebuilt, never trusted"
    assert "rebuilding" in err and str(js) in err
    assert arrays["a"].tolist() == [0.0, 2.0, 4.0, 6.0, 8.0]  # the rebuilt data, not the damaged one
    # and the rebuilt entry is sound again
    c.get_or_build("k", key, _builder(calls))
    assert len(calls) == 2


def test_object_arrays_are_refused(tmp_path):
    with pytest.raises(TypeError, match="pickle"):
        Cache(tmp_path).get_or_build("k", {}, lambda: ({"o": np.array([{"a": 1}], dtype=object)}, {}))


def test_failed_build_leaves_nothing(tmp_path):
    def boom():
        raise RuntimeError("no")

    with pytest.raises(RuntimeError):
        Cache(tmp_path).get_or_build("k", {"x": 1}, boom)
    assert not [p for p in tmp_path.rglob("*") if p.is_file()]


def test_unwritable_cache_does_not_fail_the_run(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    arrays, _ = Cache(blocker / "sub").get_or_build("k", {}, _builder([]))
    assert arrays["a"].size == 5 and "continuing uncached" in capsys.readouterr().err


def test_reference_path_cold_and_warm_are_bit_identical(tmp_path):
    c = Cache(tmp_path)
    cold = reference_path("racetrack", seed=1, duration=3.0, cache=c)
    warm = reference_path("racetrack", seed=1, duration=3.0, cache=c)
    none = reference_path("racetrack", seed=1, duration=3.0)
    assert (c.hits, c.misses) == (1, 1)
    for k in ("t", "x", "y", "heading", "speed"):
        assert getattr(cold, k).tobytes() == getattr(warm, k).tobytes() == getattr(none, k).tobytes()
    assert cold.meta == warm.meta == none.meta
    reference_path("racetrack", seed=1, duration=4.0, cache=c)  # duration is in the key
    reference_path("racetrack", seed=2, duration=3.0, cache=c)  # seed is in the key
    assert c.misses == 3


def test_editing_the_scenario_file_invalidates(tmp_path, monkeypatch):
    d = tmp_path / "scen"
    d.mkdir()
    f = d / "loop.toml"
    f.write_text('description = "a"\nenv_id = "racetrack-v0"\n[ego]\npolicy = "continuous"\n'
                 'speed_profile = [[0.0, 8.0]]\n')
    monkeypatch.setenv("ACCELCAL_SCENARIOS", str(d))
    c = Cache(tmp_path / "cache")
    a = reference_path("loop", duration=2.0, cache=c)
    f.write_text(f.read_text().replace("8.0", "9.0"))
    b = reference_path("loop", duration=2.0, cache=c)
    assert c.misses == 2 and c.hits == 0
    assert b.speed.mean() > a.speed.mean()
