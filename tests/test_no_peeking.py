"""No calibrator peeks (issue 24): poison every column and metadata entry a calibrator must not read
(the true temperature, the kinematic acceleration, the true angular rate, the unit's realized
parameters, the truth that is neither the training target nor the scoring truth, and the pose, speed,
slip, grade and steering a car's sensors do not give) and see every
number of every trainer, offline and online, stay bit for bit. The floors read the true parameters by
design (the evaluation layer), so they are off here (``floor=None``)."""
from __future__ import annotations

import copy

import numpy as np
import pytest

from accelcal.calib.api import calibrate
from accelcal.core.drive import Drive
from accelcal.sim.pipeline import generate_drive

TRAINERS = ("lm", "gn", "gd", "adam", "linear", "fir")
SKIP = {"seconds"}        # wall time


@pytest.fixture(scope="module")
def drives():
    kw = dict(sensor="automotive", truth="dynamic", duration=25.0, unit_seed=2)
    return [generate_drive("stop-and-go", seed=s, **kw) for s in (1, 2)]


def _rows(train, test, timing, online):
    rep = calibrate(train, test=test, trainers=TRAINERS, axes="xyz", features="full", hidden=(3,), seed=0,
                    timing=timing, online=online, turn_on_sigma=0.01, floor=None,
                    options={"gd": {"epochs": 20}, "adam": {"epochs": 20}, "gn": {"epochs": 20}, "lm": {"epochs": 30}})
    return [{k: v for k, v in r.items() if k not in SKIP} for r in rep.rows]


def _poisoned(d: Drive, timing: str, rng) -> Drive:
    cols = dict(d.columns)
    other = "f_true" if timing == "band" else "f_band"       # the truth that is neither target nor score
    names = ["temp_true", "v", "x", "y", "z", "qw", "qx", "qy", "qz", "slip", "grade", "steer",
             *(f"{p}_{a}" for p in ("a_kin", "w_true", other, "a_band") for a in "xyz")]
    for c in names:
        if c in cols:
            cols[c] = rng.normal(size=len(cols[c])) * 1e3
    meta = copy.deepcopy(d.meta)
    real = meta["sensor"]["realized"]
    for k, v in real.items():
        real[k] = (np.asarray(v, dtype=float) * 0 + 7.0).tolist()
    return Drive(cols, meta, d.path)


@pytest.mark.slow
@pytest.mark.parametrize("timing,online", [("band", "none"), ("instant", "none"), ("band", "standstill"),
                                           ("band", "kalman")])
def test_nothing_a_calibrator_must_not_read_changes_a_number(drives, timing, online):
    rng = np.random.default_rng(0)
    train, test = [drives[0]], [drives[1]]
    clean = _rows(train, test, timing, online)
    dirty = _rows([_poisoned(d, timing, rng) for d in train], [_poisoned(d, timing, rng) for d in test], timing,
                  online)
    assert clean == dirty
