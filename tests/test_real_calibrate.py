"""calibrate on a real drive (issue 36, item 2): every reference scored against f_ref in its band, the
blocked cross-validation over time, the fit in band (errors in variables), drives and allan on a real drive.

The drives are synthetic recordings with closed forms (no simulator): ``f_ref`` a sum of slow sines, the raw
output ``f_ref`` plus a known offset, an in-band sine and out-of-band "vibration" sines. The oracle for the
band filter is the Butterworth magnitude in closed form (bilinear transform: |H(f)|^2 = 1 / (1 + (tan(pi f /
fs) / tan(pi fc / fs))^(2N)) for one pass; Oppenheim & Schafer 2010, sec. 7.3), not the code's filter.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from accelcal.calib import folds as F
from accelcal.calib import inband
from accelcal.calib.api import calibrate
from accelcal.cli import main
from accelcal.core.drive import Drive

FS = 100.0
N = 3000            # 30 s: five 6 s blocks, three periods of the 0.5 Hz in-band error each
B = 0.07            # the raw output's offset against f_ref (m/s^2)


def real_drive(b=B, a_in=0.0, vib=0.0, band=(0.0, 2.0)) -> Drive:
    """raw = f_ref + b + a_in sin(2 pi 0.5 t) + vib (sines at 8, 11 and 13 Hz); f_ref slow (<= 0.3 Hz);
    a_enc = f_ref_x + 0.5 (a constant the wheels' reference differs by: a mount's pitch)."""
    t = np.arange(N) / FS
    f = {"x": 0.8 * np.sin(2 * np.pi * 0.1 * t) + 0.4 * np.sin(2 * np.pi * 0.27 * t + 1.0),
         "y": 0.3 * np.sin(2 * np.pi * 0.13 * t + 0.5) + 0.2 * np.sin(2 * np.pi * 0.3 * t),
         "z": 9.8 + 0.2 * np.sin(2 * np.pi * 0.17 * t + 2.0) + 0.1 * np.sin(2 * np.pi * 0.23 * t)}
    shake = vib * (np.sin(2 * np.pi * 8 * t) + np.sin(2 * np.pi * 11 * t + 1) + np.sin(2 * np.pi * 13 * t + 2))
    cols = {"t": t, "a_enc": f["x"] + 0.5}
    for k, a in enumerate("xyz"):
        cols[f"f_ref_{a}"] = f[a]
        cols[f"a_raw_{a}"] = f[a] + b + a_in * np.sin(2 * np.pi * 0.5 * t) + np.roll(shake, 7 * k)
    meta = {"source": "recording", "format": "comma2k19", "odr_hz": FS,
            # the listed form (the import's keyed form {"f_ref": {...}} is read the same way)
            "references": [{"name": "pose", "columns": ["f_ref_x", "f_ref_y", "f_ref_z"], "band_hz": list(band),
                            "source": "synthetic pose"}]}
    return Drive(cols, meta)


def butter_gain(f, fc, fs=FS, order=inband.ORDER):
    """The forward-backward Butterworth's magnitude at ``f`` in closed form (module docstring)."""
    r = math.tan(math.pi * f / fs) / math.tan(math.pi * fc / fs)
    return 1.0 / (1.0 + r ** (2 * order))


def row(rep, trainer, axis):
    return rep.row(trainer, axis)


def test_raw_scores_the_band_limited_error_and_a_perfect_output_zero():
    """raw's fold RMSE is the in-band RMS of raw - f_ref computed from the closed form (DC b passes, the
    0.5 Hz sine at the Butterworth's gain, the 8-13 Hz vibration not at all: the rows within the filter's
    reach of a block's end, which hold its start-up transient, are not scored); raw equal to f_ref scores 0."""
    a_in = 0.2
    rep = F.calibrate_folds([real_drive(a_in=a_in, vib=0.5)], 5, calibrate, trainers="none", reference="pose",
                            features="xyz", axes="x")
    g = butter_gain(0.5, 2.0)
    r = row(rep, "none", "x")
    assert r["scored_against"] == "f_ref" and rep.info["band_hz"] == [0.0, 2.0]
    trim = math.ceil(inband.span_s((0.0, 2.0), FS) * FS)       # the rows scored: each block's interior
    for (a, b), v in zip(rep.info["folds"]["blocks"], r["raw_rmse_folds"]):
        t = np.arange(a + trim, b - trim) / FS
        expect = math.sqrt(np.mean((B + a_in * g * np.sin(2 * np.pi * 0.5 * t)) ** 2))
        assert abs(v - expect) < 2e-3 * expect, (v, expect)
    exact = F.calibrate_folds([real_drive(b=0.0)], 5, calibrate, trainers="none", reference="pose", features="xyz",
                              axes="x")
    assert max(row(exact, "none", "x")["rmse_folds"]) < 1e-12


