"""Synthetic 3-axis MEMS accelerometer (and its gyroscope): the forward model of one unit and its oracle inverse.

Signal chain (one output sample per ``M = fs_in / odr`` input samples; the order follows the
physical part: sensing element -> oversampled ADC with decimating average -> digital low-pass at
the ODR -> output register, cf. Groves, *Principles of GNSS, Inertial and Multisensor Integrated
Navigation*, 2nd ed., sec. 4.4, and the MATLAB ``accelparams``/``imuSensor`` terms)::

    f      = f_true + vibration                              nominal sensor frame (vehicle mount)
    f_avg  = mean of f over the M input samples of a block   decimating boxcar (anti-alias stage 1)
    u      = C f_avg,  C = T_cross @ R_mount^T               mounting rotation, cross-axis matrix
    y_i    = (1 + s_i + ks_i dT + ks2_i dT^2) u_i + k2_i u_i^2 + k3_i u_i^3   scale, temp, nonlinearity
             + K_ip u_i u_p + K_io u_i u_o + d_i(u_i)                    g^2 cross-coupling, micro-nonlinearity
             + b_i + b_turn_on_i + kb_i dT + kb2_i dT^2                  bias, turn-on, temp
             + (h_i / 2) branch(T) + VRE_i P_i                          thermal hysteresis, vibration rectification
             + white_i + gauss_markov_i + flicker_i + random_walk_i      noise (two-sided density)
    y'     = Butterworth low-pass (order, bandwidth_hz) at the ODR       anti-alias stage 2
    a_raw  = quantize(clip(y', +-range), lsb, mode)                      output register

with ``dT = T - reference_c``; ``(p, o)`` the next two axes cyclically (IEEE Std 1293's pendulous and
output axes: x -> (y, z)); ``d_i`` the unit's micro-nonlinearity
(:func:`accelcal.sim.sensor.unit.micro_nonlinearity`); ``branch`` the play operator of
:func:`accelcal.sim.sensor.thermal.hysteresis_branch`; ``P_i`` the vibration power of
:class:`accelcal.sim.sensor.spec.RectificationSpec`. Vibration enters the sensor input only: it is a real
acceleration of the sensor mount (engine, road) that the vehicle's rigid-body truth does not
contain and that a calibration must not be rewarded for reproducing, so it is part of what the
sensor gets wrong, not of the truth.

Timing convention: output sample ``k`` is the register value at the instant ``t_k`` (input
sample ``idx[k] = k M + M - 1``) that closes the block the decimating average summed. The
instantaneous truth at ``t_k`` (``f_true[idx]``) leads the output by the filters' group delay
(the boxcar's ``(M - 1) / 2`` input samples plus the low-pass's); the *band-limited* truth
``SensorOutput.f_band`` is the same input passed through the same linear chain alone (boxcar
average and low-pass, started in steady state the same way, no vibration and no error term):
what a perfect unit of this part would output, and so the truth a calibration is scored against.
:func:`band_limit` applies that chain to any signal (the pipeline uses it on ``a_kin`` too).

Because every stage before the low-pass is linear in ``f`` except the (small) nonlinearity, the
decimating average is applied first, so the expensive work runs at the ODR: the block average of
white noise is white at the ODR with the same two-sided density, so all noise is generated at the
ODR exactly (not approximately); sinusoidal vibration is averaged in closed form (Dirichlet
kernel) and random vibration is synthesized at the ODR with its aliased, averaged PSD. The one
approximation: the nonlinearity acts on the block average (the oversampled ADC's output), so
rectification of vibration *within* one 1/ODR block is not modelled.

The spec and its units are :mod:`accelcal.sim.sensor.spec`; the realized parameters of one unit
(SI: m/s^2, 1, rad, s, K) are :class:`accelcal.sim.sensor.unit.SensorUnit`. The chain's parts live
by what they hold: this module the forward chain (inputs, vibration, axes, noise, filters);
:mod:`accelcal.sim.sensor.transfer` the deterministic per-axis terms (:func:`_forward`) beside their
inverse with the unit's true parameters (:func:`oracle_correct`); :mod:`accelcal.sim.sensor.register`
the output register (:func:`clip_quantize`, :func:`quantize`). All of them are importable from here.
:func:`simulate_gyro` is the part's gyroscope on the same chain (same output instants, noise
generators, low-pass and register functions).

Random streams: each noise term of a drive draws from its own *named* stream below the drive's
noise generator (``seeds.streams(rng, "noise")``: ``"white"``, ``"gauss_markov"``, ``"flicker"``,
``"random_walk"``, ``"vibration"``, ``"engine_phase"``, and a vibration profile's ``"vibration_profile"`` and
``"vibration_profile_phase"``; the gyro's ``seeds.streams(rng,
"gyro_noise")``); a new term asks for a new name (:mod:`accelcal.sim.seeds`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from accelcal.core.errors import BadInput

from accelcal.sim import seeds
from accelcal.sim.sensor import noise
from accelcal.sim.sensor import vibration as _vibration
from accelcal.sim.sensor.spec import G0, SensorSpec
from accelcal.sim.sensor.unit import SensorUnit
# the chain's deterministic terms and their inverse, and its output register, live in modules of
# their own; re-exported here, where every caller has always found them
from accelcal.sim.sensor.register import _register, clip_quantize, quantize  # noqa: F401
from accelcal.sim.sensor.transfer import _cross_micro, _forward, branch_of, oracle_correct  # noqa: F401


@dataclass(frozen=True)
class SensorOutput:
    """Raw output at the ODR. ``idx``: input-sample index of each output sample (the instant the
    block ends: the output is causal); ``a_raw`` (M, 3) m/s^2; ``f_band`` (M, 3) m/s^2 the input
    through the linear chain alone (module docstring: timing convention); ``temp`` (M,) degC;
    ``fs_out`` Hz."""

    idx: np.ndarray
    a_raw: np.ndarray
    f_band: np.ndarray
    temp: np.ndarray
    fs_out: float
    rectification: dict | None = None


def decimation(spec: SensorSpec, fs_in: float) -> int:
    """Integer decimation factor ``fs_in / odr``; BadInput when the ODR is above the input rate."""
    odr = spec.output.odr_hz
    where = spec.source
    if not (isinstance(fs_in, (int, float)) and math.isfinite(fs_in) and fs_in > 0):
        raise BadInput(f"input rate must be a positive number, got {fs_in!r}", source=where, field="fs_in")
    if odr > fs_in * (1 + 1e-12):
        raise BadInput(f"{odr:g} Hz is above the input (physics) rate {fs_in:g} Hz",
                       source=where, field="key 'output.odr_hz'")
    m = fs_in / odr
    if abs(m - round(m)) > 1e-9 * m:
        raise BadInput(f"input rate {fs_in:g} Hz is not an integer multiple of {odr:g} Hz",
                       source=where, field="key 'output.odr_hz'")
    return int(round(m))


def _sine_block(amp: np.ndarray, freq: float, phase: np.ndarray, k0: np.ndarray, m: int, fs_in: float,
                average: bool) -> np.ndarray:
    """(3, n) block average (or sample) of ``amp sin(2 pi f t + phase)`` over input samples
    ``k0 .. k0+m-1``; closed form of the geometric sum (Dirichlet kernel)."""
    w = 2 * math.pi * freq / fs_in
    if average:
        d = 1.0 if abs(math.sin(w / 2)) < 1e-15 else math.sin(m * w / 2) / (m * math.sin(w / 2))
        arg = w * (k0 + (m - 1) / 2.0)
    else:
        d, arg = 1.0, w * (k0 + m - 1)
    # A sin(arg + p) = A cos(p) sin(arg) + A sin(p) cos(arg): two trig passes for all three axes
    s, c = np.sin(arg), np.cos(arg)
    a = amp * d
    return (a * np.cos(phase))[:, None] * s[None, :] + (a * np.sin(phase))[:, None] * c[None, :]


def simulate(unit: SensorUnit, f_true: np.ndarray, temp: np.ndarray, fs_in: float,
             rng: np.random.Generator, speed: np.ndarray | None = None) -> SensorOutput:
    """Corrupt the truth specific force with the unit's error model (module docstring: the chain).

    ``f_true`` (N, 3) m/s^2 in the nominal sensor frame at ``fs_in`` Hz, ``temp`` (N,) degC.
    ``fs_in`` must be an integer multiple ``M`` of the ODR (BadInput naming ``output.odr_hz``
    otherwise, and when the ODR is above the input rate). Returns ``N // M`` output samples at the
    ODR; output ``k`` closes the block of input samples ``k M .. k M + M - 1`` (``idx = k M + M - 1``),
    so it lags the truth at ``idx`` by the filters' group delay, as a real part does; ``f_band`` is
    ``f_true`` through the same linear chain (:func:`band_limit`). The noise streams are named
    children of ``rng`` (one per term, module docstring), so the same rng state gives bit-identical
    output and switching a term off, or adding one, leaves the other realizations unchanged.
    ``speed`` (N,) m/s: the vehicle's speed, which a ``vibration.profile`` follows
    (:mod:`accelcal.sim.sensor.vibration`); None: the profile at its reference speed.
    """
    spec = unit.spec
    f_true = np.asarray(f_true, dtype=float)
    temp = np.asarray(temp, dtype=float)
    if f_true.ndim != 2 or f_true.shape[1] != 3:
        raise BadInput(f"f_true must have shape (N, 3), got {f_true.shape}", source="sensor.simulate",
                       field="f_true")
    if temp.shape != (len(f_true),):
        raise BadInput(f"temp must have shape ({len(f_true)},), got {temp.shape}", source="sensor.simulate",
                       field="temp")
    _require_finite("temp", temp)
    if speed is not None:
        speed = np.asarray(speed, dtype=float)
        if speed.shape != (len(f_true),):
            raise BadInput(f"speed must have shape ({len(f_true)},), got {speed.shape}", source="sensor.simulate",
                           field="speed")
        _require_finite("speed", speed)
    m, fs_out, n = _output_grid(spec, fs_in, len(f_true), "sensor.simulate", "f_true")
    streams = seeds.streams(rng, "noise")
    average = spec.filter.enabled
    k0 = np.arange(n) * m
    idx = k0 + (m - 1)
    # 1) decimating average of the truth (or plain sampling), as (3, n) rows; the band-limited
    #    truth is these rows through the low-pass, before anything is added to them.
    f = _block_rows(f_true, n, m, average, "f_true")
    f_band = _lowpass_rows(spec, f, fs_out)
    # 2) vibration at the mount (nominal frame), averaged the same way.
    vs = spec.vibration
    # a named profile is the measured vibration of a mount: it stands in for the generic flat band and
    # engine orders (still drawn into the unit's record, so the record's bytes do not depend on it)
    if vs.enabled and not vs.profile:
        if np.any(unit.vib_psd > 0):
            lo, hi = vs.band_hz
            if hi > fs_in / 2:
                raise BadInput(f"upper edge {hi:g} Hz is above the input Nyquist {fs_in / 2:g} Hz",
                               source=spec.source, field="key 'vibration.band_hz'")
            f += _vibration_random(unit.vib_psd, lo, hi, n, m, fs_in, average, streams("vibration"))
        if len(vs.orders) and vs.engine_rpm > 0:
            phases = streams("engine_phase").uniform(0, 2 * math.pi, (len(vs.orders), 3))
            for j, order in enumerate(vs.orders):
                freq = order * vs.engine_rpm / 60.0
                if freq >= fs_in / 2:
                    raise BadInput(f"order {order:g} at {vs.engine_rpm:g} rpm is {freq:g} Hz, above the input "
                                   f"Nyquist {fs_in / 2:g} Hz", source=spec.source, field="key 'vibration.orders'")
                f += _sine_block(unit.order_amp[j], freq, phases[j], k0, m, fs_in, average)
    if vs.enabled and vs.profile:
        f += _vibration.generate(_vibration.load(vs.profile, spec.source), speed, n, m, fs_in, average, streams)
    # 3) axes: u = C f  (explicit 3x3 to stay single-threaded and exact)
    c = unit.C
    u = np.empty_like(f)
    for i in range(3):
        u[i] = c[i, 0] * f[0] + c[i, 1] * f[1] + c[i, 2] * f[2]
    # 4) deterministic per-axis terms
    t_out = temp[idx]
    dT = t_out - spec.temperature.reference_c
    power, rect = _rectified_power(unit, f_true, n, m, fs_in, speed)
    y = _forward(unit, u, dT, branch=branch_of(unit, t_out), power=power)
    # 5) noise at the ODR (two-sided density; aliasing of the input band when not averaging)
    fl = spec.flicker
    _add_noise(y, fs_out if average else fs_in, fs_out, unit.n2, (unit.gm_sigma, unit.gm_tau),
               (unit.flicker_b, fl.tau_min_s, fl.tau_max_s, fl.poles_per_decade), unit.rw_k, streams)
    # 6) digital low-pass at the ODR, started in steady state on the first sample
    y = _lowpass_rows(spec, y, fs_out)
    # 7) output register: saturation, quantization
    y = _register(spec, y)
    return SensorOutput(idx=idx, a_raw=np.ascontiguousarray(y.T), f_band=np.ascontiguousarray(f_band.T),
                        temp=t_out.copy(), fs_out=fs_out, rectification=rect)


def _rectified_power(unit: SensorUnit, f_true: np.ndarray, n: int, m: int, fs_in: float, speed=None):
    """(P (3, n) in (m/s^2)^2 or None, record) for the vibration rectification
    (:class:`accelcal.sim.sensor.spec.RectificationSpec`): the in-band power of the truth within each
    output block, plus the ``[vibration]`` model's constant in-band power. None when no VRE."""
    spec = unit.spec
    if not np.any(unit.vre):
        return None, None
    lo, hi = spec.rectification.band_hz
    hi = min(hi, 0.999 * fs_in / 2)
    if not lo < hi:
        raise BadInput(f"band starts at {lo:g} Hz, above the input Nyquist {fs_in / 2:g} Hz",
                       source=spec.source, field="key 'rectification.band_hz'")
    sos = (signal.butter(2, [lo, hi], btype="bandpass", fs=fs_in, output="sos") if lo > 0
           else signal.butter(2, hi, fs=fs_in, output="sos"))
    # started in steady state on the first sample, so gravity and a constant start pass without a transient
    zi = signal.sosfilt_zi(sos)[:, :, None] * f_true[0][None, None, :]
    x = signal.sosfilt(sos, f_true, axis=0, zi=zi)[0][: n * m]
    truth = (np.add.reduceat(x * x, np.arange(0, n * m, m), axis=0) * (1.0 / m)).T
    vs = spec.vibration
    model = np.zeros(3)
    if vs.enabled and not vs.profile:     # the profile stands in for the flat band and orders (simulate())
        a, b = vs.band_hz
        model += unit.vib_psd * max(0.0, min(b, hi) - max(a, lo))
        for j, order in enumerate(vs.orders):
            if lo <= order * vs.engine_rpm / 60.0 <= hi:
                model += 0.5 * unit.order_amp[j] ** 2
    power = truth + model[:, None]
    if vs.enabled and vs.profile:
        prof = _vibration.block_power(_vibration.load(vs.profile, spec.source), lo, hi, speed, n, m,
                                      spec.filter.enabled)
        power = power + prof
        model = model + prof.mean(axis=1)
    g2 = G0 * G0
    rec = {"truth_g2": (truth.mean(axis=1) / g2).tolist(), "model_g2": (model / g2).tolist(),
           "shift_mg": (unit.vre * power.mean(axis=1) / (G0 * 1e-3)).tolist(), "band_hz": [lo, hi]}
    return power, rec


