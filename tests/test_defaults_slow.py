"""The plain command over benchmarks/defaults.py's 12 pairs of every shipped preset x 5 weight seeds (issue 37),
slow: about 4 minutes on 2 cores, the drives simulated afresh. What is asserted is what holds; the closing
note of issue 37 gives the rest measured (LM worse than raw where the closed form on the same inputs is too,
and bands wider than 2x the row's RMSE)."""
import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _bench():
    spec = importlib.util.spec_from_file_location("bench_defaults", ROOT / "benchmarks" / "defaults.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_the_plain_command_over_twelve_pairs(tmp_path):
    bench = _bench()
    rows = []
    for pair in bench.PAIRS:
        preset, tr, te, u = pair
        train = bench.drive_file(tmp_path, preset, tr, u, seed=100 + u)
        test = bench.drive_file(tmp_path, preset, te, u, seed=200 + u)
        rows += bench.pair_rows(bench.plain_calibrate(train, test, "0,1,2,3,4"), pair)
    s = bench.summarize(rows)
    assert {r["preset"] for r in rows} == {"adxl355", "automotive", "consumer", "ideal", "iim42652", "paper",
                                           "tactical"}
    # never worse than raw where a map from the training drive can beat raw (the closed form on the same inputs does)
    assert s["lm_below_raw_where_linear_is"]["rows"] >= 20
    assert s["lm_below_raw_where_linear_is"]["lm_worse_rows"] == []
    # never much worse than its own closed form
    assert s["lm_over_fir_p95"] <= 1.05
    # the band neither vacuous on average nor far off
    assert 0.85 <= s["coverage_pooled"] <= 0.98
