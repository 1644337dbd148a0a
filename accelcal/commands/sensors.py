"""`accelcal sensors`: list sensor presets or show one in full"""
from __future__ import annotations

import json
import tomllib

from accelcal.core.errors import BadInput
from accelcal.core.units import G0, UNITS

HELP = "list sensor presets or show one in full"
DESCRIPTION = ("List the accelerometer presets in sim/sensor/presets/ (ideal, consumer, automotive, tactical, paper, adxl355, iim42652) with the datasheet behind each (every figure's source is a comment in its file), "
               "or print one spec in full with --show NAME (a preset name or a path to a .toml file). "
               "--set KEY=VALUE applies dotted-key overrides (e.g. noise.density_ug=300) and validates them. "
               "--si prints the spec in SI units (m/s^2, rad, 1/K, ...; 1 g = g_n, standard gravity), as MATLAB's "
               "accelparams takes it, each value with its unit and the preset's own value beside it.")
#: key suffixes that name the preset's unit, dropped from the SI key (density_ug -> density)
UNIT_SUFFIXES = ("_ug_per_g2", "_mg_per_k2", "_ppm_per_k2", "_ug_rts", "_mg_per_k", "_ppm_per_k", "_pct_fs", "_pct", "_ug", "_mg", "_ppm", "_deg", "_g2_hz",
                 "_rpm", "_g", "_c", "_mdps_rts", "_dps_per_k", "_dps_per_g", "_mdps", "_dps", "_dph")


def add_arguments(p):
    p.add_argument("--show", metavar="NAME", help="print the full spec of a preset (or a .toml path)")
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                   help="override a spec key (TOML value syntax), e.g. --set noise.density_ug=300; repeatable")
    p.add_argument("--schema", action="store_true", help="print every key with its unit, constraint and meaning")
    p.add_argument("--si", action="store_true", help="with --show: the spec in SI units (m/s^2, rad, 1/K, ...)")


def parse_overrides(items: list[str]) -> dict:
    """``["noise.density_ug=300", "vibration.enabled=true"]`` -> dict, values parsed as TOML."""
    out = {}
    for item in items:
        if "=" not in item:
            raise BadInput(f"{item!r} is not KEY=VALUE", field="--set")
        k, v = (s.strip() for s in item.split("=", 1))
        try:
            out[k] = tomllib.loads(f"v = {v}")["v"]
        except tomllib.TOMLDecodeError:
            out[k] = v  # a bare string such as 'two-sided' or '110 ug/rtHz'
    return out


def sensor_overrides(items: list[str], presets) -> dict:
    """``--set KEY=VALUE ...`` of a command that simulates drives of one or several ``presets``: parsed
    (:func:`parse_overrides`) and validated on every preset once, at the boundary, so a bad key or value is
    one line (exit 2) naming the preset and the key before anything is simulated. A key of a section the
    preset leaves off (``enabled = false``, and not turned on by the same ``--set``) is refused too: it would
    change nothing, and a run under it would be mistaken for the world it names. ``{}`` without ``--set``."""
    overrides = parse_overrides(items)
    if not overrides:
        return {}
    from accelcal.sim.sensor.spec_file import load_spec   # numpy: not for `accelcal --help`

    for preset in presets:
        load_spec(preset)       # an unknown preset: its own message, not one about --set
        try:
            spec = load_spec(preset, overrides)
        except BadInput as exc:
            raise BadInput(f"preset {preset!r}: {exc}", field="--set") from None
        sections = spec.to_dict()
        for key in overrides:
            sec, _, name = key.partition(".")
            table = sections.get(sec)
            if name and name != "enabled" and isinstance(table, dict) and table.get("enabled") is False:
                raise BadInput(f"{key}={overrides[key]!r} would do nothing: [{sec}] is off in preset {preset!r} "
                               f"(add --set {sec}.enabled=true)", field="--set")
    return overrides


def describe_overrides(overrides: dict) -> str:
    """``--set k=v ...`` as a reader would type it (values as JSON: a string quoted, ``""`` for empty);
    ``""`` without overrides. The line a command prints its setup on carries it, so a figure says its world."""
    return " ".join(f"--set {k}={json.dumps(v)}" for k, v in overrides.items())