def _add_noise(y: np.ndarray, fs_noise: float, fs_out: float, n2: np.ndarray, gm, flicker, rw_k: np.ndarray,
               streams: seeds.Streams) -> None:
    """Add the noise terms to rows ``y`` (3, n) in place: white (two-sided ``n2`` at ``fs_noise``),
    Gauss-Markov ``gm = (sigma, tau)``, 1/f ``flicker = (B, tau_min, tau_max, poles_per_decade)``,
    random walk ``rw_k``, each from its own named stream of ``streams`` (``"white"``,
    ``"gauss_markov"``, ``"flicker"``, ``"random_walk"``); a term at zero draws nothing."""
    n = y.shape[1]
    if np.any(n2 > 0):
        y += noise.white(n2, n, fs_noise, streams("white"))
    if gm is not None and np.any(gm[0] > 0):
        y += noise.gauss_markov(gm[0], gm[1], n, fs_out, streams("gauss_markov"))
    b, tau_min, tau_max, poles = flicker
    if np.any(b > 0):
        y += noise.FlickerDesign(tau_min, tau_max, poles, fs_out).generate(b, n, streams("flicker"))
    if np.any(rw_k > 0):
        y += noise.random_walk(rw_k, n, fs_out, streams("random_walk"))


def _output_grid(spec, fs_in: float, n_in: int, source: str, field: str) -> tuple[int, float, int]:
    """(decimation m, output rate, output samples n) of ``n_in`` input samples; BadInput if n < 1."""
    m = decimation(spec, fs_in)
    n = n_in // m
    if n < 1:
        raise BadInput(f"{n_in} input samples give no output sample at decimation {m}", source=source, field=field)
    return m, fs_in / m, n


