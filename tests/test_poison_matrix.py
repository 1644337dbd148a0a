"""No truth by accident (issue 37), over every shipped preset x every feature set x every protocol.

Issue 37: ``--features full+gyro`` on a part without a gyro read the true rate ``w_true_*``
silently; the poisoning tests (tests/test_no_peeking.py, tests/test_truth_poisoning.py) ran on parts
with a gyro only, so they could not see it. Here each case trains on one tiny drive (8 s) and tests
on another of the same unit, once clean and once with every truth column (but the training target
the call chose, ``reference="truth"``/``"kinematic"``, and the scoring truth, finite other values
with the encoder reference) and every realized parameter NaN (tests/poisoncase.py), and every
calibrate output (rows, info, predictions, the reference, each model's whole state) and every
``apply`` output under the case's online protocol must be bit for bit the same, the floors
apart (the oracle reads the realized parameters by design: off in the poisoned run) and, with the
encoder reference, the scores (their truth was changed on purpose). Where the part lacks the sensor
the case asks for (the gyro's features, ``--level gyro``), the case shows the refusal instead: a
BadInput naming the flag and the preset, clean and poisoned, and exit 2 with one line from the CLI.

Matrix: 7 presets x 5 feature sets x 12 protocols (3 references, the encoder also levelled by the
gyro, x 3 online estimators) = 420 cases, behind ``slow``; the fast suite runs a diagonal (every
preset, every feature set and every protocol at least once, refusals included) and every refusal.
"""
from __future__ import annotations

import itertools

import numpy as np
import pytest

import poisoncase
from accelcal.calib.api import apply, calibrate
from accelcal.calib.features import resolve
from accelcal.calib.protocol import truth_columns
from accelcal.cli import main
from accelcal.core import resources
from accelcal.core.errors import BadInput
from accelcal.evaluate.datasheet import drive_turn_on_sigma
from accelcal.evaluate.oracle import oracle_floor
from accelcal.sim.pipeline import generate_drive
from accelcal.sim.sensor.spec_file import load_spec

PRESETS = tuple(resources.presets("sensor"))
#: the shipped presets with a gyro (``[gyro] enabled``); the rest have no w_raw_* columns
GYRO = frozenset(p for p in PRESETS if load_spec(p).gyro.enabled)
#: the four presets and one custom set that reads every kind of input (delays, temperature, the gyro, n(k))
FEATURES = ("paper", "taps", "full", "full+gyro", "x:0,2;y:0;z:0,1;temp;gyro;noise")
#: (reference, level, online): every reference, the encoder also levelled by the gyro's pitch, under every
#: online estimator (kalman: the encoder's distance and, where the part has one, the gyro)
PROTOCOLS = tuple((ref, level, online) for ref, level in (("truth", "none"), ("kinematic", "none"),
                                                          ("encoder", "none"), ("encoder", "gyro"))
                  for online in ("none", "standstill", "kalman"))
#: one quick closed-form trainer of each kind and LM with few epochs
TRAINERS = ("lm", "linear", "fir")
OPTIONS = {"lm": {"epochs": 3}}
#: a row's floors and what follows from them (off in the poisoned run), and the scores (moved on purpose
#: where the scoring truth is not the training target)
FLOORS = {"floor_static", "floor_filtered", "floor_blind", "raw_beats_floor_blind", "beats_floor", "noise_rms",
          "noise_source", "unexcited"}
SCORES = FLOORS | {"rmse", "raw_rmse", "rmse_in_envelope", "rmse_out_of_envelope", "reduction_pct", "max_error", "coverage_2sigma", "truth_rms"}
ALL = list(itertools.product(PRESETS, FEATURES, PROTOCOLS))


def refused(preset: str, features: str, level: str) -> str | None:
    """The flag a case is refused by (the sensor it asks for is not on the part), else None."""
    if preset in GYRO:
        return None
    if resolve(features, ("x",)).gyro:
        return "--features"
    return "--level" if level == "gyro" else None


def _diagonal():
    """Every preset, feature set and protocol once at least, each case one that runs (the refused ones are
    cheap: :func:`test_every_refused_combination_is_refused` runs all of them); the gyro features and the
    levelling on parts with a gyro among them."""
    runs = [c for c in ALL if not refused(c[0], c[1], c[2][1])]
    out = []
    for i, protocol in enumerate(PROTOCOLS):     # the i-th protocol on the i-th preset, the i-th feature set
        k = i
        while True:
            preset, features = PRESETS[k % len(PRESETS)], FEATURES[k % len(FEATURES)]
            if (preset, features, protocol) in runs:
                break
            k += 1
        out.append((preset, features, protocol))
    return out


DIAGONAL = _diagonal()
REFUSED = [c for c in ALL if refused(c[0], c[1], c[2][1])]


