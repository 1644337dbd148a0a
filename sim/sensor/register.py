"""The output register of a part: saturation at the range, then quantization to the LSB
(``quantization.mode``), as the last stage of :mod:`accelcal.sim.sensor.chain` (the accelerometer's
and the gyro's registers)."""
from __future__ import annotations

import numpy as np

from accelcal.core.errors import BadInput
from accelcal.core.units import to_si

from accelcal.sim.sensor.spec import SensorSpec


def _register(spec: SensorSpec, y: np.ndarray) -> np.ndarray:
    """Clip at the range, then quantize to the LSB (:func:`quantize`, ``quantization.mode``)."""
    q = spec.quantization
    return clip_quantize(y, to_si(spec.output.range_g, "g"), spec.output.saturation,
                         to_si(q.lsb_mg, "mg", stepwise=True) if q.enabled else None, q.mode)


def clip_quantize(y: np.ndarray, limit: float, saturation: bool, lsb: float | None, mode: str) -> np.ndarray:
    """An output register: clip at +-``limit`` (when ``saturation``), quantize to ``lsb``
    (:func:`quantize`; ``None``: not quantized) and clip again (the top code can round past it)."""
    if saturation:
        y = np.clip(y, -limit, limit)
    if lsb is not None:
        y = quantize(y, lsb, mode)
        if saturation:
            y = np.clip(y, -limit, limit)
    return y


def quantize(y: np.ndarray, lsb: float, mode: str = "round") -> np.ndarray:
    """Quantize rows ``y`` (3, n) to multiples of ``lsb`` along time (axis 1).

    ``"round"`` (every shipped preset): each sample to the nearest code on its own, as a SAR or
    flash conversion or a decimator that rounds its output word does; the error is uniform in
    +-LSB/2 (RMS LSB/sqrt(12) = 0.29 LSB, no bias) for any signal that spans several codes.

    ``"error-feedback"``: first-order error feedback (noise-shaping requantization, Spang &
    Schultheiss, "Reduction of quantizing noise by use of feedback", IRE Trans. Commun. Syst.,
    1962): ``q_k = round(x_k + e_{k-1})``, ``e_k = x_k + e_{k-1} - q_k``. A decimator that carries
    the residual of its word-length reduction into the next output word behaves so; the datasheets
    behind the shipped presets (LSM6DSO, ADIS16470, ADXL335 + ADC) document no such stage, so use it
    only for a part documented to do it. The running sum of the output tracks that of the input
    within half an LSB (the error is high-passed: 0.41 LSB RMS per sample, but no drift). Closed
    form ``q_k = round(S_k) - round(S_{k-1})`` with ``S_k = sum_{j<=k} x_j`` (in LSB), vectorized
    with cumsum/round/diff: ~100-400x faster than the per-sample loop (``benchmarks/sensor.py``,
    ``quantization_speedup``).
    """
    c = y / lsb
    if mode == "round":
        codes = np.round(c)
    elif mode == "error-feedback":
        # Only fractional parts are accumulated (integer parts pass straight through), so the
        # running sum stays small and exact to ~1e-9 LSB however long the drive is.
        whole = np.floor(c)
        r = np.round(np.cumsum(c - whole, axis=1))
        codes = whole + np.diff(r, axis=1, prepend=0.0)
    else:
        raise BadInput(f"quantization mode {mode!r} is not 'round' or 'error-feedback'",
                       source="sensor.quantize", field="mode")
    return codes * lsb