def simulate_gyro(unit: SensorUnit, w_true: np.ndarray, f_true: np.ndarray, temp: np.ndarray, fs_in: float,
                  rng: np.random.Generator) -> np.ndarray:
    """The unit's gyroscope (``unit.gyro``) on the true angular rate: ``w_raw`` (N // M, 3) rad/s at
    the accelerometer's output instants (the same ODR, decimating average and low-pass, so output
    ``k`` closes the same block as ``a_raw[k]``). The chain, in the gyro's sensed axes
    ``u = C_g w``, ``C_g = T_gyro R_mount^T`` (the package mounting is the accelerometer's)::

        y_i = (1 + s_i + ks_i dT) u_i + b_i + b_turn_on_i + kb_i dT + g_i (C_g f)_i
              + white_i + flicker_i + random_walk_i                  (the same generators)
        w_raw = quantize(clip(lowpass(y), +-range_dps), lsb_mdps)    ('round'; no LSB: not quantized)

    ``f_true`` (N, 3) is the specific force the g-sensitivity acts on; vibration is not applied to
    the gyro. ``rng``: the gyro's own noise stream (``seeds.gyro_noise_rng``). A gyro with every
    term at zero and the filter off returns ``w_true`` sampled at the output instants exactly."""
    g = unit.gyro
    spec = unit.spec
    if g is None:
        raise BadInput("the unit has no gyro (gyro.enabled = false)", source=spec.source, field="key 'gyro.enabled'")
    w_true = np.asarray(w_true, dtype=float)
    f_true = np.asarray(f_true, dtype=float)
    for name, x in (("w_true", w_true), ("f_true", f_true)):
        if x.ndim != 2 or x.shape[1] != 3 or len(x) != len(temp):
            raise BadInput(f"{name} must have shape ({len(temp)}, 3), got {x.shape}", source="sensor.simulate_gyro",
                           field=name)
    m, fs_out, n = _output_grid(spec, fs_in, len(w_true), "sensor.simulate_gyro", "w_true")
    streams = seeds.streams(rng, "gyro_noise")
    average = spec.filter.enabled
    idx = np.arange(n) * m + (m - 1)
    w = _block_rows(w_true, n, m, average, "w_true")
    f = _block_rows(f_true, n, m, average, "f_true")
    c = unit.C_gyro
    dT = np.asarray(temp, dtype=float)[idx] - spec.temperature.reference_c
    b = g.total_bias
    y = np.empty_like(w)
    for i in range(3):
        u = c[i, 0] * w[0] + c[i, 1] * w[1] + c[i, 2] * w[2]
        fu = c[i, 0] * f[0] + c[i, 1] * f[1] + c[i, 2] * f[2]
        y[i] = ((1.0 + g.scale[i]) + g.tc_scale[i] * dT) * u + (b[i] + g.tc_bias[i] * dT) + g.g_sens[i] * fu
    gs = spec.gyro
    _add_noise(y, fs_out if average else fs_in, fs_out, g.n2, None,
               (g.flicker_b, gs.flicker_tau_min_s, gs.flicker_tau_max_s, gs.flicker_poles_per_decade), g.rw_k,
               streams)
    y = _lowpass_rows(spec, y, fs_out)
    y = clip_quantize(y, gs.range_dps * math.pi / 180, gs.saturation,
                      gs.lsb_mdps * math.pi / 180e3 if gs.lsb_mdps > 0 else None, "round")
    return np.ascontiguousarray(y.T)


