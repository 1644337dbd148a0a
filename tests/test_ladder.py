"""The ladder (issue 24): the nonlinear room and its white-noise yardstick against independent
measurements, a small ladder end to end through the CLI, and bad specs refused at the boundary."""
from __future__ import annotations

import json

import numpy as np
import pytest

from accelcal.cli import main
from accelcal.evaluate import ladder
from accelcal.sim.pipeline import generate_drive

ONLY_WHITE = {"bias.enabled": False, "scale.enabled": False, "misalignment.enabled": False, "flicker.enabled": False,
              "random_walk.enabled": False, "quantization.enabled": False, "temperature.enabled": False}


def test_white_rms_is_the_measured_white_noise_at_the_output():
    d = generate_drive("static", seed=3, sensor="consumer", sensor_overrides=ONLY_WHITE, truth="kinematic",
                       duration=120.0)
    from accelcal.sim.sensor.unit import SensorUnit
    want = ladder.white_rms(SensorUnit.from_dict(d.meta["sensor"]), d.meta["odr_hz"])
    got = (d.stack("a_raw") - d.stack("f_band"))[200:].std(axis=0)
    np.testing.assert_allclose(got, want, rtol=0.05)


def test_the_room_is_zero_for_a_linear_part_and_grows_with_the_nonlinearity():
    lin = {"scale.quadratic_3sigma_pct_fs": 0.0, "scale.cubic_3sigma_pct_fs": 0.0, "temperature.enabled": False}
    rooms = []
    for q in (0.0, 1.0, 2.0):
        d = generate_drive("accel-brake", seed=1, sensor="consumer", truth="kinematic", unit_seed=2, duration=30.0,
                           sensor_overrides={**lin, "output.range_g": 2.0, "scale.quadratic_pct_fs": q})
        room = ladder.nonlinear_room(d)
        rooms.append(np.asarray(room["rms"]))
    # a linear part: only the errors-in-variables attenuation of the fit is left, 1 % of the noise
    assert rooms[0].max() < 0.01 * min(room["white"])
    # the residual of a quadratic term about its best affine fit is linear in its coefficient
    # (to first order: the regressors carry the term too) on x, the one axis the drive moves
    np.testing.assert_allclose(rooms[2][0], 2 * rooms[1][0], rtol=2e-2)
    assert rooms[1][0] > 1e-3


SMALL = '''kind = "ladder"
name = "tiny"
sensor = "adxl355"
vary = "scale.quadratic_pct_fs"
rungs = [0.0, 4.0]
train = ["slalom", "accel-brake"]
test = "slalom"
seeds = 2
hidden = 3
axes = "y"
ratio_axis = "y"
duration = 20.0

[base]
"scale.quadratic_3sigma_pct_fs" = 0.0
"scale.cubic_3sigma_pct_fs" = 0.0
'''


def test_a_small_ladder_end_to_end(tmp_path, capsys):
    spec = tmp_path / "tiny.toml"
    spec.write_text(SMALL)
    out = tmp_path / "out"
    assert main(["ladder", str(spec), "--out", str(out), "--workers", "1", "--json", "--quiet",
                 "--presets", "adxl355,paper"]) == 0
    r = json.loads(capsys.readouterr()[0])
    assert {p.name for p in out.iterdir()} == {"ladder.json", "ladder.md", "ladder.png"}
    assert r["presets"] == ["adxl355", "paper"]
    paper = r["by_preset"]["paper"]
    assert [x["outside_datasheet"] for x in paper["rungs"]] == [False, True]          # 4 % FS vs 0.3 % FS
    lo, hi = r["by_preset"]["adxl355"]["rungs"]
    assert 0.95 <= lo["lm_over_fir"] <= 1.05 and lo["room"] < 0.05       # nothing to learn: a tie
    assert hi["lm_over_fir"] < 0.8 and hi["room"] > 1.0                 # 4 % FS on +-2 g: LM learns it
    assert r["crossover_line"].startswith("crossover adxl355") and "\ncrossover paper" in r["crossover_line"]
    assert not lo["outside_datasheet"] and hi["outside_datasheet"]       # 4 % FS against 0.1 % FS
    full = json.loads((out / "ladder.json").read_text())
    assert len(full["cells"]) == 8 and {c["sensor"] for c in full["cells"]} == {"adxl355", "paper"}
    # a second run into the same folder does not overwrite without --force
    assert main(["ladder", str(spec), "--out", str(out), "--workers", "1", "--quiet"]) == 2


