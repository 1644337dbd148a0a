"""`accelcal scenarios` lists every scenario `drive` accepts; `sensors --show NAME --si` prints SI units."""
from __future__ import annotations

import json
import math

import pytest

from accelcal.cli import main
from accelcal.sim.path import manoeuvres
from accelcal.sim.path import scenario


def _json(capsys, *argv):
    rc = main([*argv, "--json"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    return json.loads(out)


def test_scenarios_lists_every_name_drive_accepts(capsys):
    names = [r["name"] for r in _json(capsys, "scenarios")["scenarios"]]
    assert len(names) == len(set(names)) and names == sorted(names)
    assert set(manoeuvres.KINDS) <= set(names) and "lane-change" in names
    assert {s.name for s in scenario.list_scenarios()} <= set(names)
    row = next(r for r in _json(capsys, "scenarios")["scenarios"] if r["name"] == "lane-change")
    assert row["path"] is None and row["duration"] == 60.0 and "raised-cosine" in row["description"]


def test_sensors_show_si(capsys):
    si = _json(capsys, "sensors", "--show", "automotive", "--si")["si"]
    g0 = 9.80665
    assert si["noise"]["density"]["unit"] == "m/s^2/rtHz"
    assert si["noise"]["density"]["value"] == pytest.approx([80e-6 * g0] * 3)
    assert si["noise"]["density"]["preset"] == "[80.0, 80.0, 80.0] ug/rtHz"
    assert si["output"]["range"] == {"value": pytest.approx(8 * g0), "unit": "m/s^2", "preset": "8.0 g"}
    assert si["misalignment"]["mounting_3sigma"]["value"] == pytest.approx([math.radians(0.5)] * 3)
    assert si["scale"]["error_3sigma"]["value"] == pytest.approx([5000e-6] * 3)
    assert si["temperature"]["bias_3sigma"]["unit"] == "m/s^2/K"
    rc = main(["sensors", "--si"])
    assert rc == 2 and "--si needs --show" in capsys.readouterr().err
