"""Faults of `calibrate` and `apply` (issue 40): another unit's data applied without a word, flags that do
nothing in a combination, absurd turn-on sigmas, and messages that named the wrong cause. Every case
runs the CLI in-process and asserts its exit code, one line on stderr naming the flag, value or file,
and the md5 of every pre-existing file unchanged (nothing new either)."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from accelcal.cli import main
from accelcal.sim.pipeline import generate_drive
from faultcase import md5s, run_case


def _md5s(folder: Path) -> dict[str, str]:
    return md5s(folder, skip_cache=True)


@pytest.fixture(scope="module")
def ws(tmp_path_factory):
    """Two 20 s drives of consumer unit 1, one of paper unit 1, the first drive again at 200 Hz (the
    same unit, scenario, seed and power-up), and a model of the paper unit."""
    root = tmp_path_factory.mktemp("faults_calibrate")
    kw = dict(truth="kinematic", duration=20.0, unit_seed=1)
    generate_drive("slalom", seed=1, sensor="consumer", **kw).save(root / "a.parquet")
    generate_drive("slalom", seed=2, sensor="consumer", **kw).save(root / "b.parquet")
    generate_drive("slalom", seed=3, sensor="paper", **kw).save(root / "p.parquet")
    generate_drive("slalom", seed=1, sensor="consumer", sensor_overrides={"output.odr_hz": 200.0},
                   **kw).save(root / "fast.parquet")
    assert main(["calibrate", str(root / "p.parquet"), "--trainer", "linear", "--save", str(root / "paper.npz"),
                 "--quiet"]) == 0
    return root


def P(name):   # a path in the workspace, filled in per case
    return "{ws}/" + name


LIN = ["--trainer", "linear"]
#: (id, argv, exit code, what the one-line message must name)
CASES = [
    # another unit's data
    ("apply-other-unit", ["apply", P("paper.npz"), P("a.parquet"), "--out", P("c.parquet")], 2, "consumer unit 1"),
    ("apply-other-unit-names-model-unit", ["apply", P("paper.npz"), P("a.parquet"), "--out", P("c.parquet")], 2,
     "paper unit 1"),
    # flags that do nothing in the combination given
    ("encoder-ends-with-truth", ["calibrate", P("a.parquet"), *LIN, "--encoder-ends", "2"], 2, "--encoder-ends"),
    ("encoder-ends-with-kinematic", ["calibrate", P("a.parquet"), *LIN, "--reference", "kinematic",
                                     "--encoder-ends", "0"], 2, "--reference kinematic"),
    ("level-gyro-with-truth", ["calibrate", P("a.parquet"), *LIN, "--level", "gyro"], 2, "--level"),
    ("gravity-without-online", ["calibrate", P("a.parquet"), *LIN, "--gravity", "9.8"], 2, "--gravity 9.8"),
    ("gravity-out-of-range-first", ["calibrate", P("a.parquet"), *LIN, "--gravity", "3"], 2, "9.7-9.9"),
    ("allow-other-unit-without-test", ["calibrate", P("a.parquet"), *LIN, "--allow-other-unit"], 2,
     "--allow-other-unit"),
    ("allow-same-drive-without-test", ["calibrate", P("a.parquet"), *LIN, "--allow-same-drive"], 2,
     "--allow-same-drive"),
    ("seed-with-seeds", ["calibrate", P("a.parquet"), *LIN, "--seed", "3", "--seeds", "1,2"], 2, "--seed 3"),
    ("damping-without-lm", ["calibrate", P("a.parquet"), *LIN, "--damping", "marquardt"], 2, "--damping"),
    ("mu-without-lm", ["calibrate", P("a.parquet"), "--trainer", "linear,fir", "--mu", "0.1"], 2, "--mu"),
    ("epochs-without-network", ["calibrate", P("a.parquet"), *LIN, "--epochs", "5"], 2, "--epochs"),
    ("hidden-without-network", ["calibrate", P("a.parquet"), *LIN, "--hidden", "3"], 2, "--hidden"),
    ("no-drive-offsets-with-one-drive", ["calibrate", P("a.parquet"), *LIN, "--no-drive-offsets"], 2,
     "--no-drive-offsets"),
    # absurd values
    ("turn-on-sigma-huge", ["calibrate", P("a.parquet"), *LIN, "--turn-on-sigma", "1e9"], 2, "--turn-on-sigma"),
    ("turn-on-sigma-above-1g-per-axis", ["calibrate", P("a.parquet"), "--trainer", "linear", "--axes", "xy",
                                         "--turn-on-sigma", "0.01,20"], 2, "0.01,20"),
    # messages that name what is wrong
    ("encoder-ends-leave-too-few-rows", ["calibrate", P("a.parquet"), *LIN, "--reference", "encoder",
                                         "--encoder-ends", "20"], 2, "--encoder-ends 20 left out 2000 of the 2000"),
    ("encoder-ends-linear-needs-4", ["calibrate", P("a.parquet"), *LIN, "--reference", "encoder",
                                     "--encoder-ends", "20"], 2, "linear calibration's 4 coefficients"),
    ("test-drive-of-another-rate", ["calibrate", P("a.parquet"), *LIN, "--test", P("fast.parquet")], 2,
     "test drive is sampled at 200 Hz, the training drives at 100 Hz"),
]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_fault(ws, capsys, case):
    run_case(main, ws, capsys, case)


def test_apply_other_unit_when_allowed(ws, tmp_path, capsys):
    """--allow-other-unit applies it (the envelope warning and all) and says so in the JSON."""
    rc = main(["apply", str(ws / "paper.npz"), str(ws / "a.parquet"), "--out", str(tmp_path / "c.parquet"),
               "--allow-other-unit", "--json"])
    res = json.loads(capsys.readouterr()[0])
    assert rc == 0 and res["allow_other_unit"] and res["model_units"] == [["paper", 1]]


def test_apply_same_unit_is_applied_without_a_note(ws, tmp_path, capsys):
    assert main(["apply", str(ws / "paper.npz"), str(ws / "p.parquet"), "--out", str(tmp_path / "c.parquet"),
                 "--quiet"]) == 0
    assert "unit" not in capsys.readouterr()[1]


def test_apply_old_model_without_units_is_applied_with_a_note(ws, tmp_path, capsys):
    """A model file from before the unit was recorded: applied (it cannot be checked), one note saying so."""
    from accelcal.calib.model import CalibrationModel

    model = CalibrationModel.load(ws / "paper.npz")
    del model.info["units"]
    model.save(tmp_path / "old.npz")
    assert main(["apply", str(tmp_path / "old.npz"), str(ws / "a.parquet"), "--out", str(tmp_path / "c.parquet"),
                 "--quiet"]) == 0
    err = capsys.readouterr()[1]
    assert "does not record the sensor unit" in err and "old.npz" in err


def test_turn_on_sigma_none_with_one_drive_warns(ws, capsys):
    """One training drive and no turn-on figure: the band cannot carry a new power-up's offset; a warning
    on stderr and in the JSON info. The numbers are those of the call without the warning."""
    rc = main(["calibrate", str(ws / "a.parquet"), "--test", str(ws / "b.parquet"), "--trainer", "linear",
               "--turn-on-sigma", "none", "--json", "--quiet"])
    out, err = capsys.readouterr()
    res = json.loads(out)
    assert rc == 0 and "--turn-on-sigma" in err and "one training drive" in err
    assert "one power-up" in res["info"]["turn_on_warning"]
    rc = main(["calibrate", str(ws / "a.parquet"), str(ws / "b.parquet"), "--trainer", "linear",
               "--turn-on-sigma", "none", "--json", "--quiet"])
    out, err = capsys.readouterr()
    assert rc == 0 and "turn_on_warning" not in json.loads(out)["info"] and "warning" not in err


def test_encoder_ends_with_the_encoder_reference_still_runs(ws, capsys):
    assert main(["calibrate", str(ws / "a.parquet"), "--trainer", "linear", "--reference", "encoder",
                 "--encoder-ends", "2", "--quiet"]) == 0
