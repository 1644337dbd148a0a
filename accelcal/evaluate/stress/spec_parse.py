"""A plain mapping (parsed TOML or the CLI's flags) into a validated :class:`SweepSpec`.

:func:`spec_from_mapping` checks every key, type and range once and raises
:class:`~accelcal.core.errors.BadInput` naming the file and key (the layout:
:mod:`accelcal.evaluate.stress.spec`); whether scenario / sensor / trainer names exist is the
evaluator's check (``check(spec)``). Import these from :mod:`accelcal.evaluate.stress.spec`, which
re-exports them.
"""
from __future__ import annotations

import math
from typing import Any, Mapping

from accelcal.core.errors import BadInput, did_you_mean
from accelcal.core.vocab import AXES, TRUTH_MODES

from accelcal.calib.online import METHODS as ONLINE_METHODS
from accelcal.evaluate.stress.spec_types import (DEFAULT_PROTOCOLS, DESIGNS, EVALUATORS, PROTOCOLS, SPACINGS,
                                                 SensorBase, SweepSpec, Vary, canonical_json)

_TOP_KEYS = {"name", "scenarios", "sensors", "seeds", "repeat", "trainers", "protocols", "truth", "duration",
             "axes", "features", "reference", "train_fraction", "unit_offset", "drive_offset", "train_scenarios",
             "design", "vary", "evaluator", "evaluator_options", "online"}
_VARY_KEYS = {"key", "min", "max", "steps", "spacing", "values"}
_SENSOR_KEYS = {"preset", "overrides", "label"}


