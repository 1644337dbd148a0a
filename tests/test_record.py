"""The typed drive record (issue 35): what a drive's metadata says, read once at load, with the truth
in a part only the evaluation layer reads; the calibrator's view without it; drives written before
the seed tree still load."""
from __future__ import annotations

import dataclasses
import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from accelcal.calib.drive_offsets import power_up_key
from accelcal.calib.protocol import sample_rate, unit_of
from accelcal.cli import main
from accelcal.core.drive import META_KEY, Drive, import_table
from accelcal.core.errors import BadInput
from accelcal.core.record import TRUTH_COLUMNS, TRUTH_META, VIEW_KEY, calib_view
from accelcal.evaluate.oracle import oracle_estimate, true_turn_on
from accelcal.sim.pipeline import generate_drive


@pytest.fixture(scope="module")
def drive():
    return generate_drive("stop-and-go", seed=1, duration=10.0, sensor="consumer", unit_seed=4)


def test_the_record_says_what_the_metadata_says(drive):
    r, m = drive.record, drive.meta
    assert r.provenance.kind == "simulated" and r.provenance.scenario == "stop-and-go"
    assert r.provenance.layout == "current" and r.provenance.truth_mode == "kinematic"
    assert dataclasses.asdict(r.seeds) == {k: m["seeds"][k] for k in ("unit_seed", "scenario", "scenario_key",
                                                                        "seed", "power_up")}
    assert r.sensor.name == m["sensor"]["name"] == "consumer" and r.sensor.section("output")["range_g"] == 16.0
    assert r.odr_hz == m["odr_hz"] and r.gravity == m["vehicle"]["gravity"]
    assert r.unit == ("consumer", 4) and r.power_up == ("consumer", 4, m["seeds"]["power_up"])
    enc = r.reference("encoder")
    assert enc.columns == ("a_enc",) and enc.band_hz == pytest.approx((0.0, 0.675 / m["encoder"]["window_s"]))
    # the truth part: every truth column the simulator wrote, the unit as drawn; and none of it elsewhere
    assert set(r.truth.columns) == {c for c in drive.columns if c in TRUTH_COLUMNS}
    assert {"f_true_x", "f_band_x", "a_kin_x", "a_band_x", "w_true_x", "temp_true", "qw", "v"} <= set(r.truth.columns)
    assert list(r.truth.turn_on()) == m["sensor"]["realized"]["turn_on"]
    assert "true_radius" not in r.encoder and "wheel_radius" not in r.vehicle["params"]
    assert r.truth.meta["encoder.true_radius"] == m["encoder"]["true_radius"]
    # read-only: the record is frozen, its tables too
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.odr_hz = 1.0
    with pytest.raises(TypeError):
        r.sensor.spec["output"]["range_g"] = 2.0
    # the accessors that used to walk the dict agree with it
    assert sample_rate(drive) == m["odr_hz"] and unit_of(drive) == ("consumer", 4)
    assert power_up_key(drive, 0) == ("power_up", "consumer", 4, m["seeds"]["power_up"])


def test_the_calibrators_view_has_no_truth(drive):
    before = json.dumps(drive.meta, sort_keys=True)
    view = calib_view(drive, keep=("a_band_x",))
    assert not {c for c in view.columns if c in TRUTH_COLUMNS} - {"a_band_x"}
    assert {c for c in drive.columns if c not in TRUTH_COLUMNS} <= set(view.columns)
    assert view.record.truth is None and "realized" not in view.meta["sensor"]
    assert "realized" not in view.meta["sensor"]["gyro"] and "true_radius" not in view.meta["encoder"]
    for path in TRUTH_META:
        cur = view.meta
        for k in path[:-1]:
            cur = cur.get(k, {}) if isinstance(cur, dict) else {}
        assert path[-1] not in cur, path
    assert view.meta[VIEW_KEY] == {"kept": ["a_band_x"]}
    # what a calibrator needs stays: spec, seeds, encoder settings, the car, the rate
    assert view.record.unit == drive.record.unit and view.record.power_up == drive.record.power_up
    assert view.record.reference("encoder") == drive.record.reference("encoder")
    assert view["a_raw_x"] is drive["a_raw_x"]                      # no copy of the columns
    # a drive derived from the view (the levelled encoder is made so) has no truth either
    derived = Drive({**view.columns, "extra": np.zeros(view.n)}, dict(view.meta), view.path)
    assert derived.record.truth is None
    assert oracle_estimate(view) is None and oracle_estimate(drive) is not None
    # the original is untouched
    assert json.dumps(drive.meta, sort_keys=True) == before and drive.record.truth is not None


def _old_layout(tmp_path, drive):
    """The drive as main 156913f^ wrote it: no seed tree (a top-level ``unit_seed``, no power-up), no
    band-limited truth, no temperature reading, no gyro, a sensor record without a temperature sensor."""
    keep = ("t", "f_true_x", "f_true_y", "f_true_z", "a_kin_x", "a_kin_y", "a_kin_z", "w_true_x", "w_true_y",
            "w_true_z", "x", "y", "z", "qw", "qx", "qy", "qz", "v", "enc_counts", "a_enc",
            "a_raw_x", "a_raw_y", "a_raw_z", "temp")
    m = drive.meta
    sensor = {k: m["sensor"][k] for k in ("name", "spec", "spec_source", "realized", "units")}
    meta = {"schema_version": 1, "source": "sim", "software_version": "0.0.9", "scenario": m["scenario"],
            "seed": m["seed"], "unit_seed": m["unit_seed"], "duration": m["duration"], "vehicle": m["vehicle"],
            "truth_mode": m["truth_mode"], "physics_hz": m["physics_hz"], "odr_hz": m["odr_hz"], "sensor": sensor,
            "temperature": {"start_c": 20.0, "end_c": 45.0, "tau_s": 600.0},
            "encoder": {"ppr": 200, "radius": 0.31, "method": "savgol", "window_s": 0.5, "polyorder": 2,
                        "rmse_vs_a_kin_x": 0.05, "reference": "a_kin_x"},
            "tracking": m["tracking"], "reference_sha256": m["reference_sha256"], "reference": m["reference"]}
    table = pa.table({c: drive[c] for c in keep})
    path = tmp_path / "old.parquet"
    pq.write_table(table.replace_schema_metadata({META_KEY: json.dumps(meta).encode()}), path)
    return path, meta


