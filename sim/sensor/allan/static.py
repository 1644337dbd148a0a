"""The static simulation: a unit of a preset at rest, for Allan analysis.

:func:`static_series` -- unit ``unit_seed`` of a preset at rest; :func:`static_gyro` -- its
gyroscope at rest on the gyro's own noise stream, analysed like the accelerometer through
:func:`gyro_noise_unit`, over a record long enough to resolve its rate random walk
(:func:`gyro_record`, :func:`static_gyro_series`); :func:`save_static_drive` -- the record as a
drive file.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from accelcal.core.drive import Drive
from accelcal.core.errors import BadInput
from accelcal.core.vocab import AXES
from accelcal.sim import seeds
from accelcal.sim.sensor.allan.theory import chain_autocorr
from accelcal.sim.sensor.chain import decimation, simulate, simulate_gyro
from accelcal.sim.sensor.noise import FLICKER_FLOOR
from accelcal.sim.sensor.spec import G0, FlickerSpec, QuantizationSpec
from accelcal.sim.sensor.spec_file import load_spec
from accelcal.sim.sensor.thermal import read_temperature
from accelcal.sim.sensor.unit import unit_for

#: :func:`gyro_noise_unit` leaves out the gyro's quantization where its white noise at the register
#: spans more than this many LSB (RMS): its share of the variance is below 1/(12 x 50^2).
GYRO_FINE_LSB = 50.0


#: The scenario name of a static Allan run in the seed tree (:mod:`accelcal.sim.seeds`).
SCENARIO = "static"


# -- static simulation ---------------------------------------------------------------------------
def static_seeds(seed: int, unit_seed: int | None = None, power_up: int | None = None) -> dict:
    """The seed record of a static run (:func:`accelcal.sim.seeds.record`, scenario ``static``):
    ``unit_seed`` defaults to ``seed``, ``power_up`` to ``seeds.default_power_up("static", seed)``
    -- so ``allan`` and ``drive --scenario static`` with the same seeds are the same power cycle."""
    for name, v in (("--seed", seed), ("--unit-seed", unit_seed), ("--power-up", power_up)):
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0):
            raise BadInput(f"must be a non-negative integer, got {v!r}", field=name)
    unit_seed = seed if unit_seed is None else unit_seed
    power_up = seeds.default_power_up(SCENARIO, seed) if power_up is None else power_up
    return seeds.record(unit_seed, SCENARIO, seed, power_up)


def static_series(sensor: str, hours: float, seed: int, unit_seed: int | None = None,
                  overrides: dict | None = None, input_hz: float | None = None, power_up: int | None = None):
    """Simulate the sensor lying flat at rest at its reference temperature for ``hours``.

    The unit is ``sensor_unit.unit_for(spec, unit_seed, power_up)`` and the noise
    ``seeds.noise_rng(unit_seed, "static", seed, power_up)`` (:func:`static_seeds` for the
    defaults), so the unit is the one ``accelcal drive`` builds from the same ``unit_seed``.
    The input rate defaults to the ODR: for a constant input the decimating average is the
    identity and all noise is generated at the ODR anyway, so the statistics are those of any
    input rate (``input_hz`` sets another one, e.g. the physics rate, and is validated).
    Vibration is switched off (engine off). Returns ``(unit, output, fs_in, f_true)``.
    """
    if not (isinstance(hours, (int, float)) and math.isfinite(hours) and hours > 0):
        raise BadInput(f"must be a positive number of hours, got {hours!r}", field="--hours")
    rec = static_seeds(seed, unit_seed, power_up)
    ov = dict(overrides or {})
    ov["vibration.enabled"] = False
    spec = load_spec(sensor, ov)
    unit = unit_for(spec, rec["unit_seed"], rec["power_up"])
    fs = spec.output.odr_hz if input_hz is None else input_hz
    decimation(spec, fs)  # ODR above the input rate -> BadInput before allocating
    n = int(round(hours * 3600 * fs))
    if n < 64 * decimation(spec, fs):
        raise BadInput(f"{hours:g} h at {fs:g} Hz gives fewer than 64 output samples", field="--hours")
    if n > 200_000_000:
        raise BadInput(f"{hours:g} h at {fs:g} Hz is {n} samples; at most 2e8", field="--hours")
    f_true = np.zeros((n, 3))
    f_true[:, 2] = G0
    temp = np.full(n, spec.temperature.reference_c)
    out = simulate(unit, f_true, temp, fs, seeds.noise_rng(rec["unit_seed"], SCENARIO, seed, rec["power_up"]))
    return unit, out, fs, f_true


def static_gyro(unit, f_true: np.ndarray, fs: float, seed_record: dict) -> np.ndarray:
    """The unit's gyroscope beside :func:`static_series`'s accelerometer: at rest (``w_true = 0``;
    the Earth's rate, 15 deg/h, is not modelled), the same specific force and reference
    temperature, on ``seeds.gyro_noise_rng`` of the same seed record. Returns ``w_raw`` (M, 3)."""
    r = seed_record
    temp = np.full(len(f_true), unit.spec.temperature.reference_c)
    return simulate_gyro(unit, np.zeros_like(f_true), f_true, temp, fs,
                         seeds.gyro_noise_rng(r["unit_seed"], SCENARIO, r["seed"], r["power_up"]))


#: The gyro's rate random walk K is read where it holds this share of the Allan variance.
GYRO_K_SHARE = 0.9


#: Relative standard deviation sought for the Allan deviation at that tau: 1/sqrt(2 (M - 1)) with M
#: non-overlapping clusters (IEEE 952-1997, C.1; NIST SP 1065 sec. 5.3), so 10 % is 2 sigma of
#: a one-point read-off; the joint fit pools the taus around it and does better (module docstring).
GYRO_K_REL_SD = 0.05


#: The longest gyro record :func:`gyro_record` asks for (100 Hz: 8.6e6 samples, ~0.2 GB per array).
GYRO_MAX_HOURS = 24.0


def gyro_record(unit, hours: float, max_hours: float = GYRO_MAX_HOURS, rel_sd: float = GYRO_K_REL_SD) -> dict:
    """How long the static gyro record must be for its rate random walk ``K`` to be resolved.

    Per axis, ``tau_k`` is where ``K^2 tau / 3`` holds :data:`GYRO_K_SHARE` of the Allan variance
    ``N^2 / tau + (0.664 B)^2 + K^2 tau / 3`` (IEEE 952-1997, Annex C; the unit's configured gyro
    terms), i.e. the positive root of ``(1 - s) K^2 tau^2 / 3 - s (0.664 B)^2 tau - s N^2 = 0``.
    With ``M`` non-overlapping clusters there, the Allan deviation's relative standard deviation is
    ``1 / sqrt(2 (M - 1))`` (IEEE 952, C.1), so ``M = 1 + 1 / (2 rel_sd^2)`` (201 at 5 %) and the
    record ``M tau_k``. The consumer gyro (N 2.69 mdps/rtHz two-sided, B 10 deg/h, K 0.5 mdps/rts):
    tau_k = 370 s, 20.6 h; at 2 h (19 clusters) the fitted K scattered 10.8 % (1 sigma, 30 axes).
    Returns ``{"hours", "hours_needed", "tau_k_s", "clusters", "k_resolved"}``: ``hours`` is
    ``max(hours, hours_needed)`` where that is at most ``max_hours``, else ``hours`` as given
    (K too slow to resolve in a day: the automotive gyro's tau_k is 6.5 h), with ``k_resolved``
    False; ``None`` figures where the gyro has no random walk."""
    g = unit.gyro
    s = GYRO_K_SHARE
    clusters = 1 + math.ceil(1.0 / (2.0 * rel_sd * rel_sd))
    taus = []
    for i in range(3):
        k2 = float(g.rw_k[i]) ** 2
        if k2 <= 0:
            continue
        f2 = (FLICKER_FLOOR * float(g.flicker_b[i])) ** 2
        a, b, c = (1 - s) * k2 / 3.0, s * f2, s * float(g.n2[i]) ** 2
        taus.append((b + math.sqrt(b * b + 4 * a * c)) / (2 * a))
    if not taus:
        return {"hours": hours, "hours_needed": None, "tau_k_s": None, "clusters": None, "k_resolved": None}
    tau_k = max(taus)
    need = clusters * tau_k / 3600.0
    ok = need <= max_hours
    return {"hours": max(hours, need) if ok else hours, "hours_needed": need, "tau_k_s": tau_k,
            "clusters": clusters, "k_resolved": bool(ok or need <= hours)}


def static_gyro_series(unit, hours: float, fs: float, seed_record: dict) -> np.ndarray:
    """:func:`static_gyro` over its own record of ``hours`` at input rate ``fs`` (at rest, flat,
    reference temperature): the gyro's record may be longer than the accelerometer's
    (:func:`gyro_record`). Same stream, so at the accelerometer's length it is :func:`static_gyro`."""
    n = int(round(hours * 3600 * fs))
    if n > 200_000_000:
        raise BadInput(f"{hours:g} h at {fs:g} Hz is {n} samples; at most 2e8", field="--gyro-hours")
    if n < 64 * decimation(unit.spec, fs):
        raise BadInput(f"{hours:g} h at {fs:g} Hz gives fewer than 64 output samples", field="--gyro-hours")
    f_true = np.zeros((n, 3))
    f_true[:, 2] = G0
    return static_gyro(unit, f_true, fs, seed_record)


def gyro_noise_unit(unit):
    """The unit with its gyroscope's noise terms where the accelerometer's stand (white ``n2``, 1/f
    ``flicker_b`` and its design, random walk ``rw_k``, no Gauss-Markov, the gyro's LSB as the
    ``round`` quantizer), so :func:`analyze`'s theory, read-off and intervals apply unchanged: the
    chain is the same (shared ODR and low-pass) and every formula is linear in the signal's unit,
    so rad/s simply stand where m/s^2 did (the quantizer's LSB is stored in ``lsb_mg`` as
    ``lsb / (G0 1e-3)``, which the analysis multiplies back)."""
    g, gs = unit.gyro, unit.spec.gyro
    if g is None:
        raise BadInput("the unit has no gyro (gyro.enabled = false)", source=unit.spec.source,
                       field="key 'gyro.enabled'")
    lsb = gs.lsb_mdps * math.pi / 180e3
    chain = chain_autocorr(unit.spec, unit.spec.output.odr_hz)
    spread = float(np.max(g.n2)) * math.sqrt(unit.spec.output.odr_hz * (1.0 if chain is None else float(chain[0])))
    if lsb > 0 and spread > GYRO_FINE_LSB * lsb:
        # a 32-bit register (ADIS16470: 1.5e-3 mdps) under noise of thousands of codes: rounding adds
        # LSB^2/12 against a noise variance over 2500 LSB^2 (< 4e-5 of it), and the exact model of
        # rounding (noise.autocov_rounded, a sum over every code the noise spans) would cost minutes
        lsb = 0.0
    spec = replace(unit.spec,
                   flicker=FlickerSpec(enabled=True, tau_min_s=gs.flicker_tau_min_s, tau_max_s=gs.flicker_tau_max_s,
                                       poles_per_decade=gs.flicker_poles_per_decade),
                   quantization=QuantizationSpec(enabled=lsb > 0, lsb_mg=lsb / (G0 * 1e-3) if lsb > 0 else 1.0,
                                                 mode="round"))
    z3 = np.zeros(3)
    return replace(unit, spec=spec, n2=g.n2, gm_sigma=z3, flicker_b=g.flicker_b, rw_k=g.rw_k)


def save_static_drive(path, unit, out, fs_in: float, f_true: np.ndarray, *, seed_record: dict,
                      w_raw: np.ndarray | None = None):
    """Write the static recording as a ``sim`` drive: every SIM_REQUIRED column filled with the
    static truth (f = (0, 0, g), no motion, identity pose), the band-limited truth, the unit in
    ``meta["sensor"]`` and the seed tree in ``meta["seeds"]``; ``w_raw_*`` from ``w_raw``
    (:func:`static_gyro`) when given."""
    idx = out.idx
    m = len(idx)
    z = np.zeros(m)
    cols = {"t": idx / fs_in}
    for i, a in enumerate(AXES):
        cols[f"f_true_{a}"] = f_true[idx, i].copy()
        cols[f"f_band_{a}"] = out.f_band[:, i].copy()
        cols[f"a_kin_{a}"] = z.copy()
        cols[f"a_band_{a}"] = z.copy()
        cols[f"w_true_{a}"] = z.copy()
        cols[a] = z.copy()
    cols.update({"qw": np.ones(m), "qx": z.copy(), "qy": z.copy(), "qz": z.copy(), "v": z.copy(),
                 "enc_counts": np.zeros(m, dtype=np.int64), "a_enc": z.copy(),
                 # the part's reading of its die temperature, beside the truth (as sim.pipeline writes them)
                 "temp": read_temperature(unit.spec.temp_sensor, unit.temp_offset_c, out.temp, out.fs_out,
                                          seeds.temp_sensor_noise_rng(seed_record["unit_seed"], SCENARIO,
                                                                      seed_record["seed"], seed_record["power_up"])),
                 "temp_true": out.temp})
    for i, a in enumerate(AXES):
        cols[f"a_raw_{a}"] = out.a_raw[:, i]
        if w_raw is not None:
            cols[f"w_raw_{a}"] = w_raw[:, i]
    meta = {"source": "sim", "scenario": SCENARIO, "seed": seed_record["seed"],
            "unit_seed": seed_record["unit_seed"], "power_up": seed_record["power_up"], "seeds": dict(seed_record),
            "vehicle": None, "sensor": unit.to_dict(), "physics_hz": fs_in, "odr_hz": out.fs_out}
    return Drive(cols, meta).save(path)
