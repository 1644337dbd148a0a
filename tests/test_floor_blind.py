"""floor_blind: the unit's true parameters with the training drives' turn-on bias (issue 26, item 4)."""
from __future__ import annotations

import numpy as np
import pytest

from accelcal.calib.api import calibrate
from accelcal.core.vocab import AXES
from accelcal.evaluate.oracle import blind_unit, oracle_floor
from accelcal.sim.pipeline import generate_drive

#: every deterministic term but the biases off, so the unit's inverse is a(raw) - bias - turn_on
#: and floor_blind has a closed form from the drives' own metadata
BIAS_ONLY = {f"{s}.enabled": False for s in ("scale", "misalignment", "temperature", "vibration")}


@pytest.fixture(scope="module")
def drives():
    kw = dict(sensor="consumer", sensor_overrides=BIAS_ONLY, truth="kinematic", duration=20.0, unit_seed=3)
    return [generate_drive("accel-brake", seed=s, **kw) for s in (0, 1, 2)]


def test_closed_form_on_a_bias_only_unit(drives):
    train, test = drives[:2], drives[2]
    rep = calibrate(train, trainers="linear", axes="xyz", test=[test], floor=oracle_floor)
    real = {k: np.asarray(test.meta["sensor"]["realized"][k]) for k in ("bias", "turn_on")}
    mean_turn_on = np.mean([d.meta["sensor"]["realized"]["turn_on"] for d in train], axis=0)
    # the turn-on biases of the power-ups differ: the blind floor is not the static one
    assert np.max(np.abs(mean_turn_on - real["turn_on"])) > 1e-3
    for i, ax in enumerate(AXES):
        row = rep.row("linear", ax)
        err_blind = test[f"f_band_{ax}"] - (test[f"a_raw_{ax}"] - real["bias"][i] - mean_turn_on[i])
        err_static = test[f"f_band_{ax}"] - (test[f"a_raw_{ax}"] - real["bias"][i] - real["turn_on"][i])
        assert row["floor_blind"] == pytest.approx(np.sqrt(np.mean(err_blind ** 2)), rel=1e-9)
        assert row["floor_static"] == pytest.approx(np.sqrt(np.mean(err_static ** 2)), rel=1e-9)
        assert row["raw_beats_floor_blind"] == (row["raw_rmse"] < row["floor_blind"])


def test_one_power_up_makes_the_blind_floor_the_static_one(drives):
    rep = calibrate([drives[0]], trainers="linear", axes="x", floor=oracle_floor)
    row = rep.row("linear", "x")
    assert row["floor_blind"] == pytest.approx(row["floor_static"], rel=1e-12)
    assert "floor_bl" in rep.table()


def test_another_unit_has_no_blind_floor(drives):
    other = generate_drive("accel-brake", sensor="consumer", sensor_overrides=BIAS_ONLY, truth="kinematic",
                           duration=20.0, seed=5, unit_seed=4)
    assert blind_unit(other.meta["sensor"], [d.meta["sensor"] for d in drives]) is None
    rep = calibrate(drives[:1], trainers="linear", axes="x", test=[other], floor=oracle_floor, allow_other_unit=True)
    row = rep.row("linear", "x")
    assert row["floor_blind"] is None and row["raw_beats_floor_blind"] is None and row["floor_static"] is not None
