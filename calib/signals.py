"""The per-row signals of the online estimators (:mod:`accelcal.calib.standstill`,
:mod:`accelcal.calib.bias_kalman`), checked once at their boundary: one value per axis, columns of
the right shape and finite, each failure a :class:`accelcal.core.errors.BadInput` naming the field.
"""
from __future__ import annotations

import numpy as np

from accelcal.core.errors import BadInput
from accelcal.core.units import G0

#: standard gravity g_n, m/s^2 (3rd CGPM, 1901; BIPM SI Brochure): the default local g of |f| = g;
#: the one constant of :mod:`accelcal.core.units`
STANDARD_GRAVITY = G0


def per_axis(name: str, value, *, positive: bool) -> np.ndarray:
    try:
        arr = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    except (TypeError, ValueError):
        raise BadInput(f"must be one number or one per axis (x, y, z), got {value!r}", field=name) from None
    if not np.isfinite(arr).all() or (positive and not (arr > 0).all()):
        need = "finite and > 0" if positive else "finite"
        raise BadInput(f"must be {need} on every axis, got {arr.tolist()}", field=name)
    return arr


def column(name: str, value, shape: tuple[int, ...]) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise BadInput("is not numeric", field=name) from None
    if arr.shape != shape:
        raise BadInput(f"has shape {arr.shape}, expected {shape} (one row per row of 't')", field=name)
    bad = ~np.isfinite(arr)
    if bad.any():
        i = int(np.argmax(bad.reshape(len(arr), -1).any(axis=1)))
        raise BadInput(f"has a non-finite value at row {i}", field=name)
    return arr


def time_column(t) -> np.ndarray:
    """``t`` (s): numeric, one-dimensional, at least two rows, finite and strictly increasing."""
    try:
        t = np.asarray(t, dtype=float)
    except (TypeError, ValueError):
        raise BadInput("is not numeric", field="t") from None
    if t.ndim != 1 or len(t) < 2:
        raise BadInput(f"must be one-dimensional with at least 2 rows, got shape {t.shape}", field="t")
    t = column("t", t, (len(t),))
    dt = np.diff(t)
    if (dt <= 0).any():
        i = int(np.argmax(dt <= 0))
        raise BadInput(f"is not strictly increasing at row {i + 1} ({t[i]!r} -> {t[i + 1]!r})", field="t")
    return t


def inputs(t, a, enc_counts, w, *, a_name: str = "a", w_name: str = "w"):
    """``(t, a, counts, w)`` of an online estimator, each checked: the time base
    (:func:`time_column`), the accelerometer (n, 3), the encoder counts (n,) and the gyro (n, 3),
    the last two None when not given; ``a_name`` / ``w_name`` are the fields a BadInput names."""
    t = time_column(t)
    n = len(t)
    return (t, column(a_name, a, (n, 3)), None if enc_counts is None else column("enc_counts", enc_counts, (n,)),
            None if w is None else column(w_name, w, (n, 3)))
