"""Reading a sensor spec: a preset name or a TOML path, dotted-key overrides, every value checked.

:func:`load_spec` resolves a preset (``sim/sensor/presets/NAME.toml``) or a path, applies overrides
and builds a :class:`accelcal.sim.sensor.spec.SensorSpec` through :func:`build_spec`, which checks
each key against the schema of :mod:`accelcal.sim.sensor.spec` (kind, unit, constraint), converts
explicit units (``"0.0011 m/s^2/rtHz"``, by the one table of :mod:`accelcal.core.units`) and runs
the checks that span sections. Bad input raises
:class:`accelcal.core.errors.BadInput` naming the file and the key.
"""
from __future__ import annotations

import difflib
import math
import re
import tomllib
from dataclasses import fields
from pathlib import Path

import numpy as np

from accelcal.core import resources, units
from accelcal.core.errors import BadInput, did_you_mean
from accelcal.sim.sensor import vibration
from accelcal.sim.sensor.spec import CHOICES, SECTIONS, SIGMA_CONVENTIONS, TOP_KEYS, SensorSpec

_UNIT_STRING = re.compile(r"^\s*([-+0-9.eE]+)\s*(\S.*?)\s*$")


# -- loading & validation ------------------------------------------------------------------------
def _resolve(name_or_path: str) -> Path:
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists() or "/" in str(name_or_path):
        if not p.exists():
            raise BadInput("sensor spec file does not exist", source=str(p))
        return p
    shipped = resources.presets("sensor")
    if name_or_path not in shipped:
        raise BadInput(f"unknown sensor preset {name_or_path!r}{did_you_mean(name_or_path, shipped)} "
                       f"(presets: {', '.join(shipped)}; "
                       "or give a path to a .toml file)", field="--sensor")
    return shipped[name_or_path]


