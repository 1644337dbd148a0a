"""The one gravity constant and the one table of units every sensor spec key may carry.

:data:`G0` is standard gravity g_n, exact by definition (3rd CGPM, 1901,
"valeur adoptée dans le Service international des Poids et Mesures"; ISO 80000-3:2019, item 3-9.2;
BIPM SI Brochure, 9th ed.): what "1 g" means in every datasheet figure (mg, ug/sqrt(Hz), g^2/Hz,
ug/g^2). It is not the local gravity of a drive's world (the vehicle model's own value).
Everything else writes ``G0`` (or ``g_n = G0``): a grep for its digits in sim/, calib/ and accelcal/
finds the one line that defines it.

:data:`UNITS` maps each unit spelling to its SI unit and the factor to SI (``value * factor`` is
the value in SI). Three readers use it: the spec (:mod:`accelcal.sim.sensor.spec`: a value written
with an explicit unit, ``density_ug = "0.0011 m/s^2/rtHz"``, is converted into the key's own unit by
the ratio of the two factors, within the key's quantity, :data:`QUANTITIES`), the unit draw
(:mod:`accelcal.sim.sensor.unit`: spec units -> the SI parameters of a realized unit) and
``accelcal sensors --show P --si``. Temperatures stay in degC (a coherent derived SI unit, as
MATLAB's ``accelparams`` takes them); a temperature *difference* in degC is one in K.

Revolutions per minute: ``rpm -> Hz, 1/60`` (one revolution per second is one hertz of the
rotation). ``vibration.engine_rpm`` is read as ``order * engine_rpm / 60`` Hz
(:func:`accelcal.sim.sensor.chain.simulate`), so 1/60 is its factor to SI; the 1.0 the spec's old
table gave was the factor of its only spelling relative to itself, never a conversion to SI.

This module imports nothing but :mod:`math` (``accelcal --help`` and ``sensors`` load it cheaply).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

#: standard gravity g_n, m/s^2 (3rd CGPM 1901; ISO 80000-3): the "g" of every datasheet unit
G0 = 9.80665

_DEG = math.pi / 180.0


@dataclass(frozen=True)
class Unit:
    """One unit spelling: its SI unit and ``factor`` (1 of this unit in SI).

    ``parts``: the factor as the unit draw has always applied it, one multiplication per part
    (``x * G0 * 1e-6`` for ug, rather than ``x * (G0 * 1e-6)``): the two can differ in the last bit,
    and every drive behind RESULTS.md was drawn that way (:func:`to_si`, ``stepwise``)."""

    si: str
    factor: float
    parts: tuple[float, ...] = ()


def _u(si: str, factor: float, *parts: float) -> Unit:
    return Unit(si, factor, parts)


#: unit spelling -> (SI unit, factor to SI). Factors are written as the spec has always computed
#: them (``_DEG / 60.0``, not ``_DEG * (1 / 60)``), so a value with an explicit unit converts to
#: the same float it always did.
UNITS: dict[str, Unit] = {
    # acceleration
    "m/s^2": _u("m/s^2", 1.0), "m/s2": _u("m/s^2", 1.0), "g": _u("m/s^2", G0),
    "mg": _u("m/s^2", G0 * 1e-3, G0, 1e-3), "ug": _u("m/s^2", G0 * 1e-6, G0, 1e-6),
    # white-noise density (velocity random walk)
    "m/s^2/rtHz": _u("m/s^2/rtHz", 1.0), "m/s^2/sqrt(Hz)": _u("m/s^2/rtHz", 1.0),
    "mg/rtHz": _u("m/s^2/rtHz", G0 * 1e-3), "mg/sqrt(Hz)": _u("m/s^2/rtHz", G0 * 1e-3),
    "ug/rtHz": _u("m/s^2/rtHz", G0 * 1e-6, G0, 1e-6), "ug/sqrt(Hz)": _u("m/s^2/rtHz", G0 * 1e-6, G0, 1e-6),
    "m/s/rth": _u("m/s^2/rtHz", 1 / 60.0), "m/s/sqrt(h)": _u("m/s^2/rtHz", 1 / 60.0),   # 1 sqrt(h) = 60 sqrt(s)
    # bias random walk
    "m/s^2/rts": _u("m/s^2/rts", 1.0), "m/s^2*rtHz": _u("m/s^2/rts", 1.0),
    "ug/rts": _u("m/s^2/rts", G0 * 1e-6, G0, 1e-6), "ug*rtHz": _u("m/s^2/rts", G0 * 1e-6, G0, 1e-6),
    "mg/rts": _u("m/s^2/rts", G0 * 1e-3), "m/s^2/rth": _u("m/s^2/rts", 1 / 60.0),
    # ratios
    "1": _u("1", 1.0), "%": _u("1", 1e-2), "ppm": _u("1", 1e-6),
    # angle, time, frequency, temperature
    "rad": _u("rad", 1.0), "mrad": _u("rad", 1e-3), "deg": _u("rad", math.pi / 180),
    "s": _u("s", 1.0), "ms": _u("s", 1e-3), "min": _u("s", 60.0), "h": _u("s", 3600.0),
    "Hz": _u("Hz", 1.0), "kHz": _u("Hz", 1e3), "rpm": _u("Hz", 1 / 60.0),
    "degC": _u("degC", 1.0), "C": _u("degC", 1.0), "K": _u("K", 1.0),
    # temperature coefficients (per K = per degC of difference)
    "m/s^2/K": _u("m/s^2/K", 1.0), "mg/K": _u("m/s^2/K", G0 * 1e-3), "mg/degC": _u("m/s^2/K", G0 * 1e-3),
    "ug/K": _u("m/s^2/K", G0 * 1e-6), "ug/degC": _u("m/s^2/K", G0 * 1e-6),
    "1/K": _u("1/K", 1.0), "ppm/K": _u("1/K", 1e-6), "ppm/degC": _u("1/K", 1e-6), "%/K": _u("1/K", 1e-2),
    "%/degC": _u("1/K", 1e-2),
    "m/s^2/K^2": _u("m/s^2/K^2", 1.0), "mg/K^2": _u("m/s^2/K^2", G0 * 1e-3), "ug/K^2": _u("m/s^2/K^2", G0 * 1e-6),
    "1/K^2": _u("1/K^2", 1.0), "ppm/K^2": _u("1/K^2", 1e-6),
    # a shift per squared input (g^2 cross-coupling, vibration rectification)
    "ug/g^2": _u("1/(m/s^2)", 1e-6 / G0), "mg/g^2": _u("1/(m/s^2)", 1e-3 / G0), "1/(m/s^2)": _u("1/(m/s^2)", 1.0),
    # vibration PSD
    "g^2/Hz": _u("(m/s^2)^2/Hz", G0 * G0, G0, G0), "(m/s^2)^2/Hz": _u("(m/s^2)^2/Hz", 1.0),
    "m^2/s^4/Hz": _u("(m/s^2)^2/Hz", 1.0),
    # the gyroscope (SI: rad/s); 1 deg/h/sqrt(h) = 1/60 deg/h/sqrt(s)
    "rad/s": _u("rad/s", 1.0), "dps": _u("rad/s", _DEG), "deg/s": _u("rad/s", _DEG),
    "mdps": _u("rad/s", _DEG * 1e-3), "deg/h": _u("rad/s", _DEG / 3600.0),
    "rad/s/rtHz": _u("rad/s/rtHz", 1.0), "dps/rtHz": _u("rad/s/rtHz", _DEG),
    "mdps/rtHz": _u("rad/s/rtHz", _DEG * 1e-3, _DEG, 1e-3), "deg/rth": _u("rad/s/rtHz", _DEG / 60.0),
    "rad/s/rts": _u("rad/s/rts", 1.0), "dps/rts": _u("rad/s/rts", _DEG),
    "mdps/rts": _u("rad/s/rts", _DEG * 1e-3, _DEG, 1e-3), "deg/h/rth": _u("rad/s/rts", _DEG / 3600.0 / 60.0),
    "rad/s/(m/s^2)": _u("rad/s/(m/s^2)", 1.0), "dps/g": _u("rad/s/(m/s^2)", _DEG / G0),
    "mdps/g": _u("rad/s/(m/s^2)", _DEG * 1e-3 / G0), "deg/h/g": _u("rad/s/(m/s^2)", _DEG / 3600.0 / G0),
    "rad/s/K": _u("rad/s/K", 1.0), "dps/K": _u("rad/s/K", _DEG), "dps/degC": _u("rad/s/K", _DEG),
    "mdps/K": _u("rad/s/K", _DEG * 1e-3), "mdps/degC": _u("rad/s/K", _DEG * 1e-3),
}

#: quantity (a spec key's ``dim``) -> the spellings a value of it may be written in. Every spelling
#: of one quantity has one SI unit (temperature differences: degC and K, both factor 1).
QUANTITIES: dict[str, tuple[str, ...]] = {
    "accel": ("m/s^2", "m/s2", "g", "mg", "ug"),
    "density": ("m/s^2/rtHz", "m/s^2/sqrt(Hz)", "mg/rtHz", "mg/sqrt(Hz)", "ug/rtHz", "ug/sqrt(Hz)", "m/s/rth",
                "m/s/sqrt(h)"),
    "rw": ("m/s^2/rts", "m/s^2*rtHz", "ug/rts", "ug*rtHz", "mg/rts", "m/s^2/rth"),
    "ratio": ("1", "%", "ppm"),
    "angle": ("rad", "mrad", "deg"),
    "time": ("s", "ms", "min", "h"),
    "freq": ("Hz", "kHz"),
    "temp": ("degC", "C"),
    "temp_diff": ("K", "degC"),
    "tc_accel": ("m/s^2/K", "mg/K", "mg/degC", "ug/K", "ug/degC"),
    "tc_ratio": ("1/K", "ppm/K", "ppm/degC", "%/K", "%/degC"),
    "tc2_accel": ("m/s^2/K^2", "mg/K^2", "ug/K^2"),
    "tc2_ratio": ("1/K^2", "ppm/K^2"),
    "vre": ("ug/g^2", "mg/g^2", "1/(m/s^2)"),
    "psd": ("g^2/Hz", "(m/s^2)^2/Hz", "m^2/s^4/Hz"),
    "rpm": ("rpm",),
    "rate": ("rad/s", "dps", "deg/s", "mdps", "deg/h"),
    "rate_density": ("rad/s/rtHz", "dps/rtHz", "mdps/rtHz", "deg/rth"),
    "rate_rw": ("rad/s/rts", "dps/rts", "mdps/rts", "deg/h/rth"),
    "g_sens": ("rad/s/(m/s^2)", "dps/g", "mdps/g", "deg/h/g"),
    "tc_rate": ("rad/s/K", "dps/K", "dps/degC", "mdps/K", "mdps/degC"),
    "count": ("1",),
}


def factor(unit: str) -> float:
    """1 ``unit`` in SI (KeyError for a spelling the table does not know)."""
    return UNITS[unit].factor


def si_unit(unit: str) -> str:
    """The SI unit ``unit`` converts to."""
    return UNITS[unit].si


def to_si(x, unit: str, *, stepwise: bool = False):
    """``x`` in ``unit`` -> SI: ``x * factor``; ``stepwise``: one multiplication per part of the
    factor (``x * G0 * 1e-6``), the order the unit draw has always used (:class:`Unit`)."""
    u = UNITS[unit]
    if not stepwise or not u.parts:
        return x * u.factor
    for p in u.parts:
        x = x * p
    return x


def convert(x: float, unit: str, to: str) -> float:
    """``x`` in ``unit`` -> ``to`` (the same quantity): ``x`` itself when they are one spelling,
    else ``x * factor(unit) / factor(to)``."""
    if unit == to:
        return x
    return x * UNITS[unit].factor / UNITS[to].factor
