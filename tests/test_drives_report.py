"""`accelcal drives`: the excitation a calibration learns from (issue 17), checked on closed forms.

A drive whose truth is A sin(2 pi f t) over whole periods has RMS about the mean A / sqrt(2)
(whatever its mean), range 2 A, and spends T (1 - (2/pi) asin(c/A)) of T seconds with
|a| > c (|sin| exceeds c/A on an arc of pi - 2 asin(c/A) per half period)."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from accelcal.cli import main
from accelcal.core.drive import Drive
from accelcal.evaluate.drive_stats import ABOVE, excitation

FS, F, T = 1000.0, 1.0, 10.0                       # Hz, Hz, s: ten whole periods
AMP = {"x": 4.0, "y": 2.5, "z": 0.5}               # m/s^2 of a_kin per axis


def sine_drive(drive_columns, scale=1.0):
    n = int(FS * T)
    t = np.arange(n) / FS
    cols = {k: np.resize(v, n) for k, v in drive_columns.items()}
    cols["t"] = t
    cols["enc_counts"] = np.arange(n, dtype=np.int64)
    for j, a in enumerate("xyz"):
        s = scale * AMP[a] * np.sin(2 * np.pi * F * t + j)
        cols[f"a_kin_{a}"] = s
        cols[f"f_band_{a}"] = s + (9.80665 if a == "z" else 0.3)      # an offset: RMS is about the mean
        cols[f"a_raw_{a}"] = 2.0 * s - 1.0
    ends = (t < 1.0) | (t[-1] - t < 1.0)
    cols["a_enc"] = cols["a_kin_x"] + np.where(ends, 0.5, 0.1)
    return Drive(cols, {"scenario": "sine", "seed": 0, "source": "sim"})


def exact_above(amp, c):
    return 0.0 if c >= amp else T * (1.0 - 2.0 / math.pi * math.asin(c / amp))


def test_sine_gives_the_closed_forms(drive_columns):
    ex = excitation(sine_drive(drive_columns))
    assert ex["truth_source"] == "f_band" and ex["above_source"] == "a_kin"
    for a, amp in AMP.items():
        v = ex["axes"][a]
        assert v["truth"]["rms"] == pytest.approx(amp / math.sqrt(2), rel=1e-12)
        assert v["raw"]["rms"] == pytest.approx(2 * amp / math.sqrt(2), rel=1e-12)
        assert v["truth"]["range"] == pytest.approx(2 * amp, rel=1e-4)      # the samples nearest the peaks
        assert [c["m_s2"] for c in v["above"]] == list(ABOVE)
        for c in v["above"]:
            # a sample stands for 1/FS s; each of the 2 arcs per period gains or loses at most one
            assert c["s"] == pytest.approx(exact_above(amp, c["m_s2"]), abs=2 * F * T / FS)
            assert c["pct"] == pytest.approx(100 * c["s"] / T, rel=1e-9)
    assert ex["axes"]["y"]["above"][2]["s"] == 0.0                        # 3 m/s^2 > its 2.5 amplitude
    enc = ex["encoder"]
    assert enc["rmse_vs_a_kin_x_interior"] == pytest.approx(0.1, rel=1e-12)
    assert enc["rmse_vs_a_kin_x_ends"] == pytest.approx(0.5, rel=1e-12)
    assert enc["rmse_vs_a_kin_x"] == pytest.approx(math.sqrt((0.25 * 2 + 0.01 * 8) / 10), rel=1e-3)


def test_cli_json_is_one_object_and_the_text_table_lines_up(tmp_path, drive_columns, capsys):
    small = sine_drive(drive_columns).save(tmp_path / "a.parquet")
    big = sine_drive(drive_columns, scale=300.0).save(tmp_path / "b.parquet")
    rec = tmp_path / "rec.parquet"                 # a recording: no truth, no a_kin, no encoder
    Drive({k: drive_columns[k] for k in ("t", "a_raw_x", "a_raw_y", "a_raw_z")}, {"source": "recording"}).save(rec)
    capsys.readouterr()
    assert main(["drives", str(small), str(big), str(rec), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"drives", "skipped"} and len(out["drives"]) == 3 and out["skipped"] == []
    ex = out["drives"][0]["excitation"]
    assert ex["axes"]["x"]["truth"]["rms"] == pytest.approx(AMP["x"] / math.sqrt(2), rel=1e-12)
    none = out["drives"][2]["excitation"]
    assert none["truth_source"] is None and none["above_source"] is None and none["encoder"] is None
    assert all(v["truth"] is None and v["above"] is None and v["raw"] for v in none["axes"].values())
    assert main(["drives", str(small), str(big), str(rec)]) == 0
    lines = capsys.readouterr().out.splitlines()
    heads = [i for i, ln in enumerate(lines) if ln.lstrip().startswith("axis")]
    assert len(heads) == 3
    for i in heads[:2]:                            # truth drives: header and three axis rows equally wide
        table = lines[i:i + 4]
        assert len({len(ln) for ln in table}) == 1, "\n".join(table)
        assert [ln.split()[0] for ln in table[1:]] == ["x", "y", "z"]
        assert lines[i + 4].lstrip().startswith("encoder") and "interior 0.1000" in lines[i + 4]
    # the columns start at the same place whatever the magnitudes (300 x the amplitude)
    assert lines[heads[0]:heads[0] + 4][0] == lines[heads[1]:heads[1] + 4][0]
    assert [ln.index("[") for ln in lines[heads[0] + 1:heads[0] + 4]] == \
           [ln.index("[") for ln in lines[heads[1] + 1:heads[1] + 4]]
    rec_rows = lines[heads[2] + 1:heads[2] + 4]
    assert all(" - " in ln for ln in rec_rows)


def road_drive(drive_columns):
    """The sine drive with the optional road/tyre parts: slip 0 for 4 s, +2 % for 3 s, -0.7 % (neither
    class) for 3 s; the encoder 0.05 m/s^2 off while the wheel rolls
    freely and 0.3 while it slips; grade rising as t^2 from -5 % to +8 % (mean -0.67 %, not the midpoint); an ISO 8608 class C surface."""
    d = sine_drive(drive_columns)
    n = d.n
    t = d.t
    slip = np.where(t < 4.0, 0.0, np.where(t < 7.0, 0.02, -0.007))
    cols = {c: d[c] for c in d.columns}
    cols["slip"] = slip
    cols["a_enc"] = cols["a_kin_x"] + np.where(np.abs(slip) > 0.01, 0.3, 0.05)
    cols["grade"] = -0.05 + 0.13 * np.linspace(0.0, 1.0, n) ** 2
    meta = dict(d.meta, surface={"spec": {"class": "C", "seed": 3},
                                 "stats": {"class": "C", "gd_n0": 256e-6, "rms_left": 0.004, "rms_right": 0.0042,
                                           "profile": [1.0, 2.0]}})
    return Drive(cols, meta)


def test_slip_grade_roughness_from_optional_columns(tmp_path, drive_columns, capsys):
    d = road_drive(drive_columns)
    ex = excitation(d)
    n_fast = n_slow = int(3 * FS)                          # +2 % rows, -0.7 % rows
    s = ex["slip"]
    assert s["undefined"] == 0
    assert s["rms"] == pytest.approx(math.sqrt((n_fast * 0.02 ** 2 + n_slow * 0.007 ** 2) / d.n), rel=1e-12)
    assert s["max_abs"] == pytest.approx(0.02)
    assert s["above_1pct_s"] == pytest.approx(3.0) and s["above_1pct_pct"] == pytest.approx(30.0)
    er = s["encoder_rmse"]
    assert er["free"] == pytest.approx(0.05, rel=1e-9) and er["slipping"] == pytest.approx(0.3, rel=1e-9)
    assert er["free_samples"] == int(4 * FS) and er["slipping_samples"] == n_fast  # 0.7 %: neither class
    g = ex["grade"]
    mean = -0.05 + 0.13 * (2 * d.n - 1) / (6 * (d.n - 1))   # mean of x^2 on a uniform grid of [0, 1]
    assert (g["mean"], g["min"], g["max"]) == (pytest.approx(mean, rel=1e-12), -0.05, pytest.approx(0.08))
    assert ex["roughness"] == {"class": "C", "gd_n0": 256e-6, "rms_left": 0.004, "rms_right": 0.0042}

    path = d.save(tmp_path / "road.parquet")
    plain = sine_drive(drive_columns).save(tmp_path / "plain.parquet")
    capsys.readouterr()
    assert main(["drives", str(path), str(plain), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)["drives"]
    assert out[0]["excitation"]["slip"]["encoder_rmse"]["slipping"] == pytest.approx(0.3, rel=1e-9)
    assert out[0]["excitation"]["roughness"]["class"] == "C"
    assert all(out[1]["excitation"][k] is None for k in ("slip", "grade", "roughness"))
    assert main(["drives", str(path), str(plain)]) == 0
    text = capsys.readouterr().out
    road, bare = text.split(str(plain))
    assert "max |slip| 2.00 %" in road and "> 1 % for 3.0 s (30 %)" in road
    assert "0.0500 m/s^2 at |slip| < 0.5 %, 0.3000 above 1 %" in road
    assert "grade      mean -0.67 %, [-5.00, +8.00] %" in road
    assert "ISO 8608 class C, profile rms left 4.00 mm, right 4.20 mm" in road
    assert not any(w in bare for w in ("slip", "grade", "roughness"))


def test_slip_undefined_samples_and_missing_parts(drive_columns):
    """In memory a slip ratio may be NaN at standstill (v = 0): skipped and counted; no encoder
    column, no encoder split; a surface without stats, no roughness."""
    d = road_drive(drive_columns)
    cols = {c: d[c] for c in d.columns}
    cols["slip"][: int(4 * FS)] = np.nan                    # the free-rolling rows
    ex = excitation(Drive(cols, d.meta))
    assert ex["slip"]["undefined"] == int(4 * FS) and ex["slip"]["encoder_rmse"]["free_samples"] == 0
    assert ex["slip"]["encoder_rmse"]["free"] is None and ex["slip"]["encoder_rmse"]["slipping"] == pytest.approx(0.3)
    assert ex["slip"]["above_1pct_pct"] == pytest.approx(30.0)   # of all samples
    cols = {c: v for c, v in cols.items() if c != "a_enc"}
    cols["slip"] = np.full(d.n, np.nan)
    cols["grade"] = np.full(d.n, np.nan)
    ex = excitation(Drive(cols, dict(d.meta, surface={"spec": {"class": "A"}})))
    assert ex["slip"]["rms"] is None and ex["slip"]["encoder_rmse"] is None and ex["slip"]["undefined"] == d.n
    assert ex["grade"] is None and ex["roughness"] is None and ex["encoder"] is None


@pytest.mark.parametrize("overrides,line", [
    ({"vibration.enabled": True, "vibration.profile": "windshield-phone"}, "mount profile windshield-phone"),
    ({"vibration.enabled": True}, "on, the preset's flat band and orders"), ({}, "off")])
def test_drives_says_which_vibration_profile_the_sensor_carried(tmp_path, capsys, overrides, line):
    """A drive's record says which mount vibration its sensor carried (issue 36: the windshield-phone profile
    fitted on the real minute, the preset's generic flat band, or none: the consumer default) and `drives`
    prints it."""
    from accelcal.sim.pipeline import generate_drive

    d = generate_drive("brake", sensor="consumer", duration=8.0, seed=0, sensor_overrides=overrides)
    path = d.save(tmp_path / "d.parquet")
    assert main(["drives", str(path)]) == 0
    out = capsys.readouterr().out
    assert f"  vibration  {line}" in out.splitlines(), out
