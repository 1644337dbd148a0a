"""The sweep spec's types: :class:`SweepSpec` and its parts, the vocabulary of its keys, and its identity.

A spec is built and validated once (:func:`accelcal.evaluate.stress.spec_parse.spec_from_mapping`, from a
TOML file through :func:`accelcal.evaluate.stress.spec.load_spec_file`); past that it is trusted. Its
:attr:`SweepSpec.hash` (the canonical JSON of everything that changes a cell's numbers) keys a sweep's
folder. Import these from :mod:`accelcal.evaluate.stress.spec`, which re-exports them.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from typing import Any, Mapping

PROTOCOLS = ("cross-drive", "same", "cross-scenario", "cross-unit")
#: Protocol of a spec that names none: a calibration is judged on a drive it has not seen.
DEFAULT_PROTOCOLS = ("cross-drive",)
DESIGNS = ("oat", "grid")
SPACINGS = ("linear", "log")
#: Built-in evaluators; any other value must be an importable module path.
EVALUATORS = {"calib": "accelcal.evaluate.stress.calib_eval", "synthetic": "accelcal.evaluate.stress.synthetic"}

#: Fields that do not change any cell's numbers (excluded from the spec hash).
_NOT_HASHED = ("name",)


@dataclass(frozen=True)
class SensorBase:
    """A sensor preset plus fixed overrides of individual error terms (dotted TOML keys)."""

    preset: str
    overrides: tuple[tuple[str, Any], ...] = ()
    label: str = ""

    @property
    def name(self) -> str:
        return self.label or sensor_label(self.preset, dict(self.overrides))


@dataclass(frozen=True)
class Vary:
    """One swept error term: a dotted sensor key and the values it takes."""

    key: str
    values: tuple[float, ...]
    spacing: str = "linear"


@dataclass(frozen=True)
class SweepSpec:
    scenarios: tuple[str, ...]
    sensors: tuple[SensorBase, ...]
    seeds: tuple[int, ...]
    trainers: tuple[str, ...]
    protocols: tuple[str, ...] = DEFAULT_PROTOCOLS
    truth: str = "kinematic"
    duration: float | None = 60.0
    axes: tuple[str, ...] = ("x",)
    features: str = "paper"
    reference: str = "truth"
    train_fraction: float = 0.85
    #: cross-unit: the test unit is drawn with unit_seed = seed + unit_offset
    unit_offset: int = 1000
    #: cross-drive: the test drive is driven with seed + drive_offset by the same unit (unit_seed = seed)
    drive_offset: int = 1000
    #: cross-scenario: train on these; empty -> leave-one-out over ``scenarios``
    train_scenarios: tuple[str, ...] = ()
    design: str = "oat"
    vary: tuple[Vary, ...] = ()
    evaluator: str = "calib"
    evaluator_options: tuple[tuple[str, Any], ...] = ()
    #: the online protocol of every cell (accelcal.calib.online): "none" (the static map), "standstill"
    #: or "kalman", with the preset's datasheet turn-on repeatability as the estimator's prior
    online: str = "none"
    name: str = ""
    source: str = "spec"

    # -- identity -------------------------------------------------------------
    def to_dict(self) -> dict:
        """Plain JSON-able form; ``spec_from_mapping(spec.to_dict())`` gives the same spec back."""
        d = asdict(self)
        d.pop("source")
        d["sensors"] = [{"preset": s.preset, "overrides": dict(s.overrides), "label": s.label}
                        for s in self.sensors]
        d["vary"] = [{"key": v.key, "values": list(v.values), "spacing": v.spacing} for v in self.vary]
        d["evaluator_options"] = dict(self.evaluator_options)
        for k in ("scenarios", "seeds", "trainers", "protocols", "axes", "train_scenarios"):
            d[k] = list(d[k])
        return d

    @property
    def hash(self) -> str:
        """sha256 of the canonical JSON of everything that changes a cell's numbers."""
        d = self.to_dict()
        for k in _NOT_HASHED:
            d.pop(k, None)
        if d.get("online") == "none":
            d.pop("online")   # the offline protocol hashes as specs written before the key existed
        return hashlib.sha256(canonical_json(d).encode()).hexdigest()

    def settings(self) -> dict:
        """Per-cell settings every evaluation sees (the non-grid part of the spec)."""
        return {"truth": self.truth, "duration": self.duration, "axes": list(self.axes),
                "features": self.features, "reference": self.reference,
                "train_fraction": self.train_fraction, "unit_offset": self.unit_offset,
                "drive_offset": self.drive_offset, "train_scenarios": list(self.train_scenarios),
                "online": self.online}

    @property
    def options(self) -> dict:
        return dict(self.evaluator_options)


def canonical_json(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def format_value(v) -> str:
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(format_value(x) for x in v) + "]"
    return str(v)


def sensor_label(preset: str, overrides: Mapping[str, Any]) -> str:
    """``automotive`` or ``automotive[noise.density_ug=300]`` (keys sorted)."""
    if not overrides:
        return preset
    inner = ",".join(f"{k}={format_value(overrides[k])}" for k in sorted(overrides))
    return f"{preset}[{inner}]"