def test_linear_on_raw_plus_offset_is_zero_and_raw_is_the_offset():
    """raw = f_ref + b: linear (pose reference) removes b exactly on every fold; raw's fold RMSE is |b|."""
    rep = F.calibrate_folds([real_drive()], 5, calibrate, trainers="linear,none", reference="pose",
                            features="xyz", axes="xyz")
    for a in "xyz":
        lin = row(rep, "linear", a)
        assert max(lin["rmse_folds"]) < 1e-6, (a, lin["rmse_folds"])
        assert all(abs(v - B) < 1e-6 for v in lin["raw_rmse_folds"])
        assert lin["rmse_ci95"][0] <= lin["rmse_mean"] <= lin["rmse_ci95"][1]
        assert lin["below_raw"] is True
    # the t-interval from its definition: mean +/- t(0.975, 4) s / sqrt(5), t(0.975, 4) = 2.7764 (tables)
    vals = [0.1, 0.2, 0.15, 0.12, 0.18]
    m, ci = F.ci95(vals)
    half = 2.7764451 * np.std(vals, ddof=1) / math.sqrt(5)
    assert ci == pytest.approx([m - half, m + half], rel=1e-6)


def test_encoder_scored_against_f_ref_sees_the_constant_it_cannot_know():
    """a_enc = f_ref_x + 0.5: trained on it, linear is off by 0.5 + b's removal against f_ref (its DC),
    and --constant raw takes the constant from the raw output: raw's error |b| again, no worse."""
    d = real_drive()
    rep = F.calibrate_folds([d], 5, calibrate, trainers="linear,none", reference="encoder", features="xyz", axes="x")
    r = row(rep, "linear", "x")
    assert r["scored_against"] == "f_ref" and rep.info["truth_columns"] == ["f_ref_x"]
    assert all(abs(v - (0.5 + B) + B) < 1e-3 or abs(v - 0.5) < 1e-3 for v in r["rmse_folds"]), r["rmse_folds"]
    raw = F.calibrate_folds([d], 5, calibrate, trainers="linear", reference="encoder", features="xyz", axes="x",
                            constant="raw")
    assert all(abs(v - B) < 1e-3 for v in row(raw, "linear", "x")["rmse_folds"])


def test_fit_band_removes_the_errors_in_variables_gain():
    """Vibration in the regressor attenuates a plain least-squares gain to var(f) / (var(f) + var(vib))
    (regression dilution; Fuller, *Measurement Error Models*, 1987, eq. 1.1.7); fitted in f_ref's band the
    gain is 1."""
    d = real_drive(vib=0.4)
    kw = dict(trainers="linear,fir", reference="pose", features="xyz", axes="x", with_uncertainty=False)
    plain, banded = calibrate([d], **kw), calibrate([d], fit_band=(0.0, 2.0), **kw)
    vf = np.var(d["f_ref_x"][:int(0.7 * N)])
    dilution = vf / (vf + 3 * 0.4 ** 2 / 2)
    for name in ("linear", "fir"):    # linear fits the three raw axes, fir the feature matrix: both band-limited
        coef = [_linear_coef(m) for m in (plain.models[name], banded.models[name])]
        assert coef[0][0] == pytest.approx(dilution, abs=0.05), (name, coef[0], dilution)
        assert coef[1][0] == pytest.approx(1.0, abs=0.01), (name, coef[1])


def _linear_coef(model) -> np.ndarray:
    """The x output's gains on (x, y, z) of a linear model, read by probing it (no reliance on its layout)."""
    base = np.zeros((1, 3))
    y0 = model.predict_inputs(base)[0, 0]
    return np.array([model.predict_inputs(np.eye(3)[[k]])[0, 0] - y0 for k in range(3)])


