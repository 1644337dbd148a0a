"""A row without a band (an offset-only axis: its training truth never moved, calib/stages/unexcited.py)
has no coverage: None in the JSON and '-' in every table, offline and online alike (issue 37: the demo's
and paper's online tables printed 0.0 there, the online rescoring counting every row outside a NaN band)."""
import json

import numpy as np
import pytest

from accelcal.calib.api import calibrate
from accelcal.calib.online import rescore
from accelcal.calib.synthetic import BIAS, C_TRUE, synthetic_drive
from accelcal.core.drive import Drive
from accelcal.evaluate.demo_summary import short_table
from accelcal.evaluate.repeat import aggregate


def _flat_y(d: Drive, level: float = 0.3) -> Drive:
    """``d`` with a y truth that never moves (the raw y its corruption of that constant, plus noise)."""
    cols = dict(d.columns)
    f = np.stack([d["f_true_x"], np.full(d.n, level), d["f_true_z"]], axis=1)
    cols["f_true_y"] = f[:, 1]
    cols["a_raw_y"] = f @ C_TRUE[1] + BIAS[1] + np.random.default_rng(0).normal(0.0, 0.02, d.n)
    return Drive(cols, dict(d.meta))


@pytest.fixture(scope="module")
def reports():
    train, test = _flat_y(synthetic_drive(3000, seed=4)), synthetic_drive(3000, seed=6)
    off = calibrate([train], test=[test], trainers="fir,linear,none", features="taps", axes="xy",
                    turn_on_sigma=0.01)
    return off, rescore(off, [test], "standstill", gravity=9.81)


def cell(table: str, header: str, *key: str) -> str:
    """The cell under ``header`` (right-aligned columns: the header's last character marks the column's
    end) in the row whose first tokens are ``key``."""
    lines = table.splitlines()
    head = next(ln for ln in lines if ln.startswith("trainer"))
    end = head.index(header) + len(header)
    row = next(ln for ln in lines if ln.split()[:len(key)] == list(key))
    return row[:end].split()[-1]


def test_an_offset_only_axis_has_no_coverage_offline_or_online(reports):
    off, on = reports
    assert off.info["train_unexcited"] == "y"
    for rep in (off, on):
        for t in ("fir", "linear"):
            assert rep.row(t, "y")["coverage_2sigma"] is None, (rep.info.get("online"), t)
            assert rep.row(t, "y")["sigma_mean"] is None
            assert rep.row(t, "x")["coverage_2sigma"] is not None       # x has its band
    assert on.row("fir", "y")["online"] == "standstill"
    # JSON: null, not 0.0
    assert json.loads(json.dumps(on.to_dict()))["results"][1]["coverage_2sigma"] is None


def test_every_table_prints_a_dash_where_a_row_has_no_band(reports):
    off, on = reports
    for rep in (off, on):
        agg = aggregate([rep, rep])       # the repeat table: calibrate --repeat, demo --verbose
        short = "\n".join(short_table(agg.rows, ("x", "y")))     # the demo's
        for table, head, key in ((rep.table(), "cov2s", ("fir", "{a}")), (agg.table(), "cov2s", ("fir", "{a}")),
                                 (short, "cov {a}", ("fir",))):
            got = {a: cell(table, head.format(a=a), *(k.format(a=a) for k in key)) for a in "xy"}
            assert got["y"] == "-" and got["x"] not in ("-", "0.0", "0.000"), (rep.info.get("online"), got, table)
