"""Issue 40, area "import": values no accelerometer produces, exit 2 instead of a traceback, the time
unit read from the implied rate, too-short files, anti-aliased decimation, jitter told apart from
dropped samples, plain numbers in messages. Each refusal: exit 2, one line on stderr naming the
file / column / row / value or the flag, every pre-existing file's md5 unchanged, no output written."""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pcsv
import pytest

from accelcal.calib.synthetic import synthetic_drive
from accelcal.cli import main
from faultcase import md5s

RAW = ("t", "a_raw_x", "a_raw_y", "a_raw_z")


def _md5s(folder: Path) -> dict[str, str]:
    return md5s(folder)


def _csv(path: Path, cols: dict) -> Path:
    pcsv.write_csv(pa.table({k: np.asarray(v) for k, v in cols.items()}), path)
    return path


@pytest.fixture(scope="module")
def ws(tmp_path_factory):
    """Recordings (CSV) and drive files with one defect each, beside a clean one."""
    root = tmp_path_factory.mktemp("faults_import")
    d = synthetic_drive(2000, seed=3)                  # 20 s at 100 Hz
    base = {c: np.asarray(d[c], dtype=np.float64) for c in RAW}
    _csv(root / "clean.csv", base)
    _csv(root / "ref.csv", {**base, **{f"f_true_{a}": np.asarray(d[f"f_true_{a}"]) for a in "xyz"}})
    cell = {**base, "a_raw_x": base["a_raw_x"].copy()}
    cell["a_raw_x"][123] = 1e300
    _csv(root / "cell.csv", cell)
    _csv(root / "cellref.csv", {**cell, **{f"f_true_{a}": np.asarray(d[f"f_true_{a}"]) for a in "xyz"}})
    _csv(root / "scaled.csv", {"t": base["t"], **{c: base[c] * 1e30 for c in RAW[1:]}})
    # a drive file (accelcal metadata) with the one absurd cell: what calibrate and apply are given
    bad = {**d.columns, "a_raw_x": np.asarray(d["a_raw_x"], dtype=np.float64).copy()}
    bad["a_raw_x"][1500] = 1e300
    type(d)(bad, dict(d.meta)).save(root / "cell.parquet")
    d.save(root / "clean.parquet")
    # a simulated drive whose spec declares +-16 g: 200 g on z is beyond 10x that
    from accelcal.sim.pipeline import generate_drive

    sim = generate_drive("brake", sensor="consumer", truth="kinematic", duration=10.0, seed=1, unit_seed=1)
    sim.columns["a_raw_z"] = np.asarray(sim["a_raw_z"], dtype=np.float64).copy()
    sim.columns["a_raw_z"][50] = 200 * 9.8
    sim.save(root / "range.parquet")
    (root / "dup.csv").write_text("t,ax,ay,ax,az\n" + "".join(f"{i / 100},0.1,0.2,0.3,9.8\n" for i in range(300)))
    _csv(root / "us.csv", {**base, "t": base["t"] * 1e6})
    _csv(root / "three.csv", {c: v[:3] for c, v in base.items()})
    dup_t = {c: v.copy() for c, v in base.items()}
    dup_t["t"][500] = dup_t["t"][499]                  # 4.99 twice
    _csv(root / "dupt.csv", dup_t)
    assert main(["calibrate", str(root / "clean.parquet"), "--trainer", "linear", "--axes", "xyz",
                 "--save", str(root / "m.npz"), "--quiet"]) == 0
    return root


def _refused(ws, capsys, argv, *names):
    """Run argv (``{ws}`` filled in): exit 2, one stderr line naming each of ``names``, nothing changed."""
    before = _md5s(ws)
    capsys.readouterr()
    rc = main([a.replace("{ws}", str(ws)) for a in argv])
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert rc == 2, (rc, err)
    assert len(lines) == 1, err
    for n in names:
        assert n in lines[0], (n, lines[0])
    assert not re.search(r"\b(inf|nan)\b|np\.float64|Warning|OFFSET-ONLY", lines[0]), lines[0]
    assert _md5s(ws) == before
    return lines[0]


W = "{ws}/"