def test_a_drive_written_before_the_seed_tree_loads(tmp_path, drive):
    path, meta = _old_layout(tmp_path, drive)
    old = Drive.load(path)
    r = old.record
    assert r.provenance.layout == "pre-seeds" and r.provenance.software_version == "0.0.9"
    assert r.seeds.unit_seed == 4 and r.seeds.seed == 1 and r.seeds.power_up is None
    assert r.seeds.scenario == "stop-and-go" and r.seeds.scenario_key is None
    assert unit_of(old) == ("consumer", 4)
    assert power_up_key(old, 3) == ("drive", 3)            # no power-up recorded: the drive is its own
    assert "f_band_x" not in r.truth.columns and "f_true_x" in r.truth.columns
    assert list(r.truth.turn_on()) == meta["sensor"]["realized"]["turn_on"]
    assert r.reference("encoder").band_hz == pytest.approx((0.0, 1.35))
    assert oracle_estimate(old) is not None                   # the oracle reads the old unit record
    # and the current layout is read as current
    assert drive.record.provenance.layout == "current"


def _with_meta(tmp_path, drive, edit):
    meta = json.loads(json.dumps(drive.meta))
    edit(meta)
    path = tmp_path / "bad.parquet"
    pq.write_table(pa.table({c: drive[c] for c in drive.columns})
                   .replace_schema_metadata({META_KEY: json.dumps(meta).encode()}), path)
    return path


@pytest.mark.parametrize("edit,key", [
    (lambda m: m["seeds"].update(unit_seed="three"), "seeds.unit_seed"),
    (lambda m: m["seeds"].update(power_up=-1), "seeds.power_up"),
    (lambda m: m.update(odr_hz=0), "odr_hz"),
    (lambda m: m["sensor"].update(spec=[1, 2]), "sensor.spec"),
    (lambda m: m["sensor"].update(name=5), "sensor.name"),
    (lambda m: m["vehicle"].update(gravity="g"), "vehicle.gravity"),
    (lambda m: m["encoder"].update(window_s=-0.5), "encoder.window_s"),
    (lambda m: m.update(references=[{"name": "pose", "columns": ["f_ref_x"], "band_hz": [0, 1]}]), "references[0]"),
    (lambda m: m.update(events={"t": 1}), "events"),
])
def test_bad_metadata_is_refused_at_load_naming_file_and_key(tmp_path, drive, capsys, edit, key):
    path = _with_meta(tmp_path, drive, edit)
    with pytest.raises(BadInput) as e:
        Drive.load(path)
    assert str(path) in str(e.value) and repr(key) in str(e.value)
    assert main(["drives", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and repr(key) in err[0]


def test_a_reference_the_drive_lists_is_read_with_its_band(tmp_path, drive):
    cols = {**drive.columns, **{f"f_ref_{a}": drive[f"f_band_{a}"] + 0.01 for a in "xyz"}}
    meta = {**drive.meta, "references": [{"name": "pose", "columns": ["f_ref_x", "f_ref_y", "f_ref_z"],
                                          "band_hz": [0.0, 1.0], "source": "fused pose"}]}
    r = Drive(cols, meta).record
    ref = r.reference("pose")
    assert ref.columns == ("f_ref_x", "f_ref_y", "f_ref_z") and ref.band_hz == (0.0, 1.0)
    assert ref.settings["source"] == "fused pose" and "f_ref_x" not in r.truth.columns


def test_an_imported_recording_has_provenance_and_no_truth(tmp_path):
    path = tmp_path / "log.csv"
    t = np.arange(300) / 100.0
    path.write_text("time,ax,ay,az\n" + "\n".join(f"{x},{0.1 * x},{0.0},{9.8}" for x in t))
    rec = import_table(path, "t=time,a_raw_x=ax,a_raw_y=ay,a_raw_z=az").record
    assert rec.provenance.kind == "imported" and rec.provenance.imported_from == "log.csv"
    assert dict(rec.provenance.mapping) == {"t": "time", "a_raw_x": "ax", "a_raw_y": "ay", "a_raw_z": "az"}
    assert rec.truth is None and rec.seeds.unit_seed is None and rec.seeds.power_up is None and rec.unit is None
    assert rec.references == () and rec.sensor is None


def test_the_true_turn_on_is_the_evaluation_layers(drive):
    """The oracle puts the drawn turn-on beside the fitted offsets; the calibrator's summary has none."""
    other = generate_drive("stop-and-go", seed=2, duration=10.0, sensor="consumer", unit_seed=4)
    fit = {"axes": ["x", "z"], "members": [[1], [0]]}
    b = np.array([other.meta["sensor"]["realized"]["turn_on"], drive.meta["sensor"]["realized"]["turn_on"]])[:, [0, 2]]
    assert np.array_equal(true_turn_on([drive, other], fit), b - b.mean(0))
    assert true_turn_on([calib_view(drive), other], fit) is None
