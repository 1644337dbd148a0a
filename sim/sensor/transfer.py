"""The deterministic transfer of one unit, per sensed axis, and its inverse with the unit's true
parameters: the forward terms of :mod:`accelcal.sim.sensor.chain` (its module docstring: the
chain, ``y_i = (1 + s_i + ks_i dT + ks2_i dT^2) u_i + k2_i u_i^2 + ... + VRE_i P_i``) beside
:func:`oracle_correct`, which undoes them, so the two are read and changed together.

:func:`_forward` is what :func:`accelcal.sim.sensor.chain.simulate` applies between the axes
matrix and the noise; :func:`oracle_correct` is the oracle the floors use
(:mod:`accelcal.evaluate`); :func:`branch_of` is the thermal hysteresis branch both need.
"""
from __future__ import annotations

import numpy as np

from accelcal.core.errors import BadInput

from accelcal.sim.sensor.thermal import hysteresis_branch
from accelcal.sim.sensor.unit import SensorUnit, micro_nonlinearity


def branch_of(unit: SensorUnit, temp: np.ndarray) -> np.ndarray | None:
    """The hysteresis branch at the output instants, None when the unit has no hysteresis."""
    if not np.any(unit.hyst):
        return None
    return hysteresis_branch(temp, unit.spec.temperature.hysteresis_width_k)


def _forward(unit: SensorUnit, u: np.ndarray, dT: np.ndarray, branch: np.ndarray | None = None,
             power: np.ndarray | None = None) -> np.ndarray:
    """The deterministic terms on sensed-axis force ``u`` (3, n): scale(T), nonlinearity, g^2
    cross-coupling, micro-nonlinearity, bias(T), hysteresis (``branch``, :func:`branch_of`) and
    rectification (``power``, :func:`_rectified_power`); module docstring: the chain."""
    y = np.empty_like(u)
    b = unit.total_bias
    for i in range(3):
        ui = u[i]
        gain = (1.0 + unit.scale[i]) + unit.tc_scale[i] * dT
        if unit.tc_scale2[i]:
            gain = gain + unit.tc_scale2[i] * dT * dT
        yi = gain * ui
        if unit.k2[i] or unit.k3[i]:
            u2 = ui * ui
            yi += unit.k2[i] * u2 + unit.k3[i] * u2 * ui
        yi += _cross_micro(unit, i, u)
        yi += b[i] + unit.tc_bias[i] * dT
        if unit.tc_bias2[i]:
            yi += unit.tc_bias2[i] * dT * dT
        if branch is not None and unit.hyst[i]:
            yi += 0.5 * unit.hyst[i] * branch
        if power is not None and unit.vre[i]:
            yi += unit.vre[i] * power[i]
        y[i] = yi
    return y


def _cross_micro(unit: SensorUnit, i: int, u: np.ndarray) -> np.ndarray | float:
    """Axis ``i``'s g^2 cross-coupling (IEEE Std 1293: ``K_ip u_i u_p + K_io u_i u_o``, ``p, o`` the next
    two axes cyclically) and micro-nonlinearity ``d_i(u_i)``; 0 when the unit has neither."""
    out = 0.0
    if unit.k_ip[i] or unit.k_io[i]:
        out = u[i] * (unit.k_ip[i] * u[(i + 1) % 3] + unit.k_io[i] * u[(i + 2) % 3])
    if unit.micro_amp[i]:
        out = out + micro_nonlinearity(unit, i, u[i])
    return out


def oracle_correct(unit: SensorUnit, a_raw: np.ndarray, temp: np.ndarray,
                   branch: np.ndarray | None = None) -> np.ndarray:
    """Undo the deterministic terms with the unit's true parameters: bias (constant + turn-on +
    temperature + hysteresis), scale (+ temperature), nonlinearity, g^2 cross-coupling and
    micro-nonlinearity (Newton on each axis's transfer curve, the other axes at their last iterate)
    and the mounting/cross-axis matrix. What remains, against the band-limited truth ``f_band``, is
    noise, vibration and its rectification (it depends on high-frequency truth no drive stores),
    quantization and the small part of the nonlinear and temperature terms that the low-pass does not
    commute with (they act before it). ``branch``: the hysteresis branch of these rows when they are
    a slice of a drive (the play operator has memory: compute it on the whole drive's ``temp``);
    None computes it from ``temp``. Returns (M, 3) m/s^2 in the nominal frame."""
    a_raw = np.asarray(a_raw, dtype=float)
    temp = np.asarray(temp, dtype=float)
    if a_raw.ndim != 2 or a_raw.shape[1] != 3 or temp.shape != (len(a_raw),):
        raise BadInput(f"a_raw must be (M, 3) and temp (M,), got {a_raw.shape} and {temp.shape}",
                       source="sensor.oracle_correct", field="a_raw")
    dT = temp - unit.spec.temperature.reference_c
    if branch is None:
        branch = branch_of(unit, temp)
    y = a_raw.T
    u = np.empty_like(y)
    b = unit.total_bias
    gains, rs = [], []
    for i in range(3):
        gain = (1.0 + unit.scale[i]) + unit.tc_scale[i] * dT + unit.tc_scale2[i] * dT * dT
        r = y[i] - b[i] - unit.tc_bias[i] * dT - unit.tc_bias2[i] * dT * dT
        if branch is not None:
            r = r - 0.5 * unit.hyst[i] * branch
        gains.append(gain)
        rs.append(r)
        u[i] = r / gain
    coupled = bool(np.any(unit.k_ip) or np.any(unit.k_io) or np.any(unit.micro_amp))
    if coupled or np.any(unit.k2) or np.any(unit.k3):
        for _ in range(8):
            prev = u.copy()
            for i in range(3):
                ui, k2, k3 = prev[i], unit.k2[i], unit.k3[i]
                if not (k2 or k3 or unit.k_ip[i] or unit.k_io[i] or unit.micro_amp[i]):
                    continue
                cp = unit.k_ip[i] * prev[(i + 1) % 3] + unit.k_io[i] * prev[(i + 2) % 3]
                g = (gains[i] + cp) * ui + k2 * ui * ui + k3 * ui ** 3 - rs[i]
                dg = gains[i] + cp + 2 * k2 * ui + 3 * k3 * ui * ui
                if unit.micro_amp[i]:
                    g = g + micro_nonlinearity(unit, i, ui)
                    dg = dg + micro_nonlinearity(unit, i, ui, derivative=True)
                u[i] = ui - g / dg
    f = np.linalg.solve(unit.C, u)
    return np.ascontiguousarray(f.T)