def _axes(ref: str) -> str:
    return "x" if ref == "encoder" else "xyz"     # the encoder measures the longitudinal axis only


@pytest.fixture(scope="module")
def units():
    """Per preset: a training drive and a test drive of one unit (8 s of stop-and-go: stops for the
    standstill estimator, the encoder moving for the Kalman filter)."""
    kw = dict(truth="kinematic", duration=8.0, unit_seed=3)
    return {p: [generate_drive("stop-and-go", seed=s, sensor=p, **kw) for s in (1, 2)] for p in PRESETS}


def _calibrate(train, test, features, ref, level, online, floor):
    axes = _axes(ref)
    # the datasheet's turn-on repeatability the drives' spec records (never the realized unit); a part with
    # the bias term off (ideal) gets a nominal one, which the online estimators need
    sigma = drive_turn_on_sigma(train, axes) or 0.01
    return calibrate(train, test=test, trainers=TRAINERS, reference=ref, level=level, features=features, axes=axes,
                     hidden=(3,), seed=0, floor=floor, turn_on_sigma=sigma, online=online, options=OPTIONS)


def _check_case(units, preset, features, protocol):
    ref, level, online = protocol
    first, test = units[preset]
    cols = truth_columns(ref, tuple(_axes(ref)), "band", [first, test], level=level)
    keep = tuple(c for c in cols.target if c in cols.truth)          # the training target, when it is truth
    scored = tuple(c for c in cols.truth if c not in keep)          # scored only: other finite values
    rng = np.random.default_rng(11)
    bad_first, bad_test = (poisoncase.poisoned(d, scored, rng, keep=keep) for d in (first, test))
    hit, found = poisoncase.poisoned.last
    assert {"w_true_x", "a_kin_x", "temp_true", "v"} - set(keep) <= set(hit) and ("sensor", "realized") in found
    flag = refused(preset, features, level)
    if flag is not None:
        for a, b in ((first, test), (bad_first, bad_test)):
            with pytest.raises(BadInput) as exc:
                _calibrate([a], [b], features, ref, level, online, None)
            msg = str(exc.value)
            assert exc.value.field == flag and f"the {preset} preset has no gyro" in msg and "\n" not in msg, msg
        return
    clean = _calibrate([first], [test], features, ref, level, online, oracle_floor)
    dirty = _calibrate([bad_first], [bad_test], features, ref, level, online, None)
    skip = SCORES if scored else FLOORS
    assert dirty.rows[0]["floor_static"] is None
    diff = poisoncase.same([{k: v for k, v in r.items() if k not in skip} for r in clean.rows],
                           [{k: v for k, v in r.items() if k not in skip} for r in dirty.rows], "rows")
    diff += poisoncase.same({k: v for k, v in clean.info.items() if k != "floor"},
                            {k: v for k, v in dirty.info.items() if k != "floor"}, "info")
    for key in ("predictions", "reference", *(() if scored else ("truth",))):
        diff += poisoncase.same(clean.test[key], dirty.test[key], key)
    for name in TRAINERS:
        diff += poisoncase.same(poisoncase.model_state(clean.models[name]),
                                poisoncase.model_state(dirty.models[name]), f"models/{name}")
        # the clean fit on the clean drive against the poisoned fit on the poisoned drive
        diff += poisoncase.same(apply(clean.models[name], test, online=online),
                                apply(dirty.models[name], bad_test, online=online), f"apply/{name}/{online}")
    assert not diff, "\n".join(diff[:40])


def _id(case):
    preset, features, (ref, level, online) = case
    return f"{preset}-{features}-{ref}{'+level' if level == 'gyro' else ''}-{online}"


def test_the_matrix_is_what_the_docstring_says():
    assert len(PRESETS) == 7 and GYRO == {"automotive", "consumer", "ideal", "iim42652", "tactical"}
    assert len(ALL) == 420
    assert {c[0] for c in DIAGONAL} == set(PRESETS) and {c[1] for c in DIAGONAL} == set(FEATURES)
    assert {c[2] for c in DIAGONAL} == set(PROTOCOLS)
    flags = {refused(p, f, lv) for p, f, (_, lv, _) in ALL}
    assert flags == {None, "--features", "--level"} and len(REFUSED) == 66, (flags, len(REFUSED))
    assert any(p in GYRO and resolve(f, ("x",)).gyro for p, f, _ in DIAGONAL)
    assert any(p in GYRO and lv == "gyro" for p, _, (_, lv, _) in DIAGONAL)


@pytest.mark.parametrize("case", DIAGONAL, ids=_id)
def test_no_output_reads_the_truth_diagonal(units, case):
    _check_case(units, *case)


@pytest.mark.slow
@pytest.mark.parametrize("case", [c for c in ALL if c not in DIAGONAL and c not in REFUSED], ids=_id)
def test_no_output_reads_the_truth_every_combination(units, case):
    _check_case(units, *case)


