"""The gyroscope (issue 17): spec section, per-unit draw on its own seed streams, w_raw_* in the
drive, the ideal preset's exactness, the Allan read-off and full+gyro's use of w_raw."""
from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from accelcal.calib.features import resolve
from accelcal.cli import main
from accelcal.core.errors import BadInput
from accelcal.sim.sensor import allan
from accelcal.sim.sensor.noise import FLICKER_FLOOR
from accelcal.sim.pipeline import generate_drive
from accelcal.sim.sensor.spec_file import load_spec
from accelcal.sim.sensor.unit import SensorUnit

AX = "xyz"
#: sha256 of a_raw (float64, (n, 3) C order) of the consumer static drive below, computed on
#: 101773b, before the gyro existed: the gyro's streams must leave every accelerometer byte as it was.
A_RAW_SHA256_BEFORE_GYRO = "e24d71c7ad900fc8085e0e692cc21837e84f2f24a31298b6e29c0a187df2feff"
#: g-sensitivity and temperature off, so the static mean of w_raw - w_true is the bias alone.
BIAS_ONLY = {"gyro.g_sens_3sigma_dps_per_g": 0.0, "gyro.tc_bias_3sigma_dps_per_k": 0.0}


def _stack(drive, prefix):
    return np.stack([drive[f"{prefix}_{a}"] for a in AX], axis=1)


def test_a_raw_is_byte_identical_with_and_without_the_gyro():
    on = generate_drive("static", sensor="consumer", duration=20, seed=3)
    off = generate_drive("static", sensor="consumer", duration=20, seed=3, sensor_overrides={"gyro.enabled": False})
    other = generate_drive("static", sensor="consumer", duration=20, seed=3,
                           sensor_overrides={"gyro.density_mdps": 50.0, "gyro.bias_3sigma_dps": 5.0})
    assert not any(c.startswith("w_raw") for c in off.columns) and "gyro" not in off.meta["sensor"]
    a = _stack(on, "a_raw")
    assert hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest() == A_RAW_SHA256_BEFORE_GYRO
    for d in (off, other):
        assert _stack(d, "a_raw").tobytes() == a.tobytes()
        assert d.meta["sensor"]["realized"] == on.meta["sensor"]["realized"]
    assert not np.array_equal(_stack(other, "w_raw"), _stack(on, "w_raw"))


def test_consumer_drive_has_the_drawn_gyro_bias():
    d = generate_drive("static", sensor="consumer", duration=30, seed=4, sensor_overrides=BIAS_ONLY)
    g = d.meta["sensor"]["gyro"]["realized"]
    bias = np.add(g["bias"], g["turn_on"])
    err = (_stack(d, "w_raw") - _stack(d, "w_true")).mean(axis=0)
    # white noise averages to ~1e-5 rad/s over 30 s; the 1/f process (B = 10 deg/h = 4.8e-5 rad/s,
    # correlation times to 5000 s) wanders ~1e-4 rad/s at 1 sigma; the bias is up to 5.8e-3 (3 sigma)
    assert np.abs(err - bias).max() < 4e-4, (err, bias)
    assert np.abs(bias).max() > 2e-3  # the consumer zero-rate level: +-1 dps (3 sigma) = 5.8e-3 rad/s
    again = generate_drive("static", sensor="consumer", duration=30, seed=4, sensor_overrides=BIAS_ONLY)
    assert _stack(again, "w_raw").tobytes() == _stack(d, "w_raw").tobytes()


def test_ideal_gyro_is_the_truth_bit_for_bit():
    d = generate_drive("skidpad", sensor="ideal", duration=8, seed=1)
    assert np.abs(d["w_true_z"]).max() > 0.1
    for a in AX:
        assert np.array_equal(d[f"w_raw_{a}"], d[f"w_true_{a}"]), a


