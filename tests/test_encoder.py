"""Wheel encoder: quantization, differentiators, error falling with resolution."""
from __future__ import annotations

import numpy as np
import pytest

from accelcal.core.errors import BadInput
from accelcal.sim.sensor import encoder
from accelcal.sim.path import manoeuvres
from accelcal.sim.vehicle import truth
from accelcal.sim.vehicle import car as vehicle


def test_counts_are_whole_pulses():
    ppr = 200
    step = 2 * np.pi / ppr
    ang = np.array([0.0, 0.5 * step, step, 1.999 * step, 2 * step, 10 * 2 * np.pi])
    assert encoder.counts(ang, ppr).tolist() == [0, 0, 1, 1, 2, 2000]
    assert encoder.counts(ang, ppr).dtype == np.int64


@pytest.mark.parametrize("method", encoder.METHODS)
def test_differentiator_is_exact_on_a_parabola(method):
    """Without quantization (huge ppr) constant acceleration comes back exactly (SG of order 2
    reproduces quadratics; the low-pass passes DC)."""
    fs, a = 100.0, -3.0
    t = np.arange(0, 20, 1 / fs)
    s = 30.0 * t + 0.5 * a * t ** 2 + 1000.0
    spec = encoder.EncoderSpec(ppr=10**6, radius=0.31, method=method)
    n = s / (2 * np.pi * spec.radius / spec.ppr)        # fractional counts: no quantization
    acc = encoder.acceleration(n, fs, spec)
    inner = slice(200, -200)
    assert np.abs(acc[inner] - a).max() < 1e-6


@pytest.fixture(scope="module")
def accel_brake():
    tr = truth.compute_truth(manoeuvres.build("accel-brake", 60.0, {}, 0), "kinematic",
                             vehicle=None)
    idx = np.arange(9, len(tr.t), 10)          # 100 Hz output instants
    return tr, idx


@pytest.mark.parametrize("method", encoder.METHODS)
def test_rmse_falls_as_pulses_per_revolution_grow(accel_brake, method):
    tr, idx = accel_brake
    a_true = tr.a_kin[idx, 0]                   # straight drive: the imu's x is the wheel's
    errs = []
    for ppr in (50, 200, 1000):
        spec = encoder.EncoderSpec(ppr=ppr, radius=vehicle.load().params.wheel_radius, method=method)
        _, a = encoder.simulate(tr.wheel_angle[idx], 100.0, spec)
        # the drive's interior: the filters' end transients are reported apart (encoder.error_summary)
        errs.append(encoder.error_summary(a, a_true, tr.t[idx])["rmse_vs_a_kin_x_interior"])
    assert errs[0] > errs[1] > errs[2]
    assert errs[1] < 0.15                        # 200 PPR: a usable reference (m/s^2)


@pytest.mark.parametrize("kw, match", [({"ppr": 0}, "pulses"), ({"ppr": 2.5}, "pulses"),
                                       ({"method": "magic"}, "method"), ({"window_s": -1.0}, "window")])
def test_bad_spec_is_bad_input(kw, match):
    with pytest.raises(BadInput, match=match):
        encoder.EncoderSpec(**kw).validate()


def test_too_short_for_the_window_is_bad_input():
    with pytest.raises(BadInput, match="window"):
        encoder.acceleration(np.arange(10), 100.0, encoder.EncoderSpec())
