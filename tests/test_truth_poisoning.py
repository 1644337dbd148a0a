"""The calibrator reads no truth (issue 35): every truth column and every realized parameter of a
simulated drive pair set to NaN (the scoring truth to other finite values: it must be finite to be
scored, and a fit that read it would move), and every calibrate output but the scores against the
truth and the floors stays bit for bit: each trainer's predictions, parameters, bands, stop
reasons, iterations and per-drive offsets, every ``apply`` output and every online estimate. NaN
propagates, so any read of the poisoned part would show. The poisoned run has no floors (the oracle
reads the realized parameters by design and refuses NaN ones). The truth part is
:data:`accelcal.core.record.TRUTH_COLUMNS` and :data:`accelcal.core.record.TRUTH_META`, the same
lists :func:`accelcal.core.record.calib_view` strips. Short drives and few epochs: it runs in
``make test``."""
from __future__ import annotations

import numpy as np
import pytest

import poisoncase
from accelcal.calib.api import apply, calibrate
from accelcal.core.drive import Drive
from accelcal.evaluate.oracle import oracle_floor
from accelcal.sim.pipeline import generate_drive

TRAINERS = ("lm", "gn", "gd", "adam", "linear", "fir", "none")
OPTIONS = {"lm": {"epochs": 8}, "gn": {"epochs": 4}, "gd": {"epochs": 5}, "adam": {"epochs": 5}}
#: a row's scores against the truth and what follows from them (the floors among them); the rest of
#: the row (iterations, stop reason, band width, envelope, ...) must not move
SCORES = {"rmse", "raw_rmse", "rmse_in_envelope", "rmse_out_of_envelope", "reduction_pct", "max_error",
          "coverage_2sigma", "floor_static", "floor_filtered",
          "floor_blind", "raw_beats_floor_blind", "beats_floor", "truth_rms", "noise_rms", "noise_source",
          "unexcited", "seconds"}
#: report info keys that are scores, floors or wall time
INFO_SCORES = {"floor", "wall_s"}
#: preset with a gyro (levelling, the gyro's standstill test) and one without
PRESETS = ("consumer", "paper")


def poisoned(d: Drive, scored: tuple[str, ...], rng) -> Drive:
    """``d`` with its truth columns NaN (``scored``, the scoring truth: other finite values) and every
    :data:`TRUTH_META` entry of its metadata NaN (tests/poisoncase.py)."""
    out = poisoncase.poisoned(d, scored, rng)
    hit, found = poisoncase.poisoned.last
    assert {"f_true_x", "a_kin_x", "w_true_x", "temp_true", "v", "qw", "a_band_x"} <= set(hit)
    assert len(found) >= 10, found
    return out


_same, _model_state = poisoncase.same, poisoncase.model_state


def _run(train, test, *, level: str, online: str, floor=oracle_floor):
    return calibrate(train, test=test, trainers=TRAINERS, reference="encoder", level=level, axes="x", hidden=(3,),
                     seed=0, floor=floor, turn_on_sigma=0.01, online=online, options=OPTIONS)


#: (preset, level, the calibration's online protocol): the encoder reference plain and levelled by the
#: gyro, with each online estimator once; apply runs every online protocol on every case
#: ``pair``: trained on the first drive, tested on the second; ``both``: trained on both (two power-ups:
#: the per-drive offsets are fitted) and tested on their last blocks
CASES = [("consumer", "none", "kalman", "both"), ("consumer", "gyro", "standstill", "pair"),
         ("paper", "none", "standstill", "both")]
#: one trainer of each model kind for apply (gn, gd and adam make the same kind of model as lm)
APPLIED = ("lm", "linear", "fir")


@pytest.fixture(scope="module")
def pairs():
    kw = dict(truth="kinematic", duration=25.0, unit_seed=3)
    return {p: [generate_drive("stop-and-go", seed=s, sensor=p, **kw) for s in (1, 2)] for p in PRESETS}


@pytest.mark.parametrize("preset,level,online,split", CASES)
def test_no_calibrate_apply_or_online_output_reads_the_truth(pairs, preset, level, online, split):
    first, test = pairs[preset]
    scored = ("f_band_x",) if level == "gyro" else ("a_band_x",)
    rng = np.random.default_rng(7)
    bad_first, bad_test = poisoned(first, scored, rng), poisoned(test, scored, rng)
    if split == "pair":
        clean = _run([first], [test], level=level, online=online)
        # the floors read the realized parameters by design (the oracle), and refuse NaN ones: off here
        dirty = _run([bad_first], [bad_test], level=level, online=online, floor=None)
    else:
        clean = _run([first, test], None, level=level, online=online)
        dirty = _run([bad_first, bad_test], None, level=level, online=online, floor=None)
        assert clean.info["power_ups"] == 2 and "drive_offsets" in clean.models["lm"].info
    # the scores did move (the poison reached what is scored), the rest did not
    assert clean.rows[0]["rmse"] != dirty.rows[0]["rmse"]
    assert clean.rows[0]["floor_static"] is not None and dirty.rows[0]["floor_static"] is None
    diff = _same([{k: v for k, v in r.items() if k not in SCORES} for r in clean.rows],
                 [{k: v for k, v in r.items() if k not in SCORES} for r in dirty.rows], "rows")
    diff += _same({k: v for k, v in clean.info.items() if k not in INFO_SCORES},
                  {k: v for k, v in dirty.info.items() if k not in INFO_SCORES}, "info")
    diff += _same(clean.test["predictions"], dirty.test["predictions"], "predictions")
    diff += _same(clean.test["reference"], dirty.test["reference"], "reference")
    for name in TRAINERS:
        diff += _same(_model_state(clean.models[name]), _model_state(dirty.models[name]), f"models/{name}")
    for name in APPLIED:
        for how in ("none", "standstill", "kalman"):
            # the clean fit on the clean drive against the poisoned fit on the poisoned drive
            diff += _same(apply(clean.models[name], test, online=how), apply(dirty.models[name], bad_test, online=how),
                          f"apply/{name}/{how}")
    assert not diff, "\n".join(diff[:40])
