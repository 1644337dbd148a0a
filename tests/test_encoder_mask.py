"""Issue 27 (part): ``calibrate --reference encoder`` leaves the encoder's first and last second of
each training drive out of training by default; a drive whose first second is bad then trains to
the same map as a clean one, and without the mask it does not."""
from __future__ import annotations

import json

import numpy as np

from accelcal.calib.api import calibrate
from accelcal.calib.protocol import ENCODER_ENDS_S
from accelcal.cli import main
from accelcal.core.drive import Drive
from accelcal.sim.pipeline import generate_drive
from accelcal.sim.sensor.encoder import ENDS_S


def _drives():
    kw = dict(sensor="consumer", truth="kinematic", unit_seed=1, duration=40.0)
    train = generate_drive("accel-brake", seed=1, **kw)
    test = generate_drive("accel-brake", seed=2, **kw)
    bad = dict(train.columns)
    enc = bad["a_enc"].copy()
    enc[train["t"] < train["t"][0] + 1.0] += 5.0          # a logger's start-up: 5 m/s^2 off for 1 s
    bad["a_enc"] = enc
    return train, Drive(bad, dict(train.meta)), test


def _fit(train, test, **kw):
    rep = calibrate([train], test=[test], trainers=("fir",), reference="encoder", features="taps", axes="x",
                    with_uncertainty=False, drive_offsets=False, **kw)
    return rep, rep.models["fir"].params


def test_a_bad_first_second_is_not_trained_on_by_default():
    clean, bad, test = _drives()
    rep_c, p_clean = _fit(clean, test)
    rep_b, p_bad = _fit(bad, test)
    np.testing.assert_array_equal(p_bad, p_clean)            # the bad second never reached the fit
    n_end = int((clean["t"] < clean["t"][0] + 1.0).sum() + (clean["t"] > clean["t"][-1] - 1.0).sum())
    assert rep_b.info["encoder_ends"] == {"seconds": 1.0, "rows": {"drive[0]": n_end}}
    rep_0, p_kept = _fit(bad, test, encoder_ends_s=0.0)
    assert rep_0.info["encoder_ends"] is None
    assert not np.allclose(p_kept, p_clean)
    assert rep_0.rows[0]["rmse"] > 1.5 * rep_b.rows[0]["rmse"]   # trained on the bad second: worse on the next drive
    assert "LEFT OUT the first and last 1 s" in rep_b.table()


def test_the_mask_is_the_simulators_ends_span_and_only_for_the_encoder():
    assert ENCODER_ENDS_S == ENDS_S
    clean, _, test = _drives()
    rep = calibrate([clean], test=[test], trainers=("fir",), reference="truth", features="taps", axes="x",
                    with_uncertainty=False)
    assert rep.info["encoder_ends"] is None


def test_encoder_ends_flag(tmp_path, capsys):
    """``--encoder-ends 2`` leaves 2 s out at each end: a drive spoilt between 1.2 and 1.8 s (inside 2 s,
    outside the default 1 s) then fits the clean drive's model to the bit, and the spoilt span does
    reach a fit that leaves only the default second out."""
    clean, _, test = _drives()
    t = clean["t"]
    late = dict(clean.columns)
    late["a_enc"] = np.where((t >= t[0] + 1.2) & (t < t[0] + 1.8), late["a_enc"] + 5.0, late["a_enc"])
    late = Drive(late, dict(clean.meta))
    assert not np.array_equal(_fit(late, test)[1], _fit(clean, test)[1])    # the default 1 s keeps it in
    test.save(tmp_path / "test.parquet")
    res = {}
    for name, d in (("clean", clean), ("late", late)):
        d.save(tmp_path / f"{name}.parquet")
        args = ["calibrate", str(tmp_path / f"{name}.parquet"), "--test", str(tmp_path / "test.parquet"),
                "--trainer", "fir", "--reference", "encoder", "--features", "taps", "--quiet", "--json",
                "--save", str(tmp_path / f"{name}.npz")]
        assert main(args + ["--encoder-ends", "2"]) == 0
        res[name] = json.loads(capsys.readouterr()[0])
    n_end = int((t < t[0] + 2.0).sum() + (t > t[-1] - 2.0).sum())
    assert res["late"]["info"]["encoder_ends"] == {"seconds": 2.0, "rows": {str(tmp_path / "late.parquet"): n_end}}
    assert [r["rmse"] for r in res["late"]["results"]] == [r["rmse"] for r in res["clean"]["results"]]
    with np.load(tmp_path / "late.npz") as a, np.load(tmp_path / "clean.npz") as b:
        assert sorted(a.files) == sorted(b.files)
        for k in a.files:
            if a[k].dtype.kind in "fiub":
                np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    assert main(args + ["--encoder-ends", "-1"]) == 2
    err = json.loads(capsys.readouterr()[0])["error"]
    assert err["field"] == "--encoder-ends"