def test_gyro_unit_round_trips_and_bad_keys_exit_2():
    d = generate_drive("static", sensor="tactical", duration=2, seed=0)
    unit = SensorUnit.from_dict(d.meta["sensor"])
    assert unit.gyro is not None
    assert unit.to_dict()["gyro"] == d.meta["sensor"]["gyro"]
    for ov, key in (({"gyro.density_mdps": -1.0}, "gyro.density_mdps"),
                    ({"gyro.flicker_tau_max_s": 0.1}, "gyro.flicker_tau_max_s"),
                    ({"gyro.density_ug": 1.0}, "gyro.density_ug")):
        with pytest.raises(BadInput) as e:
            load_spec("consumer", ov)
        assert key in str(e.value)
    spec = load_spec("consumer", {"gyro.density_mdps": "0.0038 dps/rtHz"})
    assert spec.gyro.density_mdps == pytest.approx((3.8,) * 3)


def test_full_gyro_features_use_w_raw_when_present():
    d = generate_drive("skidpad", sensor="consumer", duration=6, seed=2)
    spec = resolve("full+gyro", ("x",))
    x = spec.matrix(d)
    assert np.array_equal(x[:, -3:], _stack(d, "w_raw"))
    bare = generate_drive("skidpad", sensor="paper", duration=6, seed=2)   # no gyro: refused, never the truth
    with pytest.raises(BadInput, match="paper preset has no gyro"):
        spec.matrix(bare)


def test_full_gyro_on_a_part_without_a_gyro_exits_2_naming_the_feature_and_the_preset(tmp_path, capsys):
    """Issue 37: full+gyro on adxl355 and paper read the true rate w_true_* silently; now exit 2, one line."""
    for preset in ("adxl355", "paper"):
        path = tmp_path / f"{preset}.parquet"
        generate_drive("skidpad", sensor=preset, duration=6, seed=2).save(path)
        rc = main(["calibrate", str(path), "--features", "full+gyro", "--trainer", "linear", "--quiet"])
        err = capsys.readouterr().err
        lines = [x for x in err.splitlines() if x.strip()]
        assert rc == 2 and len(lines) == 1, err
        assert "--features" in lines[0] and f"{preset} preset has no gyro" in lines[0], lines[0]


