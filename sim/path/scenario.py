"""Driving scenarios: one TOML file per scenario, and the reference path each one gives.

The shipped scenarios are package data (``scenarios/*.toml``, found like the sensor presets
through :func:`accelcal.core.resources.presets`); ``$ACCELCAL_SCENARIOS`` names another
folder instead. A file is validated into a :class:`~accelcal.sim.path.scenario_spec.ScenarioSpec`
(:mod:`accelcal.sim.path.scenario_spec`, which documents the format). :func:`reference_path` turns
a spec into the ego's path: a canonical manoeuvre (:mod:`accelcal.sim.path.manoeuvres`) or a
highway-env run smoothed to C2 (:mod:`accelcal.sim.path.smoothing`), through the cache when given.
A scenario with a ``[road]`` table (grade, banking, ISO 8608 roughness) carries it in the path's
``meta["surface"]`` (:meth:`accelcal.sim.path.road.RoadSpec.to_dict`; rebuild it with ``RoadSpec.from_dict``);
a flat road adds nothing, so the paths of scenarios without ``[road]`` are what they were.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import tomllib
from pathlib import Path

import numpy as np

from accelcal.core.cache import Cache, code_fingerprint
from accelcal.core.drive import json_default
from accelcal.core.errors import BadInput, did_you_mean
from accelcal.core.resources import data_dir, presets
from accelcal.sim.path import manoeuvres
from accelcal.sim.path.highway_adapter import highway_env_version
from accelcal.sim.path.reference import ReferencePath
from accelcal.sim.path.scenario_spec import ScenarioSpec, parse_scenario
from accelcal.sim.path.smoothing import reference_from_traffic

SCENARIOS_ENV = "ACCELCAL_SCENARIOS"
#: Bump when the meaning of a scenario file or the traffic/smoothing code changes
#: in a way that changes the reference path (invalidates cached entries).
REFERENCE_FORMAT = 1
#: The modules that turn a scenario into a path: an edit of one invalidates cached paths.
PATH_MODULES = tuple(f"accelcal.sim.path.{m}" for m in (
    "scenario", "scenario_spec", "highway_adapter", "ego", "traffic", "smoothing", "manoeuvres", "reference", "road"))


# -- loading --------------------------------------------------------------------
def scenario_dir() -> Path:
    """``$ACCELCAL_SCENARIOS`` if set, else the shipped scenarios (``scenarios/``)."""
    override = os.environ.get(SCENARIOS_ENV)
    return data_dir("scenario") if override is None else Path(override)


def _scenario_files() -> dict[str, Path]:
    """``{name: path}``, sorted by name: the shipped presets, or the override folder's ``*.toml``."""
    if os.environ.get(SCENARIOS_ENV) is None:
        return presets("scenario")
    d = scenario_dir()
    return {p.stem: p for p in sorted(d.glob("*.toml"))} if d.is_dir() else {}


def load_scenario(name_or_path: str | os.PathLike) -> ScenarioSpec:
    """Load a scenario by name (``scenarios/NAME.toml``) or by path to a TOML file."""
    s = str(name_or_path)
    files = _scenario_files()
    if s in files:
        path = files[s]
    elif s.endswith(".toml") or os.sep in s or "/" in s:
        path = Path(s)
        if not path.is_file():
            raise BadInput("scenario file does not exist", source=s)
    elif s in manoeuvres.KINDS:
        raise BadInput(f"{s!r} is a built-in manoeuvre with no scenario file (accelcal.sim.pipeline.resolve_reference "
                       f"builds it from its defaults; scenarios/{s}.toml would set its parameters)", field="--scenario")
    else:
        raise BadInput(f"unknown scenario {s!r}{did_you_mean(s, [*files, *manoeuvres.KINDS])} (known: "
                       f"{', '.join(files) or 'none'}; manoeuvres: {', '.join(manoeuvres.KINDS)}; or give a .toml path)",
                       field="--scenario")
    raw = path.read_bytes()
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise BadInput(f"not valid TOML ({exc})", source=str(path)) from None
    return parse_scenario(data, name=path.stem, source=str(path), fingerprint=hashlib.sha256(raw).hexdigest())


def check_scenario(name_or_path: str | os.PathLike) -> ScenarioSpec | None:
    """What ``accelcal drive --scenario`` accepts, checked before the simulator's imports: a scenario file
    (by name or path: its spec) or a built-in manoeuvre that no file names (None: the pipeline builds it
    from its defaults, :func:`accelcal.sim.pipeline.resolve_reference`). Anything else raises BadInput."""
    s = str(name_or_path)
    if s in manoeuvres.KINDS and s not in _scenario_files():
        return None
    return load_scenario(s)


def list_scenarios() -> list[ScenarioSpec]:
    """Every scenario in the scenario folder, sorted by name (a bad file raises BadInput)."""
    return [load_scenario(p) for p in _scenario_files().values()]


# -- reference paths ------------------------------------------------------------
def fingerprint(spec: ScenarioSpec) -> str:
    """The scenario's identity: a hash of its whole spec (the reference path's cache key)."""
    return _fingerprint(spec)


