"""Recordings are first-class (issue 18): `import --encoder` derives a_enc from wheel counts with the
simulator's own differentiator, `calibrate --reference encoder` then runs on it, and `view` of such
a recording titles itself from the file, leaves out what it lacks, and says so in one line."""
from __future__ import annotations

import json
import warnings

import numpy as np
import pyarrow as pa
import pyarrow.csv as pcsv
import pytest

from accelcal.cli import main
from accelcal.core.drive import Drive
from accelcal.sim.sensor.encoder import EncoderSpec, acceleration
from accelcal.viewer.png import title
from accelcal.viewer.synthetic import circle_drive

MAP = "t=time,a_raw_x=ax,a_raw_y=ay,a_raw_z=az,enc_counts=ticks"


@pytest.fixture(scope="module")
def log_csv(tmp_path_factory):
    d = circle_drive(40.0, seed=4)  # wheel radius 0.3 m, 200 counts per revolution
    c = d.columns
    path = tmp_path_factory.mktemp("imp") / "log.csv"
    pcsv.write_csv(pa.table({"time": c["t"], "ax": c["a_raw_x"], "ay": c["a_raw_y"], "az": c["a_raw_z"],
                             "ticks": c["enc_counts"]}), path)
    return path, d


def _run(capsys, *argv):
    rc = main([*map(str, argv)])
    out, err = capsys.readouterr()
    return rc, out, err


def test_encoder_counts_become_a_enc_and_calibrate_scores_against_the_encoder(tmp_path, capsys, log_csv):
    csv, d = log_csv
    out = tmp_path / "r.parquet"
    rc, stdout, err = _run(capsys, "import", csv, "--map", MAP, "--encoder", "radius=0.3,ppr=200", "--out", out,
                           "--json")
    assert rc == 0, err
    res = json.loads(stdout)
    assert res["encoder"]["ppr"] == 200 and "a_enc" in res["columns"]
    r = Drive.load(out)
    expected = acceleration(d["enc_counts"], 100.0, EncoderSpec(ppr=200, radius=0.3))
    np.testing.assert_allclose(r["a_enc"], expected, rtol=0, atol=1e-9)
    # the differentiator recovers the true longitudinal acceleration (the synthetic a_kin_x)
    inner = slice(100, -100)
    assert np.sqrt(np.mean((r["a_enc"][inner] - d["a_kin_x"][inner]) ** 2)) < 0.05
    rc, stdout, err = _run(capsys, "calibrate", out, "--reference", "encoder", "--trainer", "linear", "--json")
    assert rc == 0, err
    res = json.loads(stdout)
    assert res["reference"] == "encoder"
    # rows name what they were scored against: with no truth in a recording, the encoder's a_enc
    assert {row["scored_against"] for row in res["results"]} == {"encoder"}


def test_counts_without_encoder_hint_at_it(tmp_path, capsys, log_csv):
    csv, _ = log_csv
    rc, _, err = _run(capsys, "import", csv, "--map", MAP, "--out", tmp_path / "r.parquet")
    assert rc == 0
    assert "--encoder radius=R,ppr=N" in err and "a_enc" in err


@pytest.mark.parametrize("spec, words", [
    ("radius=0.3", "ppr= is required"),
    ("radius=0.3,ppr=200,windw_s=0.4", "did you mean 'window_s'"),
    ("radius=abc,ppr=200", "radius='abc' is not a float"),
    ("radius=9,ppr=200", "wheel radius 9.0 m must be within 0.05..2"),
])
def test_bad_encoder_options_exit_2(tmp_path, capsys, log_csv, spec, words):
    csv, _ = log_csv
    out = tmp_path / "r.parquet"
    rc, _, err = _run(capsys, "import", csv, "--map", MAP, "--encoder", spec, "--out", out)
    assert rc == 2 and words in err, err
    assert not out.exists()


def test_encoder_needs_counts_uniform_time_and_no_a_enc(tmp_path, capsys, log_csv):
    csv, d = log_csv
    rc, _, err = _run(capsys, "import", csv, "--map", "t=time,a_raw_x=ax,a_raw_y=ay,a_raw_z=az",
                      "--encoder", "radius=0.3,ppr=200", "--out", tmp_path / "a.parquet")
    assert rc == 2 and "enc_counts" in err
    c = d.columns
    jitter = tmp_path / "jitter.csv"
    t = c["t"].copy()
    t[500:] += 0.004  # one 14 ms step among 10 ms ones
    pcsv.write_csv(pa.table({"t": t, "a_raw_x": c["a_raw_x"], "a_raw_y": c["a_raw_y"], "a_raw_z": c["a_raw_z"],
                             "enc_counts": c["enc_counts"]}), jitter)
    rc, _, err = _run(capsys, "import", jitter, "--encoder", "radius=0.3,ppr=200", "--out", tmp_path / "b.parquet")
    assert rc == 2 and "column t" in err and "row 500" in err and "uniform sampling" in err
    both = tmp_path / "both.csv"
    pcsv.write_csv(pa.table({"t": c["t"], "a_raw_x": c["a_raw_x"], "a_raw_y": c["a_raw_y"], "a_raw_z": c["a_raw_z"],
                             "enc_counts": c["enc_counts"], "a_enc": c["a_enc"]}), both)
    rc, _, err = _run(capsys, "import", both, "--encoder", "radius=0.3,ppr=200", "--out", tmp_path / "c.parquet")
    assert rc == 2 and "already has one" in err


def test_view_of_an_imported_recording(tmp_path, capsys, log_csv):
    csv, _ = log_csv
    r = tmp_path / "r.parquet"
    assert main(["import", str(csv), "--map", MAP, "--encoder", "radius=0.3,ppr=200", "--out", str(r)]) == 0
    capsys.readouterr()
    drive = Drive.load(r)
    assert title(drive) == "r.parquet (recording imported from log.csv)"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rc, stdout, err = _run(capsys, "view", r, "--png", tmp_path / "r.png", "--save", tmp_path / "r.rrd",
                               "--json")
    assert rc == 0, err
    assert not [w for w in caught if "matplotlib" in str(w.filename) or "legend" in str(w.message)], caught
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "no pose" in lines[0] and "no truth" in lines[0] and "None" not in err
    res = json.loads(stdout)
    assert res["lacks"][0].startswith("no pose") and (tmp_path / "r.png").stat().st_size > 10000
