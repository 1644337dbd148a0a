"""Drive file format: round trip, atomic writes, and bad input -> exit 2 with a specific message."""
from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from accelcal.core import atomic
from accelcal.cli import main
from accelcal.core.drive import META_KEY, SCHEMA_VERSION, SIM_REQUIRED, Drive, import_table
from accelcal.core.errors import BadInput


def test_round_trip_identical_arrays_and_metadata(tmp_path, sim_drive):
    p = sim_drive.save(tmp_path / "d.parquet")
    back = Drive.load(p)
    assert set(back.columns) == set(sim_drive.columns)
    for k, v in sim_drive.columns.items():
        assert back[k].dtype == (np.int64 if k == "enc_counts" else np.float64)
        np.testing.assert_array_equal(back[k], v)
    assert back.meta == sim_drive.meta
    assert back.meta["schema_version"] == SCHEMA_VERSION
    assert back.meta["units"]["f_true_x"] == "m/s^2"
    # Readable by plain pyarrow, metadata included (the contract for outside scripts).
    meta = json.loads(pq.read_schema(p).metadata[META_KEY])
    assert meta["scenario"] == "unit-test"


def test_same_drive_same_bytes(tmp_path, drive_columns):
    a = Drive(dict(drive_columns), {"seed": 1}).save(tmp_path / "a.parquet")
    b = Drive(dict(drive_columns), {"seed": 1}).save(tmp_path / "b.parquet")
    assert a.read_bytes() == b.read_bytes()


def test_atomic_write_interrupted_leaves_no_file(tmp_path):
    target = tmp_path / "out.json"
    with pytest.raises(RuntimeError):
        with atomic.atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("crash mid-write")
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []  # temp file cleaned up too


def test_atomic_write_keeps_old_file_on_failure(tmp_path, sim_drive, monkeypatch):
    p = sim_drive.save(tmp_path / "d.parquet")
    before = p.read_bytes()

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(pq, "write_table", boom)
    with pytest.raises(OSError):
        sim_drive.save(p)
    assert p.read_bytes() == before
    assert sorted(x.name for x in tmp_path.iterdir()) == ["d.parquet"]


def test_invalid_drive_is_never_written(tmp_path, drive_columns):
    cols = dict(drive_columns)
    cols["t"] = cols["t"][::-1].copy()
    with pytest.raises(BadInput):
        Drive(cols, {}).save(tmp_path / "bad.parquet")
    assert not (tmp_path / "bad.parquet").exists()


# --- bad files: each exits 2 through the CLI with a message naming the problem -------------

def _write_table(path, cols, meta):
    table = pa.table(cols)
    if meta is not None:
        table = table.replace_schema_metadata({META_KEY: meta if isinstance(meta, bytes) else json.dumps(meta).encode()})
    pq.write_table(table, path)
    return path


def _base_meta():
    return {"schema_version": SCHEMA_VERSION, "source": "sim"}


def _case(name, tmp_path, drive_columns):
    cols = {k: np.asarray(v, dtype=float) for k, v in drive_columns.items()}
    meta = _base_meta()
    p = tmp_path / f"{name}.parquet"
    if name == "missing":
        return tmp_path / "nope.parquet", "does not exist"
    if name == "folder":
        (tmp_path / "dir.parquet").mkdir()
        return tmp_path / "dir.parquet", "is a folder"
    if name == "not_parquet":
        p.write_text("t,a\n1,2\n")
        return p, "not a readable Parquet file"
    if name == "no_meta":
        return _write_table(p, cols, None), "no 'accelcal' metadata"
    if name == "bad_json":
        return _write_table(p, cols, b"{not json"), "not valid JSON"
    if name == "future_schema":
        meta["schema_version"] = SCHEMA_VERSION + 1
        return _write_table(p, cols, meta), "newer accelcal"
    if name == "unknown_source":
        meta["source"] = "mystery"
        return _write_table(p, cols, meta), "'source' is 'mystery'"
    if name == "missing_column":
        del cols["a_raw_y"]
        return _write_table(p, cols, meta), "required column 'a_raw_y' is missing"
    if name == "nan":
        cols["f_true_x"][17] = np.nan
        return _write_table(p, cols, meta), "column 'f_true_x' has a non-finite value nan at row 17"
    if name == "inf":
        cols["temp"][3] = np.inf
        return _write_table(p, cols, meta), "column 'temp' has a non-finite value inf at row 3"
    if name == "non_monotonic":
        cols["t"][50] = cols["t"][48]
        return _write_table(p, cols, meta), "column 't' is not strictly increasing at row 50"
    if name == "string_column":
        cols2 = dict(cols)
        cols2["a_raw_x"] = np.array(["a"] * len(cols["t"]))
        return _write_table(p, cols2, meta), "column 'a_raw_x' has non-numeric type"
    if name == "one_row":
        cols = {k: v[:1] for k, v in cols.items()}
        return _write_table(p, cols, meta), "at least 2"
    raise AssertionError(name)


BAD_CASES = ["missing", "folder", "not_parquet", "no_meta", "bad_json", "future_schema", "unknown_source",
             "missing_column", "nan", "inf", "non_monotonic", "string_column", "one_row"]


