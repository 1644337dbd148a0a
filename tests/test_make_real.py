"""`make real` (issue 36): the real minute shipped in tests/data through import, calibrate, twin and compare,
as the README's quick start runs it; in `make test`. Its output goes to a temporary folder (REAL_OUT), with
the test's own interpreter's accelcal (BIN) and no venv stamp to rebuild (STAMP empty)."""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


@pytest.mark.skipif(shutil.which("make") is None, reason="no make")
def test_make_real_imports_calibrates_twins_and_compares(tmp_path):
    out = tmp_path / "real"
    r = subprocess.run(["make", "-s", "-C", str(REPO), "real", f"REAL_OUT={out}", f"BIN={Path(sys.executable).parent}",
                        "STAMP="], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    for name in ("real.parquet", "twin.parquet", "compare.png"):
        assert (out / name).stat().st_size > 10_000, name
    # calibrate scored every trainer against the fused pose in its band, over 5 folds, each below raw on x
    assert "scored against: f_ref" in r.stdout
    for trainer in ("lm", "fir", "linear"):
        row = re.search(rf"^{trainer}\s+x\s.*$", r.stdout, re.M)
        assert row and row.group(0).rstrip().endswith("BELOW-RAW"), row and row.group(0)
    # the twin is of the real drive, and compare read both on the half the vibration was not fitted on
    assert re.search(r"^A = .*real\.parquet: 29\.\d s", r.stdout, re.M), r.stdout[-3000:]
    assert re.search(r"^B = .*twin\.parquet: 29\.\d s", r.stdout, re.M)
