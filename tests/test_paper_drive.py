"""The `stop-and-go` paper drive: seeded varied cycles whose test drive is not a repeat of the training
drive; bit-identical reruns and cache entries like every scenario (tests/test_scenario_drive.py,
tests/test_cache.py)."""
from __future__ import annotations

import numpy as np
import pytest

from accelcal.cli import main
from accelcal.core.cache import Cache
from accelcal.core.errors import BadInput
from accelcal.sim.path import manoeuvres
from accelcal.sim.pipeline import generate_drive
from accelcal.sim.path.scenario import load_scenario, reference_path


def _levels(ref):
    return np.array([e["level"] for e in ref.meta["events"] if e["kind"] in ("accelerate", "brake")])


def test_the_scenario_file_and_its_ranges():
    spec = load_scenario("stop-and-go")
    assert spec.manoeuvre == "stop-and-go" and spec.duration == 180.0
    p = manoeuvres.DEFAULTS["stop-and-go"]
    for seed in (0, 1, 7):
        ref = reference_path("stop-and-go", seed=seed)
        a = np.diff(ref.speed) / np.diff(ref.t)
        assert ref.speed.min() >= 0 and ref.speed.max() <= p["v_max"] + 1e-9
        assert a.max() <= p["accel_max"] + 1e-6 and a.min() >= -p["decel_max"] - 1e-6
        ev = ref.meta["events"]
        assert sum(e["kind"] == "stop" for e in ev) >= 2 and len(_levels(ref)) >= 10
        assert ref.meta["seed"] == seed


def test_the_test_drive_is_not_a_repeat_of_the_training_drive():
    """The accel-brake drive repeats one cycle (90 % of its test truth on 3.5, -5 and 0 m/s^2); here every
    phase has its own level, and no level of the test drive occurs in the training drive."""
    train, test = reference_path("stop-and-go", seed=0), reference_path("stop-and-go", seed=1000)
    lt, le = _levels(train), _levels(test)
    assert len(np.unique(np.round(le, 3))) == len(le)               # no two phases alike
    assert np.min(np.abs(le[:, None] - lt[None, :])) > 1e-6
    a = np.round(np.diff(test.speed) / np.diff(test.t), 2)
    _, counts = np.unique(a, return_counts=True)
    assert np.sort(counts)[-3:].sum() / len(a) < 0.6                # accel-brake: 0.9


def test_same_seed_bit_identical_other_seed_differs(tmp_path):
    out = {}
    for tag, seed in (("a", 0), ("b", 0), ("c", 1)):
        out[tag] = tmp_path / f"{tag}.parquet"
        assert main(["drive", "--scenario", "stop-and-go", "--seed", str(seed), "--duration", "20",
                     "--sensor", "paper", "--out", str(out[tag])]) == 0
    assert out["a"].read_bytes() == out["b"].read_bytes() != out["c"].read_bytes()
    a, c = reference_path("stop-and-go", seed=0, duration=20.0), reference_path("stop-and-go", seed=1, duration=20.0)
    assert not np.array_equal(a.x, c.x)           # the path itself differs, not only the noise


def test_cached_and_uncached_drives_are_bit_identical(tmp_path):
    c = Cache(tmp_path)
    kw = {"sensor": "paper", "seed": 4, "unit_seed": 4, "duration": 30.0}
    drives = [generate_drive("stop-and-go", cache=c, **kw) for _ in range(2)] + [generate_drive("stop-and-go", **kw)]
    assert c.hits >= 1 and c.misses >= 1
    for col in ("x", "v", "a_kin_x", "a_raw_x"):
        assert drives[0][col].tobytes() == drives[1][col].tobytes() == drives[2][col].tobytes()
    other = reference_path("stop-and-go", seed=5, duration=30.0, cache=c)     # the seed is in the key
    assert other.x.tobytes() != reference_path("stop-and-go", seed=4, duration=30.0, cache=c).x.tobytes()


def test_dynamic_car_brakes_without_locking_a_wheel():
    """Seed 0 brakes at 6.97 m/s^2 once; a locked wheel would chatter to ~-10.7 (scenarios/brake.toml)."""
    d = generate_drive("stop-and-go", sensor="paper", truth="dynamic", seed=0)
    assert d["a_kin_x"].min() > -7.6 and d["a_kin_x"].max() < 3.8


@pytest.mark.parametrize("params, field", [
    ({"v_min": 20.0, "v_max": 10.0}, "params.v_min"), ({"stop_prob": 1.5}, "params.stop_prob"),
    ({"accel_min": 0.0}, "params"), ({"decel_max": -1.0}, "params.decel_max"), ({"nope": 1.0}, "params.nope"),
])
def test_bad_parameters_are_bad_input(params, field):
    with pytest.raises(BadInput) as exc:
        manoeuvres.build("stop-and-go", 30.0, params, seed=0)
    assert exc.value.field == field