@pytest.mark.parametrize("case", BAD_CASES)
def test_bad_drive_file_exit_2_specific_message(case, tmp_path, drive_columns, capsys):
    path, expected = _case(case, tmp_path, drive_columns)
    before = sorted((p.name, p.read_bytes() if p.is_file() else None) for p in tmp_path.iterdir())
    with pytest.raises(BadInput) as exc:
        Drive.load(path)
    assert expected in str(exc.value)
    assert str(path) in str(exc.value)
    # Through the CLI (a command that reads drive files, with an output to write): exit 2, one line on
    # stderr naming the file and the problem, nothing on stdout; neither the load nor the command touched
    # the file or wrote an output.
    rc = main(["calibrate", str(path), "--trainer", "linear", "--save", str(tmp_path / "m.npz"), "--quiet"])
    out, err = capsys.readouterr()
    assert rc == 2 and out == "", (rc, out, err)
    assert len(err.strip().splitlines()) == 1 and expected in err and str(path) in err, err
    assert sorted((p.name, p.read_bytes() if p.is_file() else None) for p in tmp_path.iterdir()) == before


# --- importing a user's recording -------------------------------------------------------------

def _recording_csv(path, n=300):
    t = np.arange(n) / 50.0
    rng = np.random.default_rng(3)
    ax, ay, az, ref = rng.normal(size=(4, n))
    with open(path, "w") as fh:
        fh.write("time,ax,ay,az,ref\n")
        for row in zip(t, ax, ay, az, ref):
            fh.write(",".join(repr(float(v)) for v in row) + "\n")
    return t, ax, ref


def test_import_csv_round_trip_through_cli(tmp_path, capsys):
    src = tmp_path / "rec.csv"
    t, ax, ref = _recording_csv(src)
    out = tmp_path / "rec.parquet"
    rc = main(["import", str(src), "--map", "t=time,a_raw_x=ax,a_raw_y=ay,a_raw_z=az,a_enc=ref",
               "--out", str(out), "--json"])
    assert rc == 0
    res = json.loads(capsys.readouterr().out)
    assert res["rows"] == len(t)
    d = Drive.load(out)
    assert d.meta["source"] == "recording"
    np.testing.assert_array_equal(d["a_raw_x"], ax)
    np.testing.assert_array_equal(d["a_enc"], ref)


@pytest.mark.parametrize("mapping,expected", [
    ("t=time,a_raw_x=ax,a_raw_y=ay,a_raw_z=NOPE", "the file has no column 'NOPE'"),
    ("t=time,a_raw_x=ax,a_raw_y=ay", "required column 'a_raw_z' not found"),
    ("t=time,a_raw_q=ax", "unknown drive column 'a_raw_q'"),
    ("t=time,a_raw_x", "is not NAME=SOURCE_COLUMN"),
])
def test_import_bad_mapping_exit_2(tmp_path, capsys, mapping, expected):
    src = tmp_path / "rec.csv"
    _recording_csv(src)
    out = tmp_path / "o.parquet"
    out.write_bytes(b"precious")
    # --force: the mapping is what is refused, and even a forced replace keeps the file on a refusal
    rc = main(["import", str(src), "--map", mapping, "--out", str(out), "--force"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert expected in err and len(err.strip().splitlines()) == 1
    assert out.read_bytes() == b"precious"  # existing data never corrupted


def test_import_non_monotonic_recording(tmp_path):
    src = tmp_path / "rec.csv"
    src.write_text("t,a_raw_x,a_raw_y,a_raw_z\n0,1,2,3\n0.1,1,2,3\n0.05,1,2,3\n")
    with pytest.raises(BadInput, match="not strictly increasing at row 2"):
        import_table(src)


def test_import_non_numeric_column(tmp_path):
    src = tmp_path / "rec.csv"
    src.write_text("t,a_raw_x,a_raw_y,a_raw_z\n0,1,2,x\n0.1,1,2,y\n")
    with pytest.raises(BadInput, match="'a_raw_z'.*not numeric"):
        import_table(src)


def test_sim_required_names_are_the_public_contract():
    # Outside scripts rely on these exact names (issue #2).
    for name in ["t", "f_true_x", "a_kin_z", "w_true_y", "qw", "v", "enc_counts", "a_enc", "a_raw_x", "temp"]:
        assert name in SIM_REQUIRED


def test_band_limited_truth_columns_are_documented_and_optional(tmp_path, drive_columns):
    """f_band_* / a_band_* (issue 15): documented in m/s^2, written with their unit, and not
    required (an older simulated drive and a recording lack them)."""
    from accelcal.core.drive import COLUMNS

    band = [f"{p}_{a}" for p in ("f_band", "a_band") for a in "xyz"]
    for name in band:
        assert COLUMNS[name][0] == "m/s^2" and name not in SIM_REQUIRED
    cols = {**drive_columns, **{name: drive_columns["f_true_x"] for name in band}}
    p = Drive(cols, {"seed": 1}).save(tmp_path / "band.parquet")
    assert all(Drive.load(p).meta["units"][name] == "m/s^2" for name in band)
    assert Drive(dict(drive_columns), {"seed": 1}).save(tmp_path / "plain.parquet").exists()