def test_folds_are_disjoint_blocks_and_the_guard_keeps_test_rows_unseen():
    n, k, guard = 1003, 5, 17
    cut = F.make_folds(n, k, guard)
    tests = np.concatenate([f.test for f in cut])
    assert np.array_equal(np.sort(tests), np.arange(n))              # the blocks cover the drive, once each
    for f in cut:
        assert np.all(np.diff(f.test) == 1)                          # contiguous
        fit = np.concatenate([f.train, f.val])
        assert not set(fit) & set(f.test)                            # a test row is never a fitting row
        assert np.min(np.abs(fit[:, None] - f.test[None, :])) > guard  # and none within the guard
        assert len(fit) == n - len(f.test) - min(guard, f.test[0]) - min(guard, n - 1 - f.test[-1])
    # the guard covers the band filter's reach: an impulse just outside it leaves < 0.1 % of its
    # energy on the test block's side
    s = inband.span_s((0.0, 2.0), FS)
    rows = math.ceil(s * FS)
    x = np.zeros(4001)
    x[2000] = 1.0
    h = inband.limit(x, [slice(0, len(x))], (0.0, 2.0), FS)
    assert np.sum(h[2000 + rows + 1:] ** 2) / np.sum(h ** 2) < 1e-3


def test_the_pipeline_fits_on_the_fold_rows_only():
    d = real_drive()
    rep = F.calibrate_folds([d], 4, calibrate, trainers="linear", reference="pose", features="xyz", axes="x")
    fo = rep.info["folds"]
    cut = F.make_folds(N, 4, fo["guard_rows"])
    assert fo["n_train"] == [len(f.train) for f in cut] and fo["n_test"] == [len(f.test) for f in cut]
    assert fo["guard_rows"] == math.ceil(inband.span_s((0.0, 2.0), FS) * FS)


@pytest.fixture
def files(tmp_path):
    real = tmp_path / "real.parquet"
    real_drive().save(real)
    plain = tmp_path / "plain.parquet"
    d = real_drive()
    Drive({k: v for k, v in d.columns.items() if not k.startswith("f_ref")}, {"source": "recording"}).save(plain)
    return real, plain


def test_cli_default_folds_json_and_table(files, capsys):
    real, _ = files
    assert main(["calibrate", str(real), "--reference", "pose", "--trainer", "linear,none", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["info"]["scored_against"] == "f_ref" and out["info"]["folds"]["k"] == 5
    assert {"rmse_folds", "rmse_mean", "rmse_ci95", "raw_rmse_ci95"} <= set(out["results"][0])
    assert main(["calibrate", str(real), "--reference", "encoder", "--trainer", "linear,none"]) == 0
    text = capsys.readouterr().out
    assert "scored against: f_ref (f_ref_x) in [0, 2] Hz" in text and "blocked cross-validation: 5" in text


@pytest.mark.parametrize("args, needle", [
    (["--reference", "pose"], "f_ref_x"),
    (["--folds", "1"], "at least 2"),
    (["--folds", "4000"], "at most one fold per row"),
])
def test_cli_refusals_are_one_line(files, capsys, args, needle):
    real, plain = files
    target = plain if args[0] == "--reference" else real
    extra = [] if args[0] == "--reference" else ["--reference", "pose"]
    assert main(["calibrate", str(target), *extra, *args, "--trainer", "linear"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(target) in err[0] and needle in err[0], err


def test_drives_reports_a_real_drive_and_allan_refuses_it(files, capsys, tmp_path):
    real, _ = files
    d = real_drive()
    cols = dict(d.columns)
    cols["v"] = 10.0 + np.zeros(N)
    meta = {**d.meta, "segment": "abc|2018-07-27--06-03-57/3", "can_latency_s": 0.057}
    moving = tmp_path / "moving.parquet"
    Drive(cols, meta).save(moving)
    assert main(["drives", str(moving)]) == 0
    text = capsys.readouterr().out
    assert "real drive, format comma2k19, segment abc|2018-07-27--06-03-57/3" in text
    assert "pose (f_ref_x, f_ref_y, f_ref_z, band [0, 2] Hz" in text and "CAN latency  57 ms" in text
    assert main(["allan", str(moving)]) == 2
    err = [ln for ln in capsys.readouterr().err.strip().splitlines() if "error" in ln]
    assert len(err) == 1 and str(moving) in err[0] and "moves" in err[0]