def band_limit(spec: SensorSpec, x: np.ndarray, fs_in: float) -> np.ndarray:
    """The part's deterministic linear chain alone on any (N, 3) signal at ``fs_in``: decimating
    boxcar average (plain sampling when the filter is off) and the low-pass at the ODR, started in
    steady state on the first sample, exactly as :func:`simulate` treats its input (same output
    instants ``idx``). Returns (N // M, 3) at the ODR: what a perfect unit of the part outputs."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[1] != 3:
        raise BadInput(f"signal must have shape (N, 3), got {x.shape}", source="sensor.band_limit", field="x")
    m = decimation(spec, fs_in)
    n = len(x) // m
    if n < 1:
        raise BadInput(f"{len(x)} input samples give no output sample at decimation {m}",
                       source="sensor.band_limit", field="x")
    rows = _block_rows(x, n, m, spec.filter.enabled, "x")
    return np.ascontiguousarray(_lowpass_rows(spec, rows, fs_in / m).T)


def _block_rows(x: np.ndarray, n: int, m: int, average: bool, name: str) -> np.ndarray:
    """(3, n) block averages of ``x`` (N, 3) over ``k M .. k M + M - 1``, or its samples at the
    block ends when not averaging; a non-finite value anywhere is BadInput naming ``name``."""
    if average and m > 1:
        # reduceat: one sequential pass over the input (fastest numpy block sum, deterministic);
        # a NaN/inf anywhere in a block makes its sum non-finite, so the sums validate the input.
        sums = np.add.reduceat(x[: n * m], np.arange(0, n * m, m), axis=0)
        if not math.isfinite(float(np.add.reduce(sums, axis=None))):
            _require_finite(name, x)
        _require_finite(name, x[n * m:])
        return (sums * (1.0 / m)).T.copy()
    _require_finite(name, x)
    return x[np.arange(n) * m + (m - 1)].T.copy()


def _lowpass_rows(spec: SensorSpec, y: np.ndarray, fs_out: float) -> np.ndarray:
    """The digital low-pass on (3, n) rows at the ODR, its state started in steady state on the
    first sample (a part powered on long before its first output); a copy when the filter is off."""
    if not spec.filter.enabled:
        return y.copy()
    sos = _lowpass(spec.filter.order, spec.filter.bandwidth_hz, fs_out)
    zi = signal.sosfilt_zi(sos)[:, None, :] * y[:, 0][None, :, None]
    return signal.sosfilt(sos, y, axis=1, zi=zi)[0]


def _require_finite(name: str, arr: np.ndarray) -> None:
    """One summing pass instead of an N x 3 boolean temporary: any NaN/inf makes the sum non-finite."""
    if not math.isfinite(float(np.add.reduce(arr, axis=None))):
        bad = np.flatnonzero(~np.isfinite(arr.reshape(len(arr), -1)).all(axis=1))
        where = f"at row {int(bad[0])}" if len(bad) else "(values too large to sum)"
        raise BadInput(f"{name} has a non-finite value {where}", source="sensor.simulate", field=name)


def _lowpass(order: int, bw: float, fs: float) -> np.ndarray:
    return signal.butter(order, bw, fs=fs, output="sos")


def _vibration_random(psd1: np.ndarray, lo: float, hi: float, n: int, m: int, fs_in: float, average: bool,
                      rng: np.random.Generator) -> np.ndarray:
    """Band-limited random vibration as seen after the decimating average, synthesized at the ODR.

    Two-sided input PSD ``S(f) = G/2`` on ``lo <= |f| <= hi``; the output PSD is the alias sum
    ``sum_k S(f + k fs_out) |H_box(f + k fs_out)|^2`` over the input band (no boxcar term when the
    filter is off), which is exact for a Gaussian process (Oppenheim & Schafer, sec. 4.6)."""
    fs_out = fs_in / m
    ks = range(max(-m, int(math.floor(-hi / fs_out)) - 1), min(m, int(math.ceil(hi / fs_out)) + 1) + 1)
    # The aliased PSD is smooth apart from the band edges: evaluate it on a fine grid, interpolate.
    grid = np.linspace(0.0, fs_out / 2, 8193)
    tot = np.zeros_like(grid)
    for k in ks:
        fk = grid + k * fs_out
        inband = (np.abs(fk) >= lo) & (np.abs(fk) <= hi) & (fk >= -fs_in / 2) & (fk < fs_in / 2)
        g = noise.boxcar_gain2(np.abs(fk), m, fs_in) if average else 1.0
        tot += np.where(inband, g, 0.0)

    def psd_out(fo: np.ndarray) -> np.ndarray:
        # each alias contributes S(f)|H|^2 with S = G/2 (two-sided)
        return np.outer(np.asarray(psd1) / 2.0, np.interp(fo, grid, tot))

    return noise.psd_noise(psd_out, n, fs_out, 3, rng)
