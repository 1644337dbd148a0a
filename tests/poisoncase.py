"""What a truth-poisoning test does, written once (tests/test_truth_poisoning.py, tests/test_poison_matrix.py).

A simulated drive's truth part is :data:`accelcal.core.record.TRUTH_COLUMNS` (the motion, the true
rate ``w_true_*``, the die temperature, the pose, ...) and :data:`accelcal.core.record.TRUTH_META`
(the unit's realized parameters and what else the simulator drew): the lists
:func:`accelcal.core.record.calib_view` strips. :func:`poisoned` sets the part a call may not read to
NaN (NaN propagates: a read shows in every number downstream); :func:`same` says where two results
differ bit for bit.
"""
from __future__ import annotations

import copy
import math

import numpy as np
import torch

from accelcal.core.drive import Drive
from accelcal.core.record import TRUTH_COLUMNS, TRUTH_META


def nan_like(v):
    """A metadata value with every number NaN (lists and tables kept in shape)."""
    if isinstance(v, dict):
        return {k: nan_like(x) for k, x in v.items()}
    if isinstance(v, list):
        return [nan_like(x) for x in v]
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return math.nan
    return v


def poisoned(d: Drive, scored: tuple[str, ...], rng, keep: tuple[str, ...] = ()) -> Drive:
    """``d`` with its truth columns NaN but ``keep`` (left as they are: the training target a call chose
    on purpose, ``reference="truth"``) and ``scored`` (the scoring truth: other finite values, since it
    must be finite to be scored and a fit that read it would move), and every :data:`TRUTH_META` entry
    of its metadata NaN. Returns the drive; ``poisoned.last`` holds (columns, metadata paths) hit."""
    cols = dict(d.columns)
    hit = [c for c in TRUTH_COLUMNS if c in cols and c not in keep]
    for c in hit:
        cols[c] = rng.normal(size=d.n) * 50.0 if c in scored else np.full(d.n, np.nan)
    meta = copy.deepcopy(d.meta)
    found = []
    for path in TRUTH_META:
        cur = meta
        for k in path[:-1]:
            cur = cur.get(k) if isinstance(cur, dict) else None
        if isinstance(cur, dict) and path[-1] in cur:
            cur[path[-1]] = nan_like(cur[path[-1]])
            found.append(path)
    assert "turn_on" in meta["sensor"]["realized"] and math.isnan(meta["sensor"]["realized"]["turn_on"][0])
    poisoned.last = (hit, found)
    return Drive(cols, meta, d.path)


def same(a, b, path=""):
    """Where two nested results differ bit for bit (NaN equal to NaN), as a list of paths."""
    if isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            return [f"{path}: keys {sorted(a)} != {sorted(b)}"]
        return [d for k in a if not clock(k) for d in same(a[k], b[k], f"{path}/{k}")]
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        if len(a) != len(b):
            return [f"{path}: lengths {len(a)} != {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in same(x, y, f"{path}[{i}]")]
    if torch.is_tensor(a) or torch.is_tensor(b):
        a, b = np.asarray(torch.as_tensor(a).detach().cpu()), np.asarray(torch.as_tensor(b).detach().cpu())
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        ok = a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
        return [] if ok else [f"{path}: arrays differ"]
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return []
    if hasattr(a, "__dict__") and not isinstance(a, type) and type(a) is type(b) and path.count("/") < 12:
        return same(vars(a), vars(b), f"{path}.{type(a).__name__}")    # a dataclass or an object of state
    return [] if a == b else [f"{path}: {a!r} != {b!r}"]


def clock(key) -> bool:
    """Wall-clock keys (``seconds``, ``wall_s``, ...): they differ between any two runs."""
    return isinstance(key, str) and ("seconds" in key or key.startswith("wall"))


def model_state(m) -> dict:
    """Everything a fitted model holds (parameters, band, offsets, online state, stop reason, ...)."""
    return dict(vars(m))
