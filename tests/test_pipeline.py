"""generate_drive end to end, the truth cache, and `accelcal drive`."""
from __future__ import annotations

import json

import numpy as np
import pytest

from accelcal.core.drive import SIM_REQUIRED, Drive
from accelcal.core.errors import BadInput
from accelcal.sim import pipeline
from accelcal.sim.path import manoeuvres
from accelcal.sim.vehicle import truth


class CountingCache:
    """In-memory stand-in for accelcal.core.cache.Cache with the agreed get_or_build contract."""

    def __init__(self):
        self.store, self.builds, self.keys = {}, {}, []

    def get_or_build(self, kind, key, build):
        k = (kind, json.dumps(key, sort_keys=True))
        self.keys.append((kind, key))
        if k not in self.store:
            self.builds[kind] = self.builds.get(kind, 0) + 1
            arrays, meta = build()
            self.store[k] = ({n: np.array(a) for n, a in arrays.items()}, json.loads(json.dumps(meta)))
        arrays, meta = self.store[k]
        return {n: a.copy() for n, a in arrays.items()}, json.loads(json.dumps(meta))


@pytest.fixture(scope="module")
def skid():
    return pipeline.generate_drive("skidpad", sensor="automotive", duration=10.0, seed=3)


def test_drive_columns_rows_and_meta(skid):
    d = skid
    for c in SIM_REQUIRED + ("steer",):
        assert c in d.columns
    assert d.n == 1000 and d.rate_hz == pytest.approx(100.0)
    m = d.meta
    assert m["scenario"] == "skidpad" and m["seed"] == 3 and m["unit_seed"] == 3
    assert m["truth_mode"] == "kinematic" and m["physics_hz"] == 1000.0
    assert m["vehicle"]["model"] == "car" and len(m["vehicle"]["lever_arm"]) == 3
    assert m["encoder"]["ppr"] == 200 and m["encoder"]["method"] == "savgol"
    assert "realized" in m["sensor"]
    assert m["events"] == manoeuvres.build("skidpad", 10.0, {}, 3).meta["events"]
    # truth columns are the physics-rate truth at the output instants
    ref = manoeuvres.build("skidpad", 10.0, {}, 3)
    tr = truth.compute_truth(ref, "kinematic")
    idx = np.arange(9, 10000, 10)
    assert np.array_equal(d["f_true_y"], tr.f[idx, 1])
    assert np.array_equal(d["t"], tr.t[idx])
    assert np.allclose(d["a_kin_z"], 0.0, atol=1e-9)
    # the sensor corrupts the truth, but not by more than an automotive part plausibly does
    err = d.stack("a_raw") - d.stack("f_true")
    assert 1e-4 < np.abs(err).mean() < 2.0


def test_reruns_are_bit_identical_files(tmp_path, skid):
    again = pipeline.generate_drive("skidpad", sensor="automotive", duration=10.0, seed=3)
    a, b = tmp_path / "a.parquet", tmp_path / "b.parquet"
    Drive(dict(skid.columns), dict(skid.meta)).save(a)
    again.save(b)
    assert a.read_bytes() == b.read_bytes()
    loaded = Drive.load(a)
    assert np.array_equal(loaded["enc_counts"], skid["enc_counts"])


def test_unit_seed_changes_the_unit_not_the_truth(skid):
    other = pipeline.generate_drive("skidpad", sensor="automotive", duration=10.0, seed=3, unit_seed=4)
    assert np.array_equal(other["f_true_x"], skid["f_true_x"])
    assert other.meta["sensor"]["realized"] != skid.meta["sensor"]["realized"]
    assert not np.array_equal(other["a_raw_x"], skid["a_raw_x"])


@pytest.mark.parametrize("scenario", ["static", "slalom"])
def test_ideal_sensor_returns_the_truth_exactly(scenario):
    """The ideal preset has every term off and no filter: its output is the truth sampled at the
    output instants, bit for bit (it was allowed 0.05 m/s^2 before issue 15)."""
    d = pipeline.generate_drive(scenario, sensor="ideal", duration=5.0, seed=0)
    assert np.array_equal(d.stack("a_raw"), d.stack("f_true"))
    if scenario == "static":
        assert np.abs(d["f_true_z"] - 9.81).max() < 1e-6
    else:
        assert np.ptp(d["f_true_y"]) > 1.0  # a moving truth: a timing slip would show


