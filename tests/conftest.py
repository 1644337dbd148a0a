"""Shared test fixtures: small synthetic drives built directly from the schema."""
from __future__ import annotations

import os

import numpy as np
import pytest

# Keep the suite from oversubscribing the 2 CI cores.
os.environ.setdefault("OMP_NUM_THREADS", "1")


def make_columns(n: int = 200, rate: float = 100.0, seed: int = 0) -> dict[str, np.ndarray]:
    """Every SIM_REQUIRED column, physically consistent enough for format tests."""
    from accelcal.core.drive import SIM_REQUIRED

    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate
    cols = {c: rng.normal(size=n) for c in SIM_REQUIRED}
    cols["t"] = t
    cols["f_true_z"] = 9.80665 + 0.01 * rng.normal(size=n)
    cols["qw"], cols["qx"], cols["qy"], cols["qz"] = np.ones(n), np.zeros(n), np.zeros(n), np.zeros(n)
    cols["enc_counts"] = np.cumsum(rng.integers(0, 3, size=n)).astype(np.int64)
    cols["temp"] = 25.0 + 0.01 * t
    return cols


@pytest.fixture
def drive_columns():
    return make_columns()


@pytest.fixture
def sim_drive(drive_columns):
    from accelcal.core.drive import Drive

    return Drive(drive_columns, {"scenario": "unit-test", "seed": 0, "vehicle": "none",
                                 "sensor": {"preset": "ideal"}, "source": "sim"})


def _same_numbers(a, b, rel: float = 1e-12, path: str = "") -> list[str]:
    """Where two JSON results differ, wall-clock keys (``*seconds*``, ``wall*``) left out and floats equal to
    ``rel``: a result scheduled differently (a worker pool) must give the same numbers, and BLAS in a process
    with other threads may differ in the last bit of a long sum (1e-16 relative)."""
    if isinstance(a, dict) and isinstance(b, dict):
        keys = [k for k in {**a, **b} if not ("seconds" in k or k.startswith("wall"))]
        return [d for k in keys for d in _same_numbers(a.get(k), b.get(k), rel, f"{path}/{k}")]
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: lengths {len(a)} and {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in _same_numbers(x, y, rel, f"{path}[{i}]")]
    if isinstance(a, float) and isinstance(b, float):
        return [] if a == b or abs(a - b) <= rel * max(abs(a), abs(b)) else [f"{path}: {a!r} != {b!r}"]
    return [] if a == b else [f"{path}: {a!r} != {b!r}"]


@pytest.fixture
def same_numbers():
    """``same_numbers(a, b)`` -> the list of paths where the two results differ (empty: the same)."""
    return _same_numbers