def _fingerprint(spec: ScenarioSpec) -> str:
    if spec.fingerprint:
        return spec.fingerprint
    blob = json.dumps(spec.to_dict(), sort_keys=True, default=list).encode()
    return hashlib.sha256(blob).hexdigest()


def reference_path(name_or_spec: str | ScenarioSpec, *, seed: int | None = None, duration: float | None = None,
                   cache: Cache | None = None) -> ReferencePath:
    """The ego reference path of a scenario (highway-env run + C2 smoothing, or a manoeuvre).

    Deterministic: same scenario file, seed and duration give a bit-identical path.
    With ``cache``, the path is stored content-addressed (scenario file bytes, seed,
    duration, highway-env version, the source of :data:`PATH_MODULES`, software version)
    and reused.
    """
    spec = name_or_spec if isinstance(name_or_spec, ScenarioSpec) else load_scenario(name_or_spec)
    seed = spec.seed if seed is None else seed
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise BadInput(f"must be a non-negative integer, got {seed!r}", field="seed")
    seed = int(seed)
    if duration is None:
        duration = spec.duration
    if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not math.isfinite(duration) \
            or duration <= 0:
        raise BadInput(f"must be > 0 seconds, got {duration!r}", field="duration")
    duration = float(duration)
    if spec.env_id is not None and duration * spec.rate_hz < 3:
        raise BadInput(f"{duration!r} s gives fewer than 4 samples at {spec.rate_hz} Hz", field="duration")

    def build() -> tuple[dict[str, np.ndarray], dict]:
        ref = _build(spec, seed, duration)
        arrays = {k: np.ascontiguousarray(getattr(ref, k), dtype=np.float64)
                  for k in ("t", "x", "y", "heading", "speed")}
        # JSON round trip now, so a fresh build and a cache hit give identical meta.
        meta = json.loads(json.dumps(ref.meta, sort_keys=True, allow_nan=False, default=json_default))
        return arrays, meta

    if cache is None:
        arrays, meta = build()
    else:
        arrays, meta = cache.get_or_build("reference", _reference_key(spec, seed, duration), build)
    ref = ReferencePath(arrays["t"], arrays["x"], arrays["y"], arrays["heading"], arrays["speed"], meta)
    return ref.validate(f"scenario {spec.name!r}")


def _reference_key(spec: ScenarioSpec, seed: int, duration: float) -> dict:
    return {"what": "reference_path", "format": REFERENCE_FORMAT, "scenario": spec.name,
            "fingerprint": _fingerprint(spec), "seed": seed, "duration": duration,
            "highway_env": highway_env_version() if spec.env_id else None, "code": _code_fingerprint()}


def reference_is_cheap(name: str, *, seed: int, duration: float | None, cache: Cache) -> bool:
    """Whether :func:`reference_path` of a scenario file returns without simulating traffic: its path does
    not come from highway-env, or ``cache`` holds it (for a scheduler: the drives worth a worker)."""
    spec = load_scenario(name)
    if spec.env_id is None:
        return True
    return cache.has("reference", _reference_key(spec, int(seed), float(spec.duration if duration is None else duration)))


def _code_fingerprint() -> str:
    """The modules that turn a scenario into a path (see :func:`accelcal.core.cache.code_fingerprint`)."""
    return code_fingerprint(*PATH_MODULES)


def _build(spec: ScenarioSpec, seed: int, duration: float) -> ReferencePath:
    ref = _build_path(spec, seed, duration)
    if not spec.road.is_flat:
        # the truth stage reads the road from here (RoadSpec.from_dict(ref.meta["surface"]))
        ref = ReferencePath(ref.t, ref.x, ref.y, ref.heading, ref.speed,
                            {**dict(ref.meta), "surface": spec.road.to_dict()})
    if spec.temperature:
        # the pipeline's temperature profile when the caller gives none (generate_drive)
        ref = ReferencePath(ref.t, ref.x, ref.y, ref.heading, ref.speed,
                            {**dict(ref.meta), "temperature": dict(spec.temperature)})
    return ref


def _build_path(spec: ScenarioSpec, seed: int, duration: float) -> ReferencePath:
    base = {"scenario": spec.name, "env_id": spec.env_id, "seed": seed, "duration": duration,
            "scenario_fingerprint": _fingerprint(spec)}
    if spec.manoeuvre is not None:
        try:
            ref = manoeuvres.build(spec.manoeuvre, duration, dict(spec.params), seed)
        except BadInput as exc:  # name the scenario file too ([params] live there)
            raise BadInput(str(exc), source=spec.path or f"scenario {spec.name!r}") from None
        meta = {**base, "manoeuvre": spec.manoeuvre, **dict(ref.meta)}
        meta.update(scenario=spec.name, env_id=None)
        return ReferencePath(ref.t, ref.x, ref.y, ref.heading, ref.speed, meta)
    return reference_from_traffic(spec, seed, duration, base_meta={**base, "driver": spec.ego.style})