def test_truth_cache_builds_once_per_path_and_mode():
    cache = CountingCache()
    a = pipeline.generate_drive("brake", sensor="automotive", seed=1, cache=cache)
    b = pipeline.generate_drive("brake", sensor="consumer", seed=1, cache=cache)
    truth_builds = [k for kind, k in cache.keys if kind == "truth"]
    assert len(truth_builds) == 2 and truth_builds[0] == truth_builds[1]
    assert cache.builds["truth"] == 1                        # MuJoCo ran once for both sensors
    pipeline.generate_drive("brake", sensor="automotive", seed=1, truth="dynamic", cache=cache)
    assert cache.builds["truth"] == 2                        # another mode is another entry
    assert np.array_equal(a["f_true_x"], b["f_true_x"])
    fresh = pipeline.generate_drive("brake", sensor="automotive", seed=1)
    assert np.array_equal(fresh["a_raw_x"], a["a_raw_x"])
    key = truth_builds[0]
    assert key["mode"] == "kinematic" and key["physics_hz"] == 1000.0 and "software_version" in key
    assert len(key["reference"]) == 64 and len(key["model_sha256"]) == 64


def test_reference_path_input_and_dynamic_mode():
    ref = manoeuvres.build("lane-change", 12.0, {}, 0)
    d = pipeline.generate_drive(ref, truth="dynamic", seed=0)
    assert d.meta["truth_mode"] == "dynamic"
    assert d.meta["tracking"]["lateral_rms"] < 0.3
    assert d.meta["scenario"] == "lane-change"


@pytest.mark.parametrize("kw, match", [
    ({"truth": "magic"}, "truth mode"),
    ({"seed": -1}, "seed"),
    ({"duration": float("nan")}, "duration"),
    ({"ppr": 0}, "pulses"),
    ({"sensor": "no-such-part"}, "no-such-part"),
])
def test_bad_arguments_are_bad_input(kw, match):
    with pytest.raises(BadInput, match=match):
        pipeline.generate_drive("static", **{"duration": 2.0, **kw})


def test_unknown_scenario_is_bad_input():
    with pytest.raises(BadInput, match="no-such-road"):
        pipeline.generate_drive("no-such-road")


def test_cli_drive_json(tmp_path, capsys):
    from accelcal.cli import main

    out = tmp_path / "d.parquet"
    rc = main(["drive", "--scenario", "brake", "--sensor", "automotive", "--truth", "kinematic",
               "--seed", "2", "--ppr", "1000", "--out", str(out), "--json"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    res = json.loads(cap.out)
    assert res["rows"] == Drive.load(out).n and res["seed"] == 2
    assert Drive.load(out).meta["encoder"]["ppr"] == 1000


@pytest.mark.parametrize("args, match", [
    (["--scenario", "nowhere"], "nowhere"),
    (["--scenario", "static", "--lever-arm", "1,2"], "lever-arm"),
    (["--scenario", "static", "--set", "noise.no_such_key=1"], "no_such_key"),
])
def test_cli_bad_input_exits_2(tmp_path, capsys, args, match):
    from accelcal.cli import main

    out = tmp_path / "d.parquet"
    rc = main(["drive", *args, "--duration", "2", "--out", str(out)])
    assert rc == 2
    assert match in capsys.readouterr().err
    assert not out.exists()


def test_cli_bad_out_suffix_exits_2(tmp_path, capsys):
    from accelcal.cli import main

    assert main(["drive", "--scenario", "static", "--out", str(tmp_path / "d.csv")]) == 2
    assert ".parquet" in capsys.readouterr().err


def test_cli_untrackable_dynamic_drive_exits_2(tmp_path, capsys):
    """A scenario file asking for 2.7 g on a 15 m circle: the dynamic car cannot follow it."""
    from accelcal.cli import main

    spec = tmp_path / "too-fast.toml"
    spec.write_text('description = "skidpad far beyond the friction limit"\nmanoeuvre = "skidpad"\n'
                    'duration = 8.0\n\n[params]\nradius = 15.0\nspeed = 20.0\n')
    out = tmp_path / "d.parquet"
    rc = main(["drive", "--scenario", str(spec), "--truth", "dynamic", "--out", str(out)])
    assert rc == 2
    assert "exceeds the bound" in capsys.readouterr().err
    assert not out.exists()