@pytest.mark.parametrize("case", REFUSED, ids=_id)
def test_every_refused_combination_is_refused(units, case):
    """Every case asking a part for a gyro it lacks (66 of 420: the gyro's features or --level gyro on
    adxl355 and paper) is refused before a fit, on the clean drives and on the poisoned ones: all of them."""
    _check_case(units, *case)


@pytest.fixture(scope="module")
def files(units, tmp_path_factory):
    root = tmp_path_factory.mktemp("poison")
    out = {}
    for p in sorted(set(PRESETS) - GYRO):
        out[p] = root / f"{p}.parquet"
        units[p][0].save(out[p])
    return out


#: what a user can ask of a part without a gyro that needs one, through the CLI, and the flag named
CLI_ASKS = [("calibrate", ["--features", "full+gyro"], "--features"),
            ("calibrate", ["--features", "x:0;y:0;z:0;gyro"], "--features"),
            ("calibrate", ["--reference", "encoder", "--level", "gyro"], "--level"),
            ("calibrate", ["--reference", "encoder", "--online", "kalman", "--features", "full+gyro"], "--features"),
            ("calibrate", ["--reference", "kinematic", "--online", "standstill", "--features", "gyro"], "--features"),
            ("demo", ["--features", "full+gyro"], "--features")]


@pytest.mark.parametrize("preset", ["adxl355", "paper"])
@pytest.mark.parametrize("command,args,flag", CLI_ASKS)
def test_the_cli_refuses_a_sensor_the_part_lacks(files, tmp_path, capsys, preset, command, args, flag):
    if command == "demo":     # refused before any drive is simulated, and before its folder is made
        argv = ["demo", "--sensor", preset, "--out", str(tmp_path / "demo"), "--repeats", "1", *args]
    else:
        argv = [command, str(files[preset]), "--trainer", "lm,linear", "--epochs", "2", *args]
    rc = main([*argv, "--quiet"])
    err = capsys.readouterr().err
    lines = [x for x in err.splitlines() if x.strip()]
    assert rc == 2 and len(lines) == 1, err
    assert flag in lines[0] and f"the {preset} preset" in lines[0] and "has no gyro" in lines[0], lines[0]
    assert not (tmp_path / "demo").exists()


def test_kalman_on_a_part_without_a_gyro_runs_without_one(units, monkeypatch):
    """The Kalman filter's gyro aiding reads the part's w_raw_* only: on a part without a gyro it runs with
    no turn terms (calib/bias_kalman.py, ``w = None``), never on w_true_* (the matrix shows the numbers;
    this shows what the filter was handed)."""
    from accelcal.calib import bias_kalman

    seen = []
    real = bias_kalman.estimate
    monkeypatch.setattr(bias_kalman, "estimate", lambda *a, **kw: seen.append(kw.get("w")) or real(*a, **kw))
    first, test = units["adxl355"]
    _calibrate([first], [test], "full", "encoder", "none", "kalman", None)
    assert seen and all(w is None for w in seen)
    seen.clear()
    first, test = units["consumer"]
    _calibrate([first], [test], "full", "encoder", "none", "kalman", None)
    assert seen and all(w is not None and np.array_equal(w, test.stack("w_raw")) for w in seen)


@pytest.mark.parametrize("preset", ["adxl355", "paper"])
def test_a_stress_spec_or_a_ladder_asking_a_part_for_a_gyro_exits_2(tmp_path, capsys, preset):
    """The sweeps check every sensor (and rung) against the features before a cell is simulated."""
    stress = tmp_path / "stress.toml"
    stress.write_text(f'name = "gyro"\nscenarios = ["brake"]\nsensors = ["consumer", "{preset}"]\nseeds = 1\n'
                      'trainers = ["linear"]\nduration = 5.0\nfeatures = "full+gyro"\n')
    ladder = tmp_path / "ladder.toml"
    ladder.write_text(resources.presets("sweep")["nonlinearity-ladder"].read_text()
                      .replace('sensor = "adxl355"', f'sensor = "{preset}"')
                      .replace('features = "taps"', 'features = "x:0,1;gyro"'))
    (tmp_path / "lad").mkdir()
    for argv, field in ((["stress", str(stress), "--out", str(tmp_path / "st")], "'features'"),
                        (["ladder", str(ladder), "--out", str(tmp_path / "lad")], "key 'features'")):
        rc = main([*argv, "--quiet"])
        err = capsys.readouterr().err
        lines = [x for x in err.splitlines() if x.strip()]
        assert rc == 2 and len(lines) == 1, err
        assert field in lines[0] and f"the {preset} preset" in lines[0] and "has no gyro" in lines[0], lines[0]
    assert not (tmp_path / "st").exists() and not any((tmp_path / "lad").iterdir())
