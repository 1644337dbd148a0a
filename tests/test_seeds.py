"""The seed tree in the drive pipeline (accelcal.sim.seeds): drives of one unit share its
manufacturing draw and nothing random else; each drive is its own power cycle (turn-on bias),
noise and temperature unless the caller asks for the same one."""
from __future__ import annotations

import json

import numpy as np
import pytest

from accelcal.core.drive import Drive
from accelcal.core.errors import BadInput
from accelcal.sim import pipeline, seeds
from accelcal.sim.sensor import chain as sensor
from accelcal.sim.sensor import thermal
from accelcal.sim.pipeline import DEFAULT_TEMPERATURE, TemperatureProfile
from accelcal.sim.sensor.unit import SensorUnit


def residual(d: Drive) -> np.ndarray:
    """What is left of a_raw after undoing the deterministic terms with the true unit."""
    unit = SensorUnit.from_dict(d.meta["sensor"])
    return sensor.oracle_correct(unit, d.stack("a_raw"), d["temp_true"]) - d.stack("f_band")


def test_noise_of_two_scenarios_is_independent():
    """Issue 15: brake and slalom, consumer, seed 3, one unit; the old pipeline seeded noise from
    the seed alone (correlation 0.90 on z). Measured with 60 s drives: x -0.006, y -0.006, z 0.009
    (6000 rows, low-passed: one standard error is about 0.02 for independent noise)."""
    a = pipeline.generate_drive("brake", sensor="consumer", seed=3, duration=60.0)
    b = pipeline.generate_drive("slalom", sensor="consumer", seed=3, duration=60.0)
    assert a.meta["unit_seed"] == b.meta["unit_seed"] == 3
    ra, rb = residual(a), residual(b)
    n = min(len(ra), len(rb))
    corr = [np.corrcoef(ra[:n, j], rb[:n, j])[0, 1] for j in range(3)]
    assert max(abs(c) for c in corr) < 0.05, corr
    assert a.meta["power_up"] != b.meta["power_up"]


def test_drives_of_one_unit_share_its_parameters_not_its_turn_on():
    kw = dict(sensor="consumer", duration=2.0, unit_seed=5)
    d0 = pipeline.generate_drive("static", seed=0, **kw)
    d1 = pipeline.generate_drive("static", seed=1, **kw)
    r0, r1 = d0.meta["sensor"]["realized"], d1.meta["sensor"]["realized"]
    assert set(r0) == set(r1)
    for k in r0:
        if k != "turn_on":
            assert r0[k] == r1[k], k
    assert all(abs(x - y) > 1e-9 for x, y in zip(r0["turn_on"], r1["turn_on"]))
    # each drive is the power cycle the seed tree names, recorded in the metadata
    for d in (d0, d1):
        m = d.meta
        assert m["power_up"] == seeds.default_power_up(m["scenario"], m["seed"])
        assert m["seeds"] == seeds.record(5, "static", m["seed"], m["power_up"])
    # the same power cycle asked for explicitly: the same turn-on bias whatever the seed
    p0 = pipeline.generate_drive("static", seed=0, power_up=7, **kw)
    p1 = pipeline.generate_drive("static", seed=1, power_up=7, **kw)
    assert p0.meta["sensor"]["realized"] == p1.meta["sensor"]["realized"]
    assert p0.meta["sensor"]["realized"]["turn_on"] != r0["turn_on"]
    # and the other power cycle of the same seed: new turn-on, new noise
    p2 = pipeline.generate_drive("static", seed=0, power_up=8, **kw)
    assert p2.meta["sensor"]["realized"]["turn_on"] != p0.meta["sensor"]["realized"]["turn_on"]
    assert not np.array_equal(residual(p2), residual(p0))


def test_each_drive_draws_its_temperature_profile_within_the_spreads():
    kw = dict(sensor="consumer", duration=2.0)
    ds = [pipeline.generate_drive("static", seed=s, **kw) for s in range(4)]
    starts = [d.meta["temperature"]["start_c"] for d in ds]
    assert len(set(starts)) == 4
    nom = DEFAULT_TEMPERATURE
    for d in ds:
        t = d.meta["temperature"]
        assert t["nominal"] == json.loads(json.dumps(nom.to_dict()))
        assert abs(t["start_c"] - nom.start_c) <= nom.start_spread_c
        rise = (t["end_c"] - t["start_c"]) / (nom.end_c - nom.start_c)
        assert abs(rise - 1.0) <= nom.rise_spread and abs(t["tau_s"] / nom.tau_s - 1.0) <= nom.tau_spread
        # the die temperature is that profile at the output instants (temp is the part's reading of it)
        np.testing.assert_array_equal(d["temp_true"], thermal.warmup_profile(d["t"], t["start_c"], t["end_c"], t["tau_s"]))


def test_a_pinned_profile_is_used_exactly():
    prof = TemperatureProfile(start_c=10.0, end_c=30.0, tau_s=300.0).pinned()
    assert prof.exact and not DEFAULT_TEMPERATURE.exact
    d = pipeline.generate_drive("static", sensor="consumer", duration=2.0, seed=4, temperature=prof)
    np.testing.assert_array_equal(d["temp_true"], thermal.warmup_profile(d["t"], 10.0, 30.0, 300.0))
    t = d.meta["temperature"]
    assert (t["start_c"], t["end_c"], t["tau_s"]) == (10.0, 30.0, 300.0)
    # a profile with no rise stays constant however its start is drawn (end moves with start)
    flat = TemperatureProfile(start_c=25.0, end_c=25.0)
    d = pipeline.generate_drive("static", sensor="consumer", duration=2.0, seed=4, temperature=flat)
    assert np.ptp(d["temp_true"]) == 0.0 and d["temp_true"][0] != 25.0


@pytest.mark.parametrize("kw, field", [
    ({"start_spread_c": -1.0}, "start_spread_c"),
    ({"rise_spread": 1.0}, "rise_spread"),
    ({"tau_spread": float("nan")}, "tau_spread"),
])
def test_bad_temperature_spread_is_bad_input(kw, field):
    with pytest.raises(BadInput) as exc:
        TemperatureProfile(**kw)
    assert exc.value.field == field


def test_bad_power_up_is_bad_input():
    with pytest.raises(BadInput, match="power_up"):
        pipeline.generate_drive("static", duration=2.0, power_up=-1)


def test_cli_drive_power_up(tmp_path, capsys):
    from accelcal.cli import main

    out = tmp_path / "d.parquet"
    rc = main(["drive", "--scenario", "static", "--sensor", "consumer", "--duration", "2", "--seed", "1",
               "--power-up", "7", "--out", str(out), "--json"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    res = json.loads(cap.out)
    # the CLI's unit is unit 0 whatever --seed is (the API's generate_drive defaults it to seed)
    assert res["power_up"] == 7 and res["unit_seed"] == 0 and res["seed"] == 1
    m = Drive.load(out).meta
    assert m["power_up"] == 7 and m["seeds"]["power_up"] == 7 and m["seeds"]["scheme"] == seeds.SCHEME