def spec_from_mapping(data: Mapping[str, Any], *, source: str = "spec") -> SweepSpec:
    """Validate a plain mapping (parsed TOML or flags) into a :class:`SweepSpec`."""
    where = source

    def bad(key: str, msg: str):
        return BadInput(msg, source=where, field=key)

    if not isinstance(data, Mapping):
        raise BadInput("sweep spec must be a table", source=where)
    _reject_unknown(data, _TOP_KEYS, "", bad)

    def str_list(key: str, required: bool = True, default=()) -> tuple[str, ...]:
        if key not in data:
            if required:
                raise bad(key, "is required")
            return tuple(default)
        v = data[key]
        if isinstance(v, str):
            v = [s.strip() for s in v.split(",") if s.strip()]
        if not isinstance(v, list) or not all(isinstance(s, str) and s for s in v):
            raise bad(key, f"must be a list of non-empty strings, got {v!r}")
        if required and not v:
            raise bad(key, "is empty: the grid would have no cells")
        dup = _first_duplicate(v)
        if dup is not None:
            raise bad(key, f"lists {dup!r} twice")
        return tuple(v)

    scenarios = str_list("scenarios")
    trainers = str_list("trainers")
    protocols = str_list("protocols", required=False, default=DEFAULT_PROTOCOLS) or DEFAULT_PROTOCOLS
    for p in protocols:
        if p not in PROTOCOLS:
            raise bad("protocols", f"unknown protocol {p!r} (known: {', '.join(PROTOCOLS)})")
    axes = str_list("axes", required=False, default=("x",)) or ("x",)
    for a in axes:
        if a not in AXES:
            raise bad("axes", f"unknown axis {a!r} (known: {', '.join(AXES)})")
    train_scenarios = str_list("train_scenarios", required=False)

    sensors = _parse_sensors(data.get("sensors"), bad)
    seeds = _parse_seeds(_seeds_or_repeat(data, bad), bad)

    truth = data.get("truth", "kinematic")
    if truth not in TRUTH_MODES:
        raise bad("truth", f"unknown truth mode {truth!r} (known: {', '.join(TRUTH_MODES)})")
    duration = data.get("duration", 60.0)
    if duration is not None:
        if isinstance(duration, bool) or not isinstance(duration, (int, float)) \
                or not math.isfinite(duration) or duration <= 0:
            raise bad("duration", f"must be a positive number of seconds, got {duration!r}")
        duration = float(duration)
    features = data.get("features", "paper")
    reference = data.get("reference", "truth")
    for key, val in (("features", features), ("reference", reference)):
        if not isinstance(val, str) or not val:
            raise bad(key, f"must be a non-empty string, got {val!r}")
    tf = data.get("train_fraction", 0.85)
    if isinstance(tf, bool) or not isinstance(tf, (int, float)) or not 0.0 < tf < 1.0:
        raise bad("train_fraction", f"must be a number strictly between 0 and 1, got {tf!r}")
    uo = data.get("unit_offset", 1000)
    if isinstance(uo, bool) or not isinstance(uo, int) or uo < 1:
        raise bad("unit_offset", f"must be a positive integer (test unit_seed = seed + offset), got {uo!r}")
    do = data.get("drive_offset", 1000)
    if isinstance(do, bool) or not isinstance(do, int) or do < 1:
        raise bad("drive_offset", f"must be a positive integer (test drive seed = seed + offset), got {do!r}")
    if "cross-drive" in protocols and set(seeds) & {s + do for s in seeds}:
        # a repeat's test drive would be another repeat's training drive: the repeats would share noise
        raise bad("drive_offset", f"{do} maps seed {min(s for s in seeds if s + do in seeds)} onto another "
                                  f"seed of the sweep; use an offset above {max(seeds) - min(seeds)}")
    design = data.get("design", "oat")
    if design not in DESIGNS:
        raise bad("design", f"unknown design {design!r} (known: {', '.join(DESIGNS)})")
    vary = _parse_vary(data.get("vary", []), bad)

    evaluator = data.get("evaluator", "calib")
    if not isinstance(evaluator, str) or not evaluator:
        raise bad("evaluator", f"must be a name ({', '.join(EVALUATORS)}) or a module path, got {evaluator!r}")
    opts = data.get("evaluator_options", {})
    if not isinstance(opts, Mapping):
        raise bad("evaluator_options", f"must be a table, got {opts!r}")
    try:
        canonical_json(dict(opts))
    except (TypeError, ValueError):
        raise bad("evaluator_options", "must hold only JSON-representable values") from None
    name = data.get("name", "")
    if not isinstance(name, str):
        raise bad("name", f"must be a string, got {name!r}")
    online = data.get("online", "none")
    if online not in ONLINE_METHODS:
        raise bad("online", f"unknown online estimator {online!r}{did_you_mean(str(online), ONLINE_METHODS)} "
                            f"(known: {', '.join(ONLINE_METHODS)})")

    if "cross-scenario" in protocols:
        for s in train_scenarios:
            if s not in scenarios:
                raise bad("train_scenarios", f"{s!r} is not one of the sweep's scenarios {list(scenarios)}")
        tested = [s for s in scenarios if s not in train_scenarios]
        if train_scenarios and not tested:
            raise bad("train_scenarios", "holds every scenario: no scenario is left to test on")
        if not train_scenarios and len(scenarios) < 2:
            raise bad("protocols", "cross-scenario needs at least 2 scenarios (train on the others, test on one)")
    elif train_scenarios:
        raise bad("train_scenarios", "is only used by the cross-scenario protocol")

    return SweepSpec(scenarios=scenarios, sensors=sensors, seeds=seeds, trainers=trainers,
                     protocols=protocols, truth=truth, duration=duration, axes=axes, features=features,
                     reference=reference, train_fraction=float(tf), unit_offset=uo, drive_offset=do,
                     train_scenarios=train_scenarios, design=design, vary=vary, evaluator=evaluator,
                     evaluator_options=tuple(sorted(dict(opts).items())), online=online, name=name, source=where)


def _reject_unknown(table: Mapping, known: set, prefix: str, bad) -> None:
    """The first key of ``table`` not in ``known`` is an error naming it (``prefix.key``)."""
    unknown = sorted(set(table) - known)
    if unknown:
        name = f"{prefix}.{unknown[0]}" if prefix else unknown[0]
        raise bad(name, f"unknown key (known: {', '.join(sorted(known))})")


