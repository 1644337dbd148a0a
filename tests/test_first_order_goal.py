"""``--goal`` reaches the first-order trainers (issue 35): GD and Adam stop on the training MSE at the
point of the epoch where LM's trainlm test does (the top of the epoch, before its step).

A goal of 1e9 is met by any start, so every trainer stops by ``goal`` before its first step: 0 epochs
(``iterations``) and a record of the start's row alone, LM's own count for the same call. Before the
fix Adam's option was ``target_loss``, which ``--goal`` never set: it ran to ``max_fail``.
"""
import json

import pytest

from accelcal.calib.api import calibrate
from accelcal.calib.synthetic import synthetic_drive
from accelcal.cli import main

#: any start's training MSE (targets normalized to [-1, 1]) is below this
HUGE_GOAL = 1e9


@pytest.fixture(scope="module")
def drive_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("goal") / "drive.parquet"
    synthetic_drive(1500, seed=5).save(path)
    return path


def test_cli_goal_stops_adam_and_gd_as_lm(drive_file, capsys):
    rc = main(["calibrate", str(drive_file), "--trainer", "adam,gd,lm", "--goal", str(HUGE_GOAL), "--json"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    rows = {r["trainer"]: r for r in json.loads(out)["results"]}
    for name in ("adam", "gd", "lm"):
        assert rows[name]["stop_reason"] == "goal", (name, rows[name]["stop_reason"])
        assert rows[name]["iterations"] == rows["lm"]["iterations"] == 0, (name, rows[name]["iterations"])


def test_cli_goal_adam_alone(drive_file, capsys):
    rc = main(["calibrate", str(drive_file), "--trainer", "adam", "--goal", str(HUGE_GOAL), "--json"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    rows = json.loads(out)["results"]
    assert [r["axis"] for r in rows] == ["x", "y", "z"]     # the plain command's axes
    assert {(r["iterations"], r["stop_reason"]) for r in rows} == {(0, "goal")}


def test_api_goal_adam_and_default_unchanged(drive_file):
    from accelcal.core.drive import Drive

    d = Drive.load(drive_file)
    rep = calibrate([d], trainers="adam", options={"adam": {"goal": HUGE_GOAL}})
    model = rep.models["adam"]
    assert (model.iterations, model.stop_reason, len(model.record)) == (0, "goal", 1)
    assert (rep.rows[0]["iterations"], rep.rows[0]["stop_reason"]) == (0, "goal")
    # no goal: Adam trains past the start (the default goal 0 is never met by a noisy drive)
    rep = calibrate([d], trainers="adam", options={"adam": {"epochs": 5}})
    assert (rep.models["adam"].iterations, rep.models["adam"].stop_reason) == (5, "epochs")