@pytest.mark.parametrize("edit,key", [
    (("rungs = [0.0, 4.0]", "rungs = [4.0, 0.0]"), "rungs"),
    (("vary = \"scale.quadratic_pct_fs\"", "vary = \"scale.quadratic_pct\""), "vary"),
    (("seeds = 2", "seeds = 1"), "seeds"),
    (("hidden = 3", "hidden = 3\ncolour = 1"), "colour"),
    (("kind = \"ladder\"", "kind = \"sweep\""), "kind"),
    (("axes = \"y\"\n", "axes = \"yy\"\n"), "axes"),
])
def test_bad_ladder_specs_exit_2(tmp_path, capsys, edit, key):
    spec = tmp_path / "bad.toml"
    spec.write_text(SMALL.replace(*edit))
    assert main(["ladder", str(spec), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = [x for x in capsys.readouterr()[1].strip().splitlines() if x]
    assert len(err) == 1 and key in err[0] and "bad.toml" in err[0], err
    assert not (tmp_path / "o").exists()


def test_sweeps_lists_the_shipped_ladders_apart(capsys):
    assert main(["sweeps", "--json"]) == 0
    r = json.loads(capsys.readouterr()[0])
    assert {s["name"] for s in r["ladders"]} >= {"nonlinearity-ladder", "temperature-ladder"}
    assert not {s["name"] for s in r["sweeps"]} & {"nonlinearity-ladder", "temperature-ladder"}
    for name in ("nonlinearity-ladder", "temperature-ladder"):
        assert ladder.load_ladder(name).seeds == 10


def _cells(rung, ratios, sensor=None):
    """Synthetic cells: per seed one axis with LM / fir = the given ratio, room = rung."""
    return [{"rung": rung, "seed": s, "room": {"ratio": [rung, rung, None]}, "temp_span_c": 0.0,
             "axes": [{"axis": "x", "lm": r, "fir": 1.0, "unexcited": False}],
             **({"sensor": sensor} if sensor else {})} for s, r in enumerate(ratios)]


def _spec(tmp_path, rungs="[0.0, 1.0, 2.0, 3.0]"):
    spec_path = tmp_path / "tiny.toml"
    spec_path.write_text(SMALL.replace("rungs = [0.0, 4.0]", f"rungs = {rungs}"))
    return ladder.load_ladder(str(spec_path))


FLAT = [1.0, 1.01, 0.99, 1.0, 1.02, 0.98, 1.0, 1.01, 0.99, 1.0]


def _around(m, spread=0.02):
    return [m * (1 + spread * k) for k in (-1.0, 0.5, 0.0, 1.0, -0.5, 0.2, -0.2, 0.8, -0.8, 0.0)]


def test_the_crossover_is_corrected_for_the_rungs_and_must_hold_to_the_top(tmp_path):
    spec = _spec(tmp_path)
    # rungs 1-3 each just below the tie: every CI lies below 1 (one-sided p 0.018 each), which the
    # uncorrected rule takes at rung 1; Holm over four rungs compares the smallest with 0.05/4 and stops
    weak = _around(0.98, 0.04)
    r = ladder.summarize(spec, _cells(0.0, FLAT) + _cells(1.0, weak) + _cells(2.0, weak) + _cells(3.0, weak))
    r = r["by_preset"]["adxl355"]
    assert all(x["ci95"][1] < 1.0 and 0.0125 < x["p"] < 0.025 for x in r["rungs"][1:])
    assert r["first_ci_below_1"]["rung"] == 1.0
    assert r["crossover"] is None and r["holm"] == {"alpha": 0.05, "m": 4, "rejected": []}
    # rung 1 short of it, rungs 2 and 3 far below: the crossover is rung 2
    cells = (_cells(0.0, FLAT) + _cells(1.0, _around(0.985, 0.04)) + _cells(2.0, _around(0.8))
             + _cells(3.0, _around(0.5)))
    r = ladder.summarize(spec, cells)["by_preset"]["adxl355"]
    assert r["crossover"]["rung"] == 2.0 and r["crossover"]["room"] == 2.0 and r["crossover"]["p_holm"] < 0.05
    assert r["holm"]["rejected"] == [2.0, 3.0] and not r["rungs"][1]["holm_reject"]
    assert r["trend"]["verdict"] == "decreasing"
    # a significant rung below one that is not: no crossover from it, and none when the top fails
    gap = ladder.summarize(spec, _cells(0.0, FLAT) + _cells(1.0, _around(0.5)) + _cells(2.0, FLAT)
                           + _cells(3.0, _around(0.5)))["by_preset"]["adxl355"]
    assert gap["crossover"]["rung"] == 3.0 and gap["holm"]["rejected"] == [1.0, 3.0]
    assert gap["trend"]["verdict"] == "non-monotone"
    none = ladder.summarize(spec, _cells(0.0, FLAT) + _cells(1.0, _around(0.5)) + _cells(2.0, _around(0.5))
                            + _cells(3.0, FLAT))["by_preset"]["adxl355"]
    assert none["crossover"] is None


def test_the_json_carries_each_preset_its_crossover_trend_and_datasheet_flags(tmp_path):
    spec = _spec(tmp_path, "[0.0, 0.1, 0.2]")
    cells = []
    for p in ("adxl355", "paper"):
        cells += _cells(0.0, FLAT, p) + _cells(0.1, _around(0.9), p) + _cells(0.2, _around(0.7), p)
    r = ladder.summarize(spec, cells, ("adxl355", "paper"))
    assert r["presets"] == ["adxl355", "paper"] and set(r["by_preset"]) == {"adxl355", "paper"}
    for p, flags in (("adxl355", [False, False, True]), ("paper", [False, False, False])):   # 0.1 vs 0.3 % FS
        b = r["by_preset"][p]
        assert set(b) >= {"sensor", "rungs", "crossover", "first_ci_below_1", "holm", "trend", "datasheet"}
        assert b["sensor"] == p and b["crossover"]["rung"] == 0.1
        assert b["trend"]["verdict"] in ("decreasing", "increasing", "no trend", "non-monotone")
        assert {"verdict", "kendall_tau", "p"} <= set(b["trend"])
        assert [x["outside_datasheet"] for x in b["rungs"]] == flags
        for x in b["rungs"]:
            assert {"p", "p_wilcoxon", "p_holm", "holm_reject", "outside_datasheet", "log_mean"} <= set(x)
    line = ladder.crossover_line(r)
    assert line.count("\n") == 1 and "crossover paper:" in line and "trend" in line
    md = ladder.report_markdown(r)
    assert "## `adxl355`" in md and "## `paper`" in md and "| 0.2 † |" in md
    json.dumps(r)                          # plain JSON throughout


@pytest.mark.parametrize("presets,word", [("nosuch", "nosuch"), ("adxl355,adxl355", "distinct"), (",", "distinct")])
def test_bad_presets_exit_2(tmp_path, capsys, presets, word):
    spec = tmp_path / "tiny.toml"
    spec.write_text(SMALL)
    assert main(["ladder", str(spec), "--out", str(tmp_path / "o"), "--presets", presets, "--quiet"]) == 2
    err = [x for x in capsys.readouterr()[1].strip().splitlines() if x]
    assert len(err) == 1 and "--presets" in err[0] and word in err[0], err
    assert not (tmp_path / "o").exists()


def test_all_presets_are_the_shipped_ones_with_a_nonlinear_term(tmp_path):
    spec = _spec(tmp_path)
    assert ladder.resolve_presets(spec, "all") == ladder.nonlinear_presets()
    assert ladder.resolve_presets(spec, None) == ("adxl355",)
    assert ladder.resolve_presets(spec, "paper, consumer") == ("paper", "consumer")
