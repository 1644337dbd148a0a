"""Bias and sensitivity curvature in temperature (issue 24): closed forms of the forward chain's new
terms, the oracle inverse undoing them, and an unchanged unit where they are zero."""
from __future__ import annotations

import numpy as np

from accelcal.sim.sensor import chain
from accelcal.sim.sensor.spec import G0
from accelcal.sim.sensor.spec_file import load_spec
from accelcal.sim.sensor.unit import unit_for

#: only the deterministic terms under test: no bias, scale, nonlinearity, misalignment or noise
BARE = {"bias.enabled": False, "scale.enabled": False, "misalignment.enabled": False, "noise.enabled": False,
        "temperature.bias_mg_per_k": [0.0, 0.0, 0.0], "temperature.scale_ppm_per_k": [0.0, 0.0, 0.0],
        "temperature.bias_3sigma_mg_per_k": [0.0, 0.0, 0.0], "temperature.scale_3sigma_ppm_per_k": [0.0, 0.0, 0.0]}
KB2 = [0.002, -0.001, 0.004]        # mg/K^2
KS2 = [3.0, -2.0, 1.0]              # ppm/K^2


def _units():
    flat = unit_for(load_spec("consumer", BARE), 1, 0)
    curved = unit_for(load_spec("consumer", {**BARE, "temperature.bias2_mg_per_k2": KB2,
                                             "temperature.scale2_ppm_per_k2": KS2}), 1, 0)
    return flat, curved


def test_curvature_adds_kb2_dT2_and_ks2_dT2_u():
    flat, curved = _units()
    rng = np.random.default_rng(0)
    u = rng.normal(size=(3, 500)) * 5.0
    dT = np.linspace(-35.0, 60.0, 500)
    diff = chain._forward(curved, u, dT) - chain._forward(flat, u, dT)
    want = (np.asarray(KB2)[:, None] * 1e-3 * G0 * dT ** 2 + np.asarray(KS2)[:, None] * 1e-6 * dT ** 2 * u)
    np.testing.assert_allclose(diff, want, rtol=1e-9, atol=1e-12)     # a difference of two outputs of ~20
    assert np.abs(diff).max() > 1e-2         # a term that matters at -10..85 degC: ~10 mg


def test_the_oracle_undoes_the_curvature():
    _, curved = _units()
    rng = np.random.default_rng(1)
    f = rng.normal(size=(400, 3)) * 4.0
    temp = np.linspace(-10.0, 85.0, 400)
    y = chain._forward(curved, f.T, temp - curved.spec.temperature.reference_c).T
    np.testing.assert_allclose(chain.oracle_correct(curved, y, temp), f, atol=1e-12)


def test_zero_curvature_is_the_unit_of_before():
    spec = load_spec("consumer")
    a = unit_for(spec, 3, 5)
    b = unit_for(load_spec("consumer", {"temperature.bias2_3sigma_mg_per_k2": [0.01, 0.01, 0.01]}), 3, 5)
    # a spread on the new term draws from its own stream: every other realized parameter is unchanged
    for k in ("bias", "turn_on", "scale", "k2", "k3", "cross", "tc_bias", "tc_scale"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)
    assert not a.tc_bias2.any() and b.tc_bias2.any()