def _first_duplicate(items):
    seen = set()
    for x in items:
        key = canonical_json(x) if not isinstance(x, (str, int)) else x
        if key in seen:
            return x
        seen.add(key)
    return None


def _parse_sensors(v, bad) -> tuple[SensorBase, ...]:
    if v is None:
        raise bad("sensors", "is required")
    if isinstance(v, str):
        v = [s.strip() for s in v.split(",") if s.strip()]
    if not isinstance(v, list):
        raise bad("sensors", f"must be a list of preset names or tables, got {v!r}")
    if not v:
        raise bad("sensors", "is empty: the grid would have no cells")
    out = []
    for i, item in enumerate(v):
        key = f"sensors[{i}]"
        if isinstance(item, str) and item:
            out.append(SensorBase(item))
            continue
        if not isinstance(item, Mapping):
            raise bad(key, f"must be a preset name or a table {{preset, overrides, label}}, got {item!r}")
        _reject_unknown(item, _SENSOR_KEYS, key, bad)
        preset = item.get("preset")
        if not isinstance(preset, str) or not preset:
            raise bad(f"{key}.preset", f"must be a preset name, got {preset!r}")
        ov = item.get("overrides", {})
        if not isinstance(ov, Mapping):
            raise bad(f"{key}.overrides", f"must be a table of dotted sensor keys, got {ov!r}")
        ov = _flatten(ov)
        for k, val in ov.items():
            if not _plain(val):
                raise bad(f"{key}.overrides.{k}", f"must be a number, boolean, string or list of numbers, "
                                                   f"got {val!r}")
        label = item.get("label", "")
        if not isinstance(label, str):
            raise bad(f"{key}.label", f"must be a string, got {label!r}")
        out.append(SensorBase(preset, tuple(sorted(ov.items())), label))
    names = [s.name for s in out]
    dup = _first_duplicate(names)
    if dup is not None:
        raise bad("sensors", f"lists sensor {dup!r} twice")
    return tuple(out)


def _plain(v) -> bool:
    if isinstance(v, (bool, str)):
        return True
    if isinstance(v, (int, float)):
        return math.isfinite(v)
    return isinstance(v, list) and all(_plain(x) and not isinstance(x, str) for x in v)


def _flatten(d: Mapping, prefix: str = "") -> dict:
    """``{"noise": {"density_ug": 3}}`` and ``{"noise.density_ug": 3}`` -> the dotted form."""
    out = {}
    for k, v in d.items():
        full = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, full + "."))
        else:
            out[full] = v
    return out


def _seeds_or_repeat(data: Mapping, bad):
    """``repeat = N`` reads as ``seeds = N`` (N repeats: seeds 0..N-1); giving both is ambiguous."""
    if "repeat" not in data:
        return data.get("seeds")
    if "seeds" in data:
        raise bad("repeat", "give either 'seeds' or 'repeat' (a synonym of seeds = N), not both")
    n = data["repeat"]
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise bad("repeat", f"must be an integer >= 1 (the number of repeats, seeds 0..N-1), got {n!r}")
    return n


def _parse_seeds(v, bad) -> tuple[int, ...]:
    if v is None:
        raise bad("seeds", "is required (a count N for seeds 0..N-1, or a list of seeds)")
    if isinstance(v, str):
        v = parse_seeds_flag(v, bad)
    if isinstance(v, bool):
        raise bad("seeds", f"must be a count or a list of integers, got {v!r}")
    if isinstance(v, int):
        if v < 1:
            raise bad("seeds", f"count must be >= 1, got {v}: the grid would have no cells")
        return tuple(range(v))
    if not isinstance(v, list) or not v:
        raise bad("seeds", f"must be a count >= 1 or a non-empty list of integers, got {v!r}")
    for s in v:
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            raise bad("seeds", f"seeds must be non-negative integers, got {s!r}")
    dup = _first_duplicate(v)
    if dup is not None:
        raise bad("seeds", f"lists seed {dup} twice")
    return tuple(v)