def test_allan_reports_gyro_nbk_short(capsys):
    """30 min consumer (--gyro-hours 0.5: the default record resolves K, 20.6 h): gyro N within 10 %
    of the configured model's read-off, B within 25 %, K within a factor 2 (the accelerometer's fast
    tolerances), in the same JSON shape under 'gyro'."""
    assert main(["allan", "--sensor", "consumer", "--hours", "0.5", "--gyro-hours", "0.5", "--seed", "11",
                 "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    g = res["gyro"]
    assert set(g["axes"]) == set(res["axes"]) and g["units"]["N"] == "rad/s/sqrt(Hz)"
    for ax, d in g["axes"].items():
        assert set(d) == set(res["axes"][ax])
        assert d["N"]["ratio"] == pytest.approx(1.0, abs=0.10), (ax, d["N"])
        assert d["B"]["ratio"] == pytest.approx(1.0, abs=0.25), (ax, d["B"])
        assert d["K"]["ratio"] == pytest.approx(1.0, abs=1.0), (ax, d["K"])
        # the configured read-off is that of the spec's own figures through the chain
        assert d["N"]["nominal"] == pytest.approx(3.8e-3 / 2 ** 0.5 * np.pi / 180, rel=1e-9)


def test_allan_file_reads_the_gyro_columns(tmp_path, capsys):
    """A saved static drive with w_raw_* is analysed as recorded: the same gyro estimates."""
    f = tmp_path / "static.parquet"
    assert main(["allan", "--sensor", "consumer", "--hours", "0.1", "--save", str(f), "--json"]) == 0
    sim = json.loads(capsys.readouterr().out)
    assert main(["allan", str(f), "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    for ax in AX:
        assert rec["gyro"]["axes"][ax]["N"]["estimated"] == pytest.approx(sim["gyro"]["axes"][ax]["N"]["estimated"],
                                                                         rel=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 3])
def test_allan_gyro_default_record_holds_10_percent(seed):
    """Done-when (issue 17): consumer gyro N, B and K within 10 % of configured, on the default gyro
    record (gyro_record: 20.6 h). Seeds 0-9 x 3 axes: K off by 2.9 % at 1 sigma, 8.0 % at worst
    (at the old 2 h: 10.8 %, 24 % at worst, 16 of 30 within 10 %); N 0.1 %, B 0.7 %."""
    rec = allan.static_seeds(seed)
    unit, out, fs, _ = allan.static_series("consumer", 0.01, seed)
    plan = allan.gyro_record(unit, 2.0)
    assert plan["hours"] > 20
    w = allan.static_gyro_series(unit, plan["hours"], fs, rec)
    res, _ = allan.analyze(w, out.fs_out, allan.gyro_noise_unit(unit), intervals=False)
    for ax, d in res["axes"].items():
        for k in "NBK":
            assert d[k]["ratio"] == pytest.approx(1.0, abs=0.10), (ax, k, d[k])


def test_gyro_record_is_sized_for_k():
    """The consumer gyro's K dominates (90 % of the Allan variance) from tau_k = 370 s: 201 clusters
    there (1/sqrt(2 (M - 1)) = 5 %) take 20.6 h. The automotive gyro's K (0.05 mdps/rts against
    B = 8 deg/h) needs ~1300 h: its record stays as asked, flagged unresolved."""
    unit, *_ = allan.static_series("consumer", 0.01, 0)
    plan = allan.gyro_record(unit, 2.0)
    assert plan["clusters"] == 201 and plan["k_resolved"]
    assert plan["tau_k_s"] == pytest.approx(370.0, rel=0.01) and plan["hours"] == pytest.approx(20.6, rel=0.01)
    g = unit.gyro
    tau = plan["tau_k_s"]
    k_var = g.rw_k ** 2 * tau / 3
    share = k_var / (g.n2 ** 2 / tau + (FLICKER_FLOOR * g.flicker_b) ** 2 + k_var)
    assert share.min() == pytest.approx(0.9, abs=1e-9)       # the slowest axis sits exactly at the share
    assert allan.gyro_record(unit, 30.0)["hours"] == 30.0     # never shorter than asked
    auto, *_ = allan.static_series("automotive", 0.01, 0)
    a = allan.gyro_record(auto, 2.0)
    assert a["hours"] == 2.0 and a["k_resolved"] is False and a["hours_needed"] > 1000


def test_allan_default_gyro_record_and_its_flags(tmp_path, capsys):
    """Without --gyro-hours the gyro's record is gyro_record's (here K x 10, so 0.29 h, longer than
    --hours 0.01); --save keeps one time base; --gyro-hours is checked."""
    ov = ["--set", "gyro.rw_k_mdps_rts=5"]
    assert main(["allan", "--sensor", "consumer", "--hours", "0.01", *ov, "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    g = res["gyro"]
    assert g["hours"] == pytest.approx(0.29, rel=0.02) and g["record"]["k_resolved"]
    assert g["n_samples"] == round(g["hours"] * 3600 * 100) and res["n_samples"] == 3600
    assert g["axes"]["x"]["curve"][-1]["tau"] > 10 * res["axes"]["x"]["curve"][-1]["tau"]
    f = tmp_path / "s.parquet"
    assert main(["allan", "--sensor", "consumer", "--hours", "0.01", *ov, "--save", str(f), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["gyro"]["hours"] == 0.01
    for bad in (["--gyro-hours", "0.02", "--save", str(tmp_path / "t.parquet")], ["--gyro-hours", "-1"]):
        assert main(["allan", "--sensor", "consumer", "--hours", "0.01", *bad]) == 2
        assert "--gyro-hours" in capsys.readouterr().err
    assert main(["allan", str(f), "--gyro-hours", "1"]) == 2   # a FILE is analysed as recorded