def run(args):
    # numpy (via the spec module) stays out of `accelcal --help`: cli.py imports every command module
    from accelcal.sim.sensor import spec as sensor_spec
    from accelcal.sim.sensor import spec_file

    if args.schema:
        return {"schema": sensor_spec.SensorSpec.schema()}
    if args.si and not args.show:
        raise BadInput("--si needs --show NAME", field="--si")
    if args.show:
        spec = spec_file.load_spec(args.show, parse_overrides(args.set))
        out = {"name": spec.name, "source": spec.source, "spec": spec.to_dict()}
        if args.si:
            out["si"] = to_si(out["spec"], sensor_spec.SensorSpec.schema())
        return out
    if args.set:
        raise BadInput("--set needs --show NAME", field="--set")
    return {"presets": spec_file.list_presets()}


def _si_key(key: str) -> str:
    for suffix in sorted(UNIT_SUFFIXES, key=len, reverse=True):   # the longest first: _dps_per_g before _g
        if key.endswith(suffix):
            return key[: -len(suffix)]
    return key


def _scale(v, f: float):
    if isinstance(v, bool) or f == 1.0:
        return v
    if isinstance(v, (int, float)):
        return float(f"{v * f:.12g}")
    if isinstance(v, list):
        return [_scale(x, f) for x in v]
    return v


def to_si(spec: dict, schema: dict) -> dict:
    """section -> {SI key: {"value", "unit", "preset": "80 ug/rtHz"}} of a spec dict (``SensorSpec.to_dict``)."""
    out: dict = {}
    for sec, table in spec.items():
        if not isinstance(table, dict):
            continue
        rows = {}
        for key, v in table.items():
            unit = (schema.get(sec, {}).get(key) or {}).get("unit", "1")
            # the one table (accelcal.core.units): every unit a key carries is in it (tests/test_units.py)
            si_unit, f = UNITS[unit].si, UNITS[unit].factor
            renamed = si_unit != unit          # the key's unit suffix no longer says its unit
            if key.endswith("_pct_fs"):
                si_unit = "1 (of full scale)"
            rows[_si_key(key) if renamed else key] = {
                "value": _scale(v, f), "unit": si_unit,
                "preset": f"{json.dumps(v)} {unit if unit != '1' else ''}".strip()}
        out[sec] = rows
    return out


def render(result) -> str:
    if "presets" in result:
        rows = result["presets"]
        w = max(len(r["name"]) for r in rows) if rows else 4
        lines = []
        for r in rows:
            lines.append(f"{r['name']:<{w}}  {r['description']}")
            if r.get("datasheet"):
                lines.append(f"{'':<{w}}    source: {r['datasheet']} (typ +- read as {r['sigma_convention']}; "
                             f"each figure's source beside it in {r['path']})")
        return "\n".join(lines)
    if "schema" in result:
        lines = []
        for sec, keys in result["schema"].items():
            lines.append(f"[{sec}]")
            for k, md in keys.items():
                choices = f" (one of: {', '.join(md['choices'])})" if md.get("choices") else ""
                lines.append(f"  {k:<26} {md['unit']:<9} {md['check'] or '':<5} {md['doc']}{choices}")
        return "\n".join(lines)
    lines = [f"# {result['name']} ({result['source']})"]
    if "si" in result:
        lines[0] += f", SI units (1 g = {G0:g} m/s^2)"
        for sec, rows in result["si"].items():
            lines.append(f"\n[{sec}]")
            w = max((len(k) for k in rows), default=1)
            for k, r in rows.items():
                lines.append(f"{k:<{w}} = {json.dumps(r['value'])}  # {r['unit']}  (preset: {r['preset']})")
        return "\n".join(lines)
    spec = result["spec"]
    for k, v in spec.items():
        if not isinstance(v, dict):
            lines.append(f"{k} = {json.dumps(v)}")
    for sec, table in spec.items():
        if isinstance(table, dict):
            lines.append(f"\n[{sec}]")
            lines.extend(f"{k} = {json.dumps(v)}" for k, v in table.items())
    return "\n".join(lines)
