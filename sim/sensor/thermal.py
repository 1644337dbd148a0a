"""Sensor temperature (degC): the die's profile that drives the accelerometer's temperature
coefficients (:func:`warmup_profile`) and the part's reading of it (:func:`read_temperature`)."""
from __future__ import annotations

import math

import numpy as np
from scipy.signal import lfilter

from accelcal.core.errors import BadInput
from accelcal.sim import seeds
from accelcal.sim.sensor.spec import TempSensorSpec


def warmup_profile(t: np.ndarray, start_c: float, end_c: float, tau_s: float) -> np.ndarray:
    """First-order warm-up of the sensor after power-on: ``T(t) = end + (start - end) exp(-t / tau)``.

    A board heated by its own electronics and the cabin approaches its steady temperature as a
    first-order lag (Newton's law of cooling, lumped thermal mass). ``t`` in s (since power-on, so ``T(0) = start_c``;
    times before power-on read ``start_c``), ``tau_s`` > 0 the thermal time constant in s.
    """
    t = np.asarray(t, dtype=float)
    for name, v in (("start_c", start_c), ("end_c", end_c), ("tau_s", tau_s)):
        if not np.isfinite(v):
            raise BadInput(f"must be finite, got {v!r}", source="thermal.warmup_profile", field=name)
    if not -60.0 <= start_c <= 150.0 or not -60.0 <= end_c <= 150.0:
        raise BadInput(f"temperatures must lie in [-60, 150] degC, got {start_c!r} -> {end_c!r}",
                       source="thermal.warmup_profile", field="start_c/end_c")
    if tau_s <= 0:
        raise BadInput(f"must be > 0 s, got {tau_s!r}", source="thermal.warmup_profile", field="tau_s")
    if t.ndim != 1 or not np.isfinite(t).all():
        raise BadInput("t must be a finite 1-D array", source="thermal.warmup_profile", field="t")
    return end_c + (start_c - end_c) * np.exp(-np.maximum(t, 0.0) / tau_s)


def lag_first_order(x: np.ndarray, fs: float, tau_s: float) -> np.ndarray:
    """``x`` (degC at uniform instants, ``fs`` Hz) through ``tau y' = x - y``, started at rest
    (``y_0 = x_0``: at power-on the sensor and the die have sat at the same temperature).

    Exact discretisation of the ODE for an input linear between samples (first-order hold, the
    triangle-hold equivalent of Franklin, Powell & Workman, *Digital Control of Dynamic Systems*,
    3rd ed., ch. 6), with ``a = exp(-dt/tau)`` and ``b = (tau/dt)(1 - a)``::

        y_k = a y_{k-1} + (1 - b) x_k + (b - a) x_{k-1}

    For a constant input it is ``y_k = a y_{k-1} + (1 - a) x``, the step response ``exp(-t/tau)``;
    unlike the zero-order hold it adds no one-sample delay and tends to ``y = x`` as tau -> 0.
    The die temperature is smooth at the output rate, so reading it as linear between output
    instants is accurate to O(dt^2).
    ``tau_s = 0``: ``x`` itself (the same array values, no filter).
    """
    x = np.asarray(x, dtype=float)
    if tau_s == 0 or len(x) == 0:
        return x.copy()
    r = 1.0 / (fs * tau_s)                      # dt / tau
    a = math.exp(-r)
    b = -math.expm1(-r) / r                     # (tau/dt)(1 - a), accurate for tau >> dt
    # deviations from the initial value: zero initial state is the rest condition y_0 = x_0
    return x[0] + lfilter([1.0 - b, b - a], [1.0, -a], x - x[0])


def read_temperature(spec: TempSensorSpec, offset_c: float, temp_true: np.ndarray, fs_out: float,
                     rng: np.random.Generator) -> np.ndarray:
    """The part's temperature reading (the drive's ``temp``) of the die temperature ``temp_true``
    (degC at the output instants, uniform at ``fs_out`` Hz), pure in its arguments:

    1. first-order lag ``tau_s`` (:func:`lag_first_order`): a sensor beside the MEMS on the die
       follows it closely, one on the board lags it (lumped thermal mass, Newton's law of cooling);
    2. + the unit's offset ``offset_c`` (:func:`accelcal.sim.sensor.unit.draw_temp_sensor`);
    3. + white noise ``noise_c`` RMS per reading (``rng``'s stream ``"noise"``, ``seeds.streams``;
       nothing drawn when it is 0);
    4. rounded to the register's LSB ``resolution_c`` (e.g. 1/256 degC for LSM6DSO's 256 LSB/degC,
       DS12140 Table 4), ``round`` quantization like the accelerometer's.

    Each step is skipped at a zero magnitude, so an all-zero spec (or ``enabled = false``) returns
    ``temp_true``'s values bit for bit.
    """
    x = np.asarray(temp_true, dtype=float)
    if x.ndim != 1 or not np.isfinite(x).all():
        raise BadInput("temp_true must be a finite 1-D array", source="thermal.read_temperature", field="temp_true")
    if not (isinstance(fs_out, (int, float)) and math.isfinite(fs_out) and fs_out > 0):
        raise BadInput(f"must be > 0 Hz, got {fs_out!r}", source="thermal.read_temperature", field="fs_out")
    if not math.isfinite(offset_c):
        raise BadInput(f"must be finite, got {offset_c!r}", source="thermal.read_temperature", field="offset_c")
    y = x.copy()
    if not spec.enabled:
        return y
    if spec.tau_s > 0:
        y = lag_first_order(y, fs_out, spec.tau_s)
    if offset_c != 0:
        y = y + offset_c
    if spec.noise_c > 0:
        y = y + spec.noise_c * seeds.streams(rng, "temp_sensor_noise")("noise").standard_normal(len(y))
    if spec.resolution_c > 0:
        y = np.round(y / spec.resolution_c) * spec.resolution_c
    return y


def hysteresis_branch(temp: np.ndarray, width_k: float) -> np.ndarray:
    """Which branch of the thermal-hysteresis loop the die is on, in [-1, 1]: +1 after warming by at
    least ``width_k``, -1 after cooling by as much, in between on the way across.

    The play (backlash) operator of Krasnosel'skii & Pokrovskii (*Systems with Hysteresis*, 1989,
    sec. 2.2; Brokate & Sprekels, *Hysteresis and Phase Transitions*, 1996, eq. 2.1.7) with half-width
    ``r = width_k / 2``: ``p_k = min(T_k + r, max(T_k - r, p_{k-1}))``, started at ``p_0 = T_0`` (at
    power-on the part has sat at one temperature: the middle of the loop); the branch is
    ``(T_k - p_k) / r``. ``temp`` in degC at the output instants, in time order."""
    x = np.asarray(temp, dtype=float)
    if not (math.isfinite(width_k) and width_k > 0):
        raise BadInput(f"must be > 0 K, got {width_k!r}", source="thermal.hysteresis_branch",
                       field="key 'temperature.hysteresis_width_k'")
    r = width_k / 2.0
    out = np.empty_like(x)
    p = float(x[0]) if len(x) else 0.0
    # sequential by nature (the operator has memory); a die temperature moves slowly, so the state
    # is pinned to one side for long stretches and the loop is cheap next to the rest of the chain
    for k, t in enumerate(x.tolist()):
        if t - r > p:
            p = t - r
        elif t + r < p:
            p = t + r
        out[k] = (t - p) / r
    return out