def parse_seeds_flag(text: str, bad=None):
    """``"4"`` -> 4 (seeds 0..3), ``"2:5"`` -> [2, 3, 4], ``"3,7"`` -> [3, 7]."""
    bad = bad or (lambda key, msg: BadInput(msg, field="--seeds"))
    t = text.strip()
    try:
        if "," in t:
            return [int(s) for s in t.split(",") if s.strip()]
        if ":" in t:
            a, b = (int(s) for s in t.split(":", 1))
        else:
            return int(t)
    except ValueError:
        raise bad("seeds", f"{text!r} is not a count N, a range A:B or a list a,b,c of integers") from None
    # outside the try: BadInput is a ValueError, and its own message must not be swallowed by the one above
    if a > b:
        raise bad("seeds", f"range {t!r} has start > stop")
    return list(range(a, b))


def _num(x) -> bool:
    return not isinstance(x, bool) and isinstance(x, (int, float)) and math.isfinite(x)


def _parse_vary(v, bad) -> tuple[Vary, ...]:
    if isinstance(v, Mapping):
        v = [v]
    if not isinstance(v, list):
        raise bad("vary", f"must be an array of tables [[vary]], got {v!r}")
    out = []
    for i, item in enumerate(v):
        key = f"vary[{i}]"
        if not isinstance(item, Mapping):
            raise bad(key, f"must be a table {{key, min, max, steps}} or {{key, values}}, got {item!r}")
        _reject_unknown(item, _VARY_KEYS, key, bad)
        k = item.get("key")
        if not isinstance(k, str) or not k:
            raise bad(f"{key}.key", f"must be a dotted sensor key such as 'noise.density_ug', got {k!r}")
        spacing = item.get("spacing", "linear")
        if spacing not in SPACINGS:
            raise bad(f"{key}.spacing", f"unknown spacing {spacing!r} (known: {', '.join(SPACINGS)})")
        if "values" in item:
            if any(x in item for x in ("min", "max", "steps")):
                raise bad(key, "give either 'values' or 'min'/'max'/'steps', not both")
            vals = item["values"]
            if not isinstance(vals, list) or not vals or not all(_num(x) for x in vals):
                raise bad(f"{key}.values", f"must be a non-empty list of finite numbers, got {vals!r}")
            values = tuple(float(x) for x in vals)
            if len(set(values)) != len(values):
                raise bad(f"{key}.values", f"lists a value twice: {vals!r}")
        else:
            lo, hi, steps = item.get("min"), item.get("max"), item.get("steps", 2)
            for name, x in (("min", lo), ("max", hi)):
                if not _num(x):
                    raise bad(f"{key}.{name}", f"must be a finite number, got {x!r}")
            if lo > hi:
                raise bad(f"{key}.min", f"min {lo!r} > max {hi!r}")
            if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
                raise bad(f"{key}.steps", f"must be an integer >= 1, got {steps!r}")
            if steps == 1 and lo != hi:
                raise bad(f"{key}.steps", f"is 1 but min {lo!r} != max {hi!r}; use steps >= 2")
            if lo == hi and steps > 1:
                raise bad(f"{key}.steps", f"is {steps} but min == max == {lo!r}; use steps = 1")
            if spacing == "log" and lo <= 0:
                raise bad(f"{key}.min", f"log spacing needs min > 0, got {lo!r}")
            values = _spaced(float(lo), float(hi), steps, spacing)
        out.append(Vary(k, values, spacing))
    dup = _first_duplicate([x.key for x in out])
    if dup is not None:
        raise bad("vary", f"sweeps {dup!r} twice")
    return tuple(out)


def _spaced(lo: float, hi: float, n: int, spacing: str) -> tuple[float, ...]:
    """Evenly spaced (or log-spaced) values, endpoints exact; plain floats so JSON/hash are stable."""
    if n == 1:
        return (lo,)
    if spacing == "log":
        a, b = math.log(lo), math.log(hi)
        vals = [math.exp(a + (b - a) * i / (n - 1)) for i in range(n)]
    else:
        vals = [lo + (hi - lo) * i / (n - 1) for i in range(n)]
    vals[0], vals[-1] = lo, hi
    return tuple(round(x, 12) for x in vals)