def load_spec(name_or_path: str, overrides: dict[str, object] | None = None) -> SensorSpec:
    """Load a preset name (``sim/sensor/presets/NAME.toml``) or a TOML path, apply dotted-key overrides.

    ``overrides`` such as ``{"noise.density_ug": 300.0, "vibration.enabled": True}`` are validated
    exactly like the file. Raises :class:`BadInput` naming the file and the key on any problem.
    """
    path = _resolve(str(name_or_path))
    where = str(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise BadInput(f"not valid TOML ({exc})", source=where) from None
    for k, v in (overrides or {}).items():
        parts = str(k).split(".")
        if len(parts) == 1 and parts[0] in TOP_KEYS:
            raw[parts[0]] = v
            continue
        if len(parts) != 2:
            raise BadInput(f"override key must be SECTION.KEY (e.g. 'noise.density_ug'), got {k!r}",
                           source=where, field=f"key {k!r}")
        sec, key = parts
        _check_known(sec, key, where)
        raw.setdefault(sec, {})
        if not isinstance(raw[sec], dict):
            raise BadInput(f"[{sec}] must be a table", source=where, field=f"key {sec!r}")
        raw[sec][key] = v
    try:
        return build_spec(raw, where)
    except BadInput as exc:
        hit = [k for k in (overrides or {}) if f"'{k}'" in str(exc)]
        if not hit:
            raise
        # the file is fine; say that the offending value came from an override
        err = BadInput(str(exc).replace(f"{where}: ", f"{where} (override {hit[0]}={overrides[hit[0]]!r}): ", 1))
        err.source, err.field = exc.source, exc.field
        raise err from None


def _check_known(sec: str, key: str | None, where: str) -> None:
    if sec not in SECTIONS:
        hint = difflib.get_close_matches(sec, list(SECTIONS) + list(TOP_KEYS), n=1)
        raise BadInput(f"unknown section{' (did you mean ' + repr(hint[0]) + '?)' if hint else ''}; "
                       f"known: {', '.join(SECTIONS)}", source=where, field=f"key {sec!r}")
    if key is None:
        return
    names = [f.name for f in fields(SECTIONS[sec])]
    if key not in names:
        hint = difflib.get_close_matches(key, names, n=1, cutoff=0.5)
        raise BadInput(f"unknown key{' (did you mean ' + repr(sec + '.' + hint[0]) + '? check the unit suffix)' if hint else ''}; "
                       f"[{sec}] has: {', '.join(names)}", source=where, field=f"key '{sec}.{key}'")


def build_spec(raw: dict, where: str) -> SensorSpec:
    top = {}
    for k in TOP_KEYS:
        v = raw.get(k, "3sigma" if k == "sigma_convention" else "")
        if not isinstance(v, str):
            raise BadInput(f"must be a string, got {v!r}", source=where, field=f"key {k!r}")
        top[k] = v
    if top["sigma_convention"] not in SIGMA_CONVENTIONS:
        raise BadInput(f"{top['sigma_convention']!r} is not one of {', '.join(SIGMA_CONVENTIONS)} (how the "
                       "datasheet's typ +- figures, the *_3sigma spreads, are read)", source=where,
                       field="key 'sigma_convention'")
    for k, v in raw.items():
        if k in TOP_KEYS:
            continue
        _check_known(k, None, where)  # an unknown top-level key or section
        if not isinstance(v, dict):
            raise BadInput("must be a [table]", source=where, field=f"key {k!r}")
        for key in v:
            _check_known(k, key, where)
    secs = {}
    for sec, cls in SECTIONS.items():
        table = raw.get(sec, {})
        vals = {}
        for f in fields(cls):
            full = f"{sec}.{f.name}"
            vals[f.name] = _coerce(table[f.name], f, full, where) if f.name in table else f.default
        secs[sec] = cls(**vals)
    spec = SensorSpec(source=where, **top, **secs)
    _cross_checks(spec, where)
    return spec


def _number(v, f, full: str, where: str) -> float:
    md = f.metadata
    if isinstance(v, bool):
        raise BadInput(f"must be a number, got {v!r}", source=where, field=f"key '{full}'")
    if isinstance(v, str):
        m = _UNIT_STRING.match(v)
        if not m:
            raise BadInput(f"{v!r} is not 'NUMBER UNIT'", source=where, field=f"key '{full}'")
        spellings = units.QUANTITIES[md["dim"]]
        unit = m.group(2)
        if unit not in spellings:
            raise BadInput(f"unknown unit {unit!r} in {v!r} (expected one of: {', '.join(spellings)})",
                           source=where, field=f"key '{full}'")
        try:
            num = float(m.group(1))
        except ValueError:
            raise BadInput(f"{m.group(1)!r} is not a number", source=where, field=f"key '{full}'") from None
        # the one table's factors (accelcal.core.units); the key's own unit is the number itself
        v = units.convert(num, unit, md["unit"])
    if not isinstance(v, (int, float)):
        raise BadInput(f"must be a number, got {v!r}", source=where, field=f"key '{full}'")
    v = float(v)
    if not math.isfinite(v):
        raise BadInput(f"must be finite, got {v!r}", source=where, field=f"key '{full}'")
    chk = md["check"]
    if chk == ">0" and not v > 0:
        raise BadInput(f"must be > 0 {md['unit']}, got {v!r}", source=where, field=f"key '{full}'")
    if chk == ">=0" and not v >= 0:
        raise BadInput(f"must be >= 0 {md['unit']}, got {v!r}", source=where, field=f"key '{full}'")
    return v


def _coerce(v, f, full: str, where: str):
    kind = f.metadata["kind"]
    bad = lambda msg: BadInput(msg, source=where, field=f"key '{full}'")  # noqa: E731
    if kind == "bool":
        if not isinstance(v, bool):
            raise bad(f"must be true or false, got {v!r}")
        return v
    if kind == "int":
        if isinstance(v, bool) or not isinstance(v, int) and not (isinstance(v, float) and v.is_integer()):
            raise bad(f"must be an integer, got {v!r}")
        lo, hi = (int(x) for x in f.metadata["check"].split(".."))
        if not lo <= int(v) <= hi:
            raise bad(f"must be in {lo}..{hi}, got {v!r}")
        return int(v)
    if kind == "choice":
        allowed = CHOICES[tuple(full.split("."))]
        if v not in allowed:
            raise bad(f"must be one of {', '.join(map(repr, allowed))}, got {v!r}")
        return v
    if kind == "profile":
        if not isinstance(v, str):
            raise bad(f"must be a profile name or a path (a string), got {v!r}")
        if v:
            vibration.load(v, where)
        return v
    if kind == "float":
        return _number(v, f, full, where)
    if kind == "vec3":
        if isinstance(v, (list, tuple)):
            if len(v) != 3:
                raise bad(f"must be a number or a list of 3 numbers [x, y, z], got {len(v)} values")
            return tuple(_number(x, f, full, where) for x in v)
        x = _number(v, f, full, where)
        return (x, x, x)
    if kind == "pair":
        if not isinstance(v, (list, tuple)) or len(v) != 2:
            raise bad(f"must be a list [low, high], got {v!r}")
        lo, hi = (_number(x, f, full, where) for x in v)
        if not lo < hi:
            raise bad(f"low must be < high, got {v!r}")
        return (lo, hi)
    if kind == "floats":
        if not isinstance(v, (list, tuple)):
            raise bad(f"must be a list of numbers, got {v!r}")
        return tuple(_number(x, f, full, where) for x in v)
    if kind == "vec3s":
        if not isinstance(v, (list, tuple)):
            raise bad(f"must be a list of [x, y, z] lists, got {v!r}")
        out = []
        for row in v:
            if not isinstance(row, (list, tuple)) or len(row) != 3:
                raise bad(f"each entry must be [x, y, z], got {row!r}")
            out.append(tuple(_number(x, f, full, where) for x in row))
        return tuple(out)
    if kind == "mat3":
        if not isinstance(v, (list, tuple)) or len(v) != 3 or any(
                not isinstance(r, (list, tuple)) or len(r) != 3 for r in v):
            raise bad("must be a 3x3 matrix [[...], [...], [...]]")
        m = tuple(tuple(_number(x, f, full, where) for x in r) for r in v)
        arr = np.array(m)
        if abs(np.linalg.det(arr)) < 1e-6 or np.linalg.cond(arr) > 1e6:
            raise bad(f"matrix is singular (det {np.linalg.det(arr):.3g}); the axes must be independent")
        return m
    raise AssertionError(kind)  # schema error, not user input


def _check_flicker_band(min_key: str, max_key: str, tau_min: float, tau_max: float, on: bool, odr_hz: float,
                        where: str) -> None:
    """The 1/f band of the accelerometer or the gyro (:class:`accelcal.sim.sensor.noise.FlickerDesign`'s
    poles span ``[1/tau_max, 1/tau_min]``): ordered, and, where the term is on, its fastest time
    constant at least two output samples, so its fastest pole lies below the Nyquist rate."""
    if tau_max <= tau_min:
        raise BadInput(f"must exceed {min_key} ({tau_min:g} s), got {tau_max:g}", source=where, field=f"key '{max_key}'")
    if on and tau_min * odr_hz < 2:
        raise BadInput(f"must be >= 2 output samples ({2 / odr_hz:g} s), got {tau_min:g}",
                       source=where, field=f"key '{min_key}'")


def _cross_checks(spec: SensorSpec, where: str) -> None:
    if spec.filter.enabled and spec.filter.bandwidth_hz >= spec.output.odr_hz / 2:
        raise BadInput(f"must be below odr/2 = {spec.output.odr_hz / 2:g} Hz, got {spec.filter.bandwidth_hz:g}",
                       source=where, field="key 'filter.bandwidth_hz'")
    fl = spec.flicker
    _check_flicker_band("flicker.tau_min_s", "flicker.tau_max_s", fl.tau_min_s, fl.tau_max_s,
                        fl.enabled and any(fl.b_ug), spec.output.odr_hz, where)
    gm = spec.gauss_markov
    if gm.enabled and any(gm.sigma_ug) and min(gm.tau_s) * spec.output.odr_hz < 1:
        raise BadInput(f"must be >= one output sample ({1 / spec.output.odr_hz:g} s), got {min(gm.tau_s):g}",
                       source=where, field="key 'gauss_markov.tau_s'")
    q = spec.quantization
    if q.enabled and q.lsb_mg * 1e-3 >= spec.output.range_g:
        raise BadInput(f"LSB {q.lsb_mg:g} mg is not below the range {spec.output.range_g:g} g",
                       source=where, field="key 'quantization.lsb_mg'")
    g = spec.gyro
    _check_flicker_band("gyro.flicker_tau_min_s", "gyro.flicker_tau_max_s", g.flicker_tau_min_s, g.flicker_tau_max_s,
                        g.enabled and any(g.flicker_b_dph), spec.output.odr_hz, where)
    if g.lsb_mdps * 1e-3 >= g.range_dps:
        raise BadInput(f"LSB {g.lsb_mdps:g} mdps is not below the range {g.range_dps:g} dps",
                       source=where, field="key 'gyro.lsb_mdps'")
    v = spec.vibration
    if len(v.orders) != len(v.order_amp_mg):
        raise BadInput(f"has {len(v.order_amp_mg)} entries but vibration.orders has {len(v.orders)}",
                       source=where, field="key 'vibration.order_amp_mg'")


def list_presets() -> list[dict]:
    """The shipped presets: ``[{"name", "description", "path", "part", "datasheet", "sigma_convention"}]``
    sorted by name (each figure's own source is a comment beside it in the preset file)."""
    out = []
    for name, p in resources.presets("sensor").items():
        spec = load_spec(str(p))
        out.append({"name": name, "description": spec.description, "path": str(p), "part": spec.part,
                    "datasheet": spec.datasheet, "sigma_convention": spec.sigma_convention})
    return out
