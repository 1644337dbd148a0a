"""Rear-wheel incremental encoder and the acceleration a practitioner derives from it.

The paper's rig: an incremental encoder (200 pulses per revolution) on a rear wheel;
its counts, differentiated twice, are the acceleration reference. Here:

1. counts: the true wheel spin angle at the sensor output instants, quantized to whole
   pulses, ``n = floor(theta * ppr / (2 pi))`` (one count per pulse edge of one channel;
   a quadrature x4 decoder is ``ppr * 4``). Cumulative, integer.
2. distance: ``s = n * 2 pi r / ppr`` (rolling radius r).
3. acceleration, by one of two documented smoothing differentiators:

   * ``savgol`` (default): Savitzky-Golay second derivative -- a local least-squares
     polynomial of order ``polyorder`` over ``window_s`` seconds, differentiated twice
     (Savitzky & Golay, Anal. Chem. 36 (1964) 1627; ``scipy.signal.savgol_filter``,
     ``deriv=2``, edges by polynomial fit of the end windows).
   * ``butter2``: central second difference of s, then a zero-phase 2nd-order
     Butterworth low-pass at ``cutoff_hz`` (``filtfilt``, Gustafsson initial conditions;
     offline post-processing as a practitioner would do it).

At the ends a centred window does not fit: ``mode="interp"`` fits the first (last) full window
once and evaluates its polynomial's second derivative off centre, which for ``polyorder`` 2 is
the window's mean curvature, so a drive that begins in a manoeuvre (jerk j) is off by about
j * window_s / 2 over its first half window. The drive metadata therefore reports the error over
the interior and over the first and last :data:`ENDS_S` seconds apart (:func:`error_summary`).
Measured alternatives for the end windows (20-30 s drives, seeds 0-3, both truth modes, main
945bbfe): a cubic fit of the same end window cuts the ends' RMS error on drives that start in a
manoeuvre (highway seed 0 kinematic 0.47 -> 0.11 m/s^2, merge 0.91 -> 0.35) but raises it where the
ends are steady and quantization dominates (stop-and-go kinematic 0.019 -> 0.061, accel-brake
dynamic 0.066 -> 0.215: a cubic's curvature at the window's last sample has 5.9 times the
quantization noise, 0.24 against 0.041 m/s^2 at 200 PPR and 100 Hz); shortened one-sided
windows did worse than the cubic on every drive that starts in a manoeuvre. So the default edges
stay as they are and the split is reported instead.

The window (or cutoff) trades quantization noise against smoothing lag; for a
position quantum q = 2 pi r / ppr, white quantization noise q^2/12 and a quadratic
fit over N samples at dt, the second-derivative noise is about
sqrt(720 / (N^5 dt^4)) q / sqrt(12) (least-squares variance of the curvature
coefficient), so more pulses per revolution lower the error at a fixed window.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from accelcal.core.errors import BadInput

METHODS = ("savgol", "butter2")
#: seconds at each end of a drive over which :func:`error_summary` reports the error apart. The
#: savgol edges (``mode="interp"``) evaluate one end window's polynomial off its centre over the
#: first and last half window (0.25 s at the default 0.5 s), and a drive that starts in a manoeuvre
#: (highway-env's ego brakes from t = 0) puts the largest error there: highway seed 0, 30 s,
#: kinematic truth: 0.658 m/s^2 RMS over the first second against 0.043 over the interior
#: (measured on main 945bbfe). 1 s is the split issue 17 measured with.
ENDS_S = 1.0


@dataclass(frozen=True)
class EncoderSpec:
    ppr: int = 200
    radius: float = 0.31
    method: str = "savgol"
    window_s: float = 0.5
    polyorder: int = 2
    cutoff_hz: float = 2.0

    def validate(self) -> "EncoderSpec":
        if isinstance(self.ppr, bool) or not isinstance(self.ppr, (int, np.integer)) or not 1 <= self.ppr <= 10**6:
            raise BadInput(f"pulses per revolution {self.ppr!r} must be an integer in 1..1000000", field="--ppr")
        if not (isinstance(self.radius, (int, float)) and math.isfinite(self.radius) and 0.05 < self.radius < 2):
            raise BadInput(f"wheel radius {self.radius!r} m must be within 0.05..2", field="encoder.radius")
        if self.method not in METHODS:
            raise BadInput(f"encoder method {self.method!r} is not one of {', '.join(METHODS)}",
                           field="encoder.method")
        if not (math.isfinite(self.window_s) and self.window_s > 0):
            raise BadInput(f"window {self.window_s!r} s must be > 0", field="encoder.window_s")
        if self.polyorder not in (2, 3, 4):
            raise BadInput(f"polyorder {self.polyorder!r} must be 2, 3 or 4", field="encoder.polyorder")
        if not (math.isfinite(self.cutoff_hz) and self.cutoff_hz > 0):
            raise BadInput(f"cutoff {self.cutoff_hz!r} Hz must be > 0", field="encoder.cutoff_hz")
        return self

    def to_dict(self) -> dict:
        d = {"ppr": int(self.ppr), "radius": float(self.radius), "method": self.method}
        if self.method == "savgol":
            d.update(window_s=float(self.window_s), polyorder=int(self.polyorder))
        else:
            d.update(cutoff_hz=float(self.cutoff_hz))
        return d


def counts(wheel_angle: np.ndarray, ppr: int) -> np.ndarray:
    """Cumulative pulse count of the true spin angle (rad), quantized to whole pulses."""
    a = np.asarray(wheel_angle, dtype=float)
    if not np.isfinite(a).all():
        raise BadInput("wheel angle has non-finite values", field="wheel_angle")
    # a tiny relative guard so an angle that is an exact multiple of a pulse (e.g. 0) does not
    # flicker between n and n-1 with rounding
    return np.floor(a * (ppr / (2.0 * np.pi)) + 1e-9).astype(np.int64)


def acceleration(n: np.ndarray, fs: float, spec: EncoderSpec) -> np.ndarray:
    """Longitudinal acceleration (m/s^2) from cumulative counts sampled at ``fs`` Hz."""
    spec.validate()
    s = np.asarray(n, dtype=float) * (2.0 * np.pi * spec.radius / spec.ppr)
    dt = 1.0 / fs
    if spec.method == "savgol":
        w = int(round(spec.window_s * fs)) | 1
        w = max(w, spec.polyorder + 2 | 1)
        if len(s) < w:
            raise BadInput(f"{len(s)} samples are fewer than the {w}-sample differentiator window",
                           field="encoder.window_s")
        return signal.savgol_filter(s, w, spec.polyorder, deriv=2, delta=dt, mode="interp")
    if spec.cutoff_hz >= fs / 2:
        raise BadInput(f"cutoff {spec.cutoff_hz} Hz is not below Nyquist {fs / 2} Hz", field="encoder.cutoff_hz")
    if len(s) < 16:
        raise BadInput(f"{len(s)} samples are too few to filter", field="encoder.cutoff_hz")
    acc = np.gradient(np.gradient(s, dt), dt)
    b, a = signal.butter(2, spec.cutoff_hz, fs=fs)
    return signal.filtfilt(b, a, acc, method="gust")


def simulate(wheel_angle: np.ndarray, fs: float, spec: EncoderSpec) -> tuple[np.ndarray, np.ndarray]:
    """(counts, a_enc) at the sampling instants of ``wheel_angle`` (sampled at ``fs``)."""
    spec.validate()
    n = counts(wheel_angle, spec.ppr)
    return n, acceleration(n, fs, spec)


def rmse(a_enc: np.ndarray, a_true: np.ndarray) -> float:
    return float(np.sqrt(np.mean((np.asarray(a_enc) - np.asarray(a_true)) ** 2)))


def error_summary(a_enc: np.ndarray, a_true: np.ndarray, t: np.ndarray, ends_s: float = ENDS_S) -> dict:
    """The encoder reference's RMS error against ``a_true`` over the whole drive, its interior and its ends.

    ``rmse_vs_a_kin_x``: every row (the figure drives recorded before the split, kept with that
    meaning); ``rmse_vs_a_kin_x_interior``: rows more than ``ends_s`` seconds from both ends of
    ``t``; ``rmse_vs_a_kin_x_ends``: the others; ``ends_s``: the end length used. A part with no
    rows (a drive shorter than ``2 * ends_s`` has no interior) is None. ``a_true`` is whatever
    truth the caller compares with; the key names say ``a_kin_x`` because that is the truth the
    drive pipeline records (:mod:`accelcal.sim.pipeline`)."""
    e = np.asarray(a_enc, dtype=float) - np.asarray(a_true, dtype=float)
    t = np.asarray(t, dtype=float)
    if e.shape != t.shape or e.size == 0:
        raise BadInput(f"a_enc, truth and t must be equally long and non-empty, got {e.shape} and {t.shape}",
                       field="a_enc")
    end = (t - t[0] < ends_s) | (t[-1] - t < ends_s)

    def part(mask):
        return float(np.sqrt(np.mean(e[mask] ** 2))) if mask.any() else None

    return {"rmse_vs_a_kin_x": part(np.ones_like(end)), "rmse_vs_a_kin_x_interior": part(~end),
            "rmse_vs_a_kin_x_ends": part(end), "ends_s": float(ends_s)}


def acceleration_from_speed(v: np.ndarray, fs: float, spec: EncoderSpec | None = None) -> np.ndarray:
    """Longitudinal acceleration (m/s^2) from a wheel *speed* (m/s) sampled uniformly at ``fs`` Hz, by
    the same differentiator as :func:`acceleration` (a car's CAN bus gives wheel speeds, not counts):
    the speed integrated to a distance (trapezoid rule, from 0), that distance expressed in pulses of
    ``spec`` (not rounded: no quantization is added) and handed to :func:`acceleration`. The
    Savitzky-Golay second derivative of the integral is the same local fit's first derivative of
    the speed, with the same window, band and end handling as a simulated drive's ``a_enc``."""
    spec = (spec or EncoderSpec()).validate()
    v = np.asarray(v, dtype=float)
    if v.ndim != 1 or not np.isfinite(v).all():
        raise BadInput("wheel speed must be a finite 1-D array", field="wheel_speed")
    s = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) / fs)])
    return acceleration(s * (spec.ppr / (2.0 * np.pi * spec.radius)), fs, spec)