CASES = [
    # 1. physical plausibility at the boundary
    ("import-one-1e300-cell", ["import", W + "cell.csv", "--out", W + "o1.parquet"],
     ("cell.csv", "a_raw_x", "row 123", "1e+300")),
    ("import-log-scaled-1e30", ["import", W + "scaled.csv", "--out", W + "o2.parquet"],
     ("scaled.csv", "a_raw_x", "row 0", "e+30")),
    ("calibrate-drive-with-1e300", ["calibrate", W + "cell.parquet", "--trainer", "linear", "--axes", "xyz"],
     ("cell.parquet", "a_raw_x", "row 1500", "1e+300")),
    ("calibrate-csv-with-1e300", ["calibrate", W + "cellref.csv", "--trainer", "linear", "--axes", "xyz"],
     ("cellref.csv", "a_raw_x", "row 123", "1e+300")),
    ("calibrate-beyond-10x-the-spec-range", ["calibrate", W + "range.parquet", "--trainer", "linear", "--axes", "z"],
     ("range.parquet", "a_raw_z", "row 50", "1960", "16 g")),
    ("apply-drive-with-1e300", ["apply", W + "m.npz", W + "cell.parquet", "--out", W + "o3.parquet"],
     ("cell.parquet", "a_raw_x", "row 1500")),
    # 2. exit 2, not a traceback (KeyError, MemoryError)
    ("import-header-ax-twice", ["import", W + "dup.csv", "--map", "a_raw_x=ax,a_raw_y=ay,a_raw_z=az",
                                "--out", W + "o4.parquet"], ("dup.csv", "'ax'", "2 times")),
    ("import-resample-1e9", ["import", W + "clean.csv", "--resample", "1e9", "--out", W + "o5.parquet"],
     ("--resample", "1e+09")),
    # 3. the implied rate, a column mapped twice, too few rows, duplicated instants
    ("import-ms-on-microseconds", ["import", W + "us.csv", "--time-unit", "ms", "--out", W + "o6.parquet"],
     ("us.csv", "--time-unit ms", "0.1 Hz")),
    ("import-ms-on-seconds", ["import", W + "clean.csv", "--time-unit", "ms", "--out", W + "o7.parquet"],
     ("clean.csv", "--time-unit ms", "100000 Hz")),
    ("import-column-mapped-twice", ["import", W + "clean.csv", "--map", "a_raw_x=a_raw_y,a_raw_x=a_raw_z",
                                    "--out", W + "o8.parquet"], ("--map", "'a_raw_x'", "twice")),
    ("import-three-rows", ["import", W + "three.csv", "--out", W + "o9.parquet"],
     ("three.csv", "3 rows", "at least 100")),
    ("import-duplicated-instant", ["import", W + "dupt.csv", "--out", W + "o10.parquet"],
     ("dupt.csv", "row 500", "4.99 -> 4.99")),
]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_import_fault(ws, capsys, case):
    _, argv, names = case
    _refused(ws, capsys, argv, *names)
    assert not list(ws.glob("o*.parquet"))


def test_calibrate_of_an_imported_clean_recording_prints_no_inf(ws, tmp_path, capsys):
    """End to end through the CLI: the clean recording imports and calibrates with finite numbers only
    (the 1e300 cell never gets that far: the cases above)."""
    out = tmp_path / "rec.parquet"
    assert main(["import", str(ws / "ref.csv"), "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    assert main(["calibrate", str(out), "--trainer", "linear", "--axes", "xyz"]) == 0
    text = "".join(capsys.readouterr())
    assert not re.search(r"\b(inf|nan)\b|OFFSET-ONLY|RuntimeWarning|overflow", text, re.I), text


def _tone(fs: float, seconds: float, f_hz: float, rng=None):
    t = np.arange(int(fs * seconds)) / fs
    if rng is not None:
        t = t + rng.uniform(-0.003, 0.003, size=len(t))
    z = np.zeros_like(t)
    return {"t": t, "a_raw_x": np.sin(2 * np.pi * f_hz * np.arange(len(t)) / fs), "a_raw_y": z, "a_raw_z": z + 9.8}


def test_resample_below_the_rate_is_anti_aliased_and_says_so(tmp_path, capsys):
    """A 40 Hz tone logged at 200 Hz, resampled to 50 Hz: without a low-pass it folds to 10 Hz at full
    amplitude; anti-aliased it is gone, and the output says which was done."""
    src = _csv(tmp_path / "tone.csv", _tone(200.0, 20.0, 40.0))
    out = tmp_path / "r.parquet"
    assert main(["import", str(src), "--resample", "50", "--out", str(out), "--json"]) == 0
    o, err = capsys.readouterr()
    r = json.loads(o)
    assert "anti-aliased" in r["resampled"]["method"] and "anti-aliased" in err
    from accelcal.core.drive import Drive

    x = np.asarray(Drive.load(out)["a_raw_x"])
    assert np.abs(x[50:-50]).max() < 0.05                   # the 40 Hz tone does not fold into 10 Hz


def test_jitter_is_not_reported_as_dropped_samples(tmp_path, capsys):
    """+-3 ms of timestamp jitter at 100 Hz: no gap, no dropped sample, the jitter reported; one sample
    really dropped: one gap, one dropped sample."""
    rng = np.random.default_rng(1)
    cols = _tone(100.0, 60.0, 1.0, rng)
    src = _csv(tmp_path / "jit.csv", cols)
    assert main(["import", str(src), "--out", str(tmp_path / "j.parquet"), "--json"]) == 0
    o, err = capsys.readouterr()
    tb = json.loads(o)["findings"]["time"]
    assert tb["n_gaps"] == 0 and tb["dropped"] == 0, tb
    assert "jitter" in err and "gaps" not in err and "jitter, not dropped samples" in err
    keep = np.ones(len(cols["t"]), dtype=bool)
    keep[3000] = False
    src = _csv(tmp_path / "drop.csv", {c: v[keep] for c, v in cols.items()})
    assert main(["import", str(src), "--out", str(tmp_path / "d.parquet"), "--json"]) == 0
    tb = json.loads(capsys.readouterr()[0])["findings"]["time"]
    assert tb["n_gaps"] == 1 and tb["dropped"] == 1 and tb["gaps"][0]["after_row"] == 2999, tb
