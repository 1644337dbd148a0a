"""Issue 26: the band of plain `accelcal calibrate TRAIN --test TEST --json` (no extra flags: the turn-on
prior is read from the drives' sensor metadata) covers the next drive. One row's error is dominated by
ONE draw of the new power-up's offset, so a row's coverage is nearly all or nothing; the rate a band can
be held to is the one pooled over the rows (the wording proposed in the closing note)."""
from __future__ import annotations

import json

import pytest

from accelcal.cli import main
from accelcal.sim.pipeline import generate_drive

#: (scenario, preset, train seed, test seed, unit seed): consumer and automotive, of benchmarks/online.py
PAIRS = (("highway", "consumer", 3, 4, 3), ("merge", "automotive", 7, 8, 1), ("stop-and-go", "consumer", 0, 1, 0))


@pytest.mark.slow
def test_plain_calibrate_band_covers_the_next_drive_pooled(tmp_path, capsys):
    inside = rows = 0
    per_row = []
    for sc, preset, a, b, u in PAIRS:
        paths = []
        for s in (a, b):
            p = tmp_path / f"{sc}-{s}.parquet"
            generate_drive(sc, sensor=preset, seed=s, unit_seed=u).save(p)
            paths.append(str(p))
        capsys.readouterr()
        assert main(["calibrate", paths[0], "--test", paths[1], "--json", "--quiet"]) == 0
        res = json.loads(capsys.readouterr()[0])
        n = res["info"]["n_test"]
        for r in res["results"]:
            if r["unexcited"]:
                continue
            # an axis the training drive never moved gets its offset alone and no band (OFFSET-ONLY, '-' in the
            # table); the plain command calibrates all three axes since issue 37, and only such an axis lacks one
            assert (r["coverage_2sigma"] is None) == bool(r.get("train_unexcited")), r
            if r["coverage_2sigma"] is None:
                continue
            per_row.append((sc, r["axis"], r["coverage_2sigma"], r["sigma_mean"] / r["rmse"]))
            inside += r["coverage_2sigma"] * n
            rows += n
    pooled = inside / rows
    # the band covers and is no vacuous one: sigma within 3x the RMSE it has to cover on every row. Measured
    # with the plain command's defaults of issue 37 (xyz, 2026-12-25): 4 banded rows (highway x, z; merge x;
    # stop-and-go x; the other y/z rows OFFSET-ONLY), coverage 0.970, 1.000, 1.000, 0.983, pooled 0.985;
    # sigma / RMSE 0.92, 1.65, 1.59, 0.83. (Under paper/x: 0.99, 1.00, 0.98, pooled 0.982.)
    assert pooled >= 0.90, (pooled, per_row)
    assert all(ratio < 3.0 for *_, ratio in per_row), per_row
