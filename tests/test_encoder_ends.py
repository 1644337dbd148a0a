"""The encoder reference's error over a drive's interior and its ends, apart (issue 17).

Savitzky-Golay with ``mode="interp"`` evaluates one end window's quadratic off centre; on a
motion of constant jerk j its curvature is exactly the acceleration at the window's centre (a
least-squares quadratic on a symmetric window takes the cubic's t^3 term into its linear term),
so the first half window reads j * t_centre and is off by up to j * window_s / 2 at the first
sample: the mechanism behind the ends' larger error that the metadata now reports apart."""
from __future__ import annotations

import math

import numpy as np
import pytest

from accelcal.core.errors import BadInput
from accelcal.sim.sensor import encoder
from accelcal.sim.pipeline import generate_drive

KEYS = {"rmse_vs_a_kin_x", "rmse_vs_a_kin_x_interior", "rmse_vs_a_kin_x_ends", "ends_s"}


def test_split_on_a_known_error():
    t = np.arange(1000) / 100.0                     # 10 s at 100 Hz
    err = np.where((t < 1.0) | (t[-1] - t < 1.0), 0.4, 0.1)
    got = encoder.error_summary(err + 2.0, np.full_like(t, 2.0), t)
    assert set(got) == KEYS and got["ends_s"] == encoder.ENDS_S == 1.0
    assert got["rmse_vs_a_kin_x_interior"] == pytest.approx(0.1, rel=1e-12)
    assert got["rmse_vs_a_kin_x_ends"] == pytest.approx(0.4, rel=1e-12)
    n_end = int(np.count_nonzero(err == 0.4))       # 100 + 100 rows
    assert n_end == 200
    assert got["rmse_vs_a_kin_x"] == pytest.approx(math.sqrt((n_end * 0.16 + 800 * 0.01) / 1000), rel=1e-12)
    assert got["rmse_vs_a_kin_x"] == encoder.rmse(err + 2.0, np.full_like(t, 2.0))


def test_short_drive_has_no_interior_and_bad_lengths_are_bad_input():
    t = np.arange(150) / 100.0                      # 1.5 s: every row within 1 s of an end
    got = encoder.error_summary(np.ones(150), np.zeros(150), t)
    assert got["rmse_vs_a_kin_x_interior"] is None and got["rmse_vs_a_kin_x_ends"] == 1.0
    with pytest.raises(BadInput, match="equally long"):
        encoder.error_summary(np.ones(10), np.zeros(10), t)


def test_interp_edges_read_the_end_windows_centre_on_constant_jerk():
    fs, j = 100.0, 2.0
    t = np.arange(0, 10, 1 / fs)
    spec = encoder.EncoderSpec(ppr=10**6, radius=0.31)
    n = (j * t ** 3 / 6) / (2 * np.pi * spec.radius / spec.ppr)      # fractional counts: no quantization
    acc = encoder.acceleration(n, fs, spec)
    h = (int(round(spec.window_s * fs)) | 1) // 2
    np.testing.assert_allclose(acc[:h + 1], j * t[h], atol=1e-6)       # held at the first window's centre
    np.testing.assert_allclose(acc[h:-h], j * t[h:-h], atol=1e-6)      # the interior is exact
    assert acc[0] - j * t[0] == pytest.approx(j * spec.window_s / 2, rel=1e-9)


def test_drive_metadata_reports_interior_and_ends_from_its_own_columns():
    """highway-env's ego brakes from t = 0: the first second dominates the whole-drive figure
    (measured, seed 0, 8 s kinematic: whole 0.24, interior 0.07, ends 0.47 m/s^2)."""
    d = generate_drive("highway", duration=8.0, seed=0)
    m = d.meta["encoder"]
    assert KEYS <= set(m)
    again = encoder.error_summary(d["a_enc"], d["a_kin_x"], d.t)
    assert {k: m[k] for k in KEYS} == again
    assert m["rmse_vs_a_kin_x"] == encoder.rmse(d["a_enc"], d["a_kin_x"])
    inner = (d.t - d.t[0] >= 1.0) & (d.t[-1] - d.t >= 1.0)
    assert m["rmse_vs_a_kin_x_interior"] == pytest.approx(encoder.rmse(d["a_enc"][inner], d["a_kin_x"][inner]))
    assert m["rmse_vs_a_kin_x_ends"] > 3 * m["rmse_vs_a_kin_x_interior"]
