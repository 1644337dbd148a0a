"""The sweep spec: what a stress test varies, as one typed, validated dataclass; where spec files are.

Three modules: :mod:`.spec_types` (the dataclasses :class:`SweepSpec`, :class:`SensorBase`, :class:`Vary`,
the keys' vocabulary and the spec's hash), :mod:`.spec_parse` (:func:`spec_from_mapping`, every check)
and this one (finding and reading spec files), which re-exports the other two: import from here.

A spec comes from a TOML file (:func:`load_spec_file`) or from command-line flags
(:func:`spec_from_mapping` with a dict built by the CLI). Both go through the same
:func:`spec_from_mapping`, which checks every key, type and range once and raises
:class:`~accelcal.core.errors.BadInput` naming the file and key; past it the spec is
trusted. Whether scenario / sensor / trainer names exist is checked by the evaluator
(``check(spec)`` of :mod:`accelcal.evaluate.stress.calib_eval`, or of the one ``evaluator``
names), also before any work starts: the names are the evaluator's (the real one's trainers
are :data:`accelcal.calib.registry.TRAINERS`), not the spec's.

``seeds`` are the repeats of every cell (``repeat = N`` is a synonym of ``seeds = N``); the report
gives each group's mean, standard deviation and 95 % confidence interval over them
(:mod:`accelcal.evaluate.stats`). A spec that names no ``protocols`` runs ``cross-drive``: train on
one drive, test on an independent drive of the same unit and scenario
(:mod:`accelcal.evaluate.stress.calib_eval`).

TOML layout (every key but ``scenarios``, ``sensors``, ``trainers`` optional)::

    name = "noise-density sweep"
    scenarios = ["brake", "slalom"]
    sensors = ["automotive", {preset = "consumer", overrides = {"noise.density_ug" = 200.0}}]
    seeds = 2                      # 0..N-1, or an explicit list [3, 7]; or: repeat = 2
    trainers = ["lm", "linear"]
    protocols = ["cross-drive"]    # the default; "same", "cross-scenario", "cross-unit"
    truth = "kinematic"
    duration = 60.0                # s per drive
    axes = ["x"]
    design = "oat"                 # one-at-a-time around each preset, or "grid" (full factorial)
    drive_offset = 1000            # cross-drive: the test drive's seed is seed + drive_offset

    [[vary]]                       # one swept error term
    key = "noise.density_ug"
    min = 50.0
    max = 500.0
    steps = 4
    spacing = "linear"             # or "log"
    # values = [50.0, 150.0, 500.0]  (instead of min/max/steps)
"""
from __future__ import annotations

import os
import tomllib
from pathlib import Path
from typing import Any, Mapping

from accelcal.core import resources
from accelcal.core.errors import BadInput, did_you_mean, require_file

from accelcal.evaluate.stress.spec_parse import parse_seeds_flag, spec_from_mapping
from accelcal.evaluate.stress.spec_types import (DEFAULT_PROTOCOLS, DESIGNS, EVALUATORS, PROTOCOLS, SPACINGS,
                                                 SensorBase, SweepSpec, Vary, canonical_json, format_value,
                                                 sensor_label)

__all__ = ["DEFAULT_PROTOCOLS", "DESIGNS", "EVALUATORS", "PROTOCOLS", "SPACINGS", "SHIPPED_FOLDER", "SensorBase",
           "SweepSpec", "Vary", "canonical_json", "format_value", "sensor_label", "spec_from_mapping",
           "parse_seeds_flag", "shipped_specs", "resolve_spec", "load_spec_file"]

# -- spec files ---------------------------------------------------------------------
#: the repository folder of the shipped sweep specs (package data ``accelcal.sweeps`` in a wheel)
SHIPPED_FOLDER = "sweeps"


def shipped_specs() -> dict[str, Path]:
    """``{name: path}`` of the sweep specs shipped with accelcal (``sweeps/NAME.toml``), sorted by name;
    the ladders beside them (``kind = "ladder"``) are ``accelcal ladder``'s
    (:func:`accelcal.evaluate.ladder.shipped_ladders`)."""
    return {k: p for k, p in resources.presets("sweep").items() if not resources.is_ladder(p)}



def resolve_spec(name_or_path: str | os.PathLike) -> Path:
    """The spec file ``name_or_path`` means, in a checkout and from a wheel alike.

    An existing path wins. Otherwise a shipped sweep by name (``example``) or by its repository
    path (``sweeps/example.toml`` or ``example.toml``, which a checkout has on disk and an installed
    wheel has as package data). Anything else is :class:`BadInput` with a did-you-mean over the
    shipped names.
    """
    s = str(name_or_path)
    path = Path(s)
    if path.exists():
        return path
    shipped = shipped_specs()
    if s in shipped:
        return shipped[s]
    if path.suffix == ".toml" and path.parent in (Path("."), Path(SHIPPED_FOLDER)) and path.stem in shipped:
        return shipped[path.stem]
    known = ", ".join(shipped) or "none"
    if path.suffix or "/" in s or os.sep in s:
        raise BadInput(f"file does not exist{did_you_mean(path.stem, shipped)} (shipped sweeps: {known})",
                       source=s)
    raise BadInput(f"unknown sweep {s!r}{did_you_mean(s, shipped)} (shipped sweeps: {known}; "
                   "or give a path to a .toml file)", field="SPEC")


def load_spec_file(path: str | os.PathLike, overrides: Mapping[str, Any] | None = None) -> SweepSpec:
    """Read a TOML sweep spec, a path or a shipped sweep's name (:func:`resolve_spec`);
    ``overrides`` (e.g. from CLI flags) replace top-level keys."""
    given_path = Path(path)
    path = resolve_spec(path)
    where = require_file(path, "a TOML sweep spec") if path == given_path else resources.display_path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise BadInput(f"not valid TOML ({exc})", source=where) from None
    given = {k: v for k, v in (overrides or {}).items() if v is not None}
    for a, b in (("seeds", "repeat"), ("repeat", "seeds")):
        if a in given:   # a flag's seeds / repeat replaces the file's either way
            data.pop(b, None)
    data.update(given)
    return spec_from_mapping(data, source=where)
