"""The drive record: what a drive's metadata says, typed and checked once (issue 35).

A drive file's metadata is one JSON object (:mod:`accelcal.core.drive`; README, "The drive file").
:func:`build` reads it into frozen dataclasses the rest of the code asks instead of walking the
dict (``drive.record.seeds.unit_seed``, not ``meta.get("seeds", {}).get("unit_seed")``):

* :class:`Provenance`: simulated (``source = "sim"``) or imported (``"recording"``, with the file
  it came from and its column mapping), the scenario, the software version;
* :class:`SensorInfo`: the part's name and its spec (the TOML-shaped datasheet a user has);
* :class:`Seeds`: unit seed, scenario key, seed and power-up (None for a recording);
* :class:`Reference`: each reference channel (a target a calibration may train on) with the band
  it is good for: ``a_enc`` from the wheel encoder; later ``f_ref`` from a fused pose (a drive
  may list its own under the metadata key ``references``);
* ``odr_hz``, the attitude summary, the vehicle's gravity, the encoder's settings;
* :class:`Truth`, for simulated drives only: the truth columns the simulator writes
  (:data:`TRUTH_COLUMNS`) and the unit's realized parameters with the other metadata that the
  simulator drew or measured from the truth (:data:`TRUTH_META`). Only the evaluation layer
  (``accelcal.evaluate``, the oracle) reads it; the calibrator gets :func:`calib_view`, a drive
  without it.

Two metadata layouts are read: the current one (``seeds`` holds the seed tree) and the one of
drives written before the seed tree (main 156913f^: a top-level ``unit_seed``, no power-up),
:func:`_seeds`. A key of the wrong type raises :class:`BadInput` naming the file and the key
(exit 2), so code past the load trusts the record.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any, Mapping

from accelcal.core.errors import BadInput
from accelcal.core.vocab import AXES

#: Truth columns of a simulated drive (:func:`accelcal.sim.pipeline.generate_drive` and the
#: ``COLUMNS`` of :mod:`accelcal.core.drive`): the motion itself, the die temperature and what the
#: car's own sensors do not give (pose, true speed, steering, slip, grade).
TRUTH_PREFIXES = ("f_true", "f_band", "a_kin", "a_band", "w_true")
TRUTH_COLUMNS: tuple[str, ...] = (
    *(f"{p}_{a}" for p in TRUTH_PREFIXES for a in AXES),
    "temp_true", "x", "y", "z", "qw", "qx", "qy", "qz", "v", "steer", "slip", "grade",
)
#: Metadata the simulator drew (the unit's realized parameters, the day's temperature profile and
#: rolling radius) or measured against the truth (the encoder's and the tracking's errors, the
#: vibration's rectified power, a synthetic drive's known corruption), and the scene it drove (the
#: scenario's events, traffic, road geometry and surface), as key paths. The spec
#: (``sensor.spec``, the datasheet), the encoder's assumed radius (``encoder.radius``) and the
#: car's geometry (``vehicle``) are what a user knows and stay outside. ``vehicle.params.wheel_radius``
#: is the tyre's true rolling radius (``encoder.true_radius``).
TRUTH_META: tuple[tuple[str, ...], ...] = (
    ("sensor", "realized"), ("sensor", "gyro", "realized"), ("sensor", "temp_sensor", "realized"),
    ("temperature", "start_c"), ("temperature", "end_c"), ("temperature", "tau_s"),
    ("temperature", "reading", "offset_c"),
    ("encoder", "true_radius"), ("encoder", "radius_error"), ("encoder", "rmse_vs_a_kin_x"),
    ("encoder", "rmse_vs_a_kin_x_interior"), ("encoder", "rmse_vs_a_kin_x_ends"),
    ("vehicle", "params", "wheel_radius"), ("tracking",), ("rectification",), ("synthetic",),
    ("events",), ("traffic",), ("road",), ("surface",),
)
#: what a metadata object is here (plain JSON dicts, or frozen ones); ``typing.Mapping``'s isinstance is slow
_MAPS = (dict, MappingProxyType)
#: the -3 dB frequency of the encoder's Savitzky-Golay second derivative (polyorder 2) times its
#: window: 1.35 Hz at 0.5 s (``scipy.signal.savgol_coeffs(51, 2, deriv=2)`` at 100 Hz against the
#: ideal -(2 pi f)^2, measured for this module); the reference is good from 0 Hz to there
SAVGOL_BAND_X_WINDOW = 0.675
PROVENANCES = {"sim": "simulated", "recording": "imported"}
#: the in-memory mark of a :func:`calib_view` (never written: the calibrator saves no drive); a drive
#: derived from a view (``Drive(cols, dict(view.meta))``, e.g. the levelled encoder) keeps it, and
#: with it a record without truth
VIEW_KEY = "calib_view"


def freeze(obj):
    """JSON-shaped data made read-only: dicts -> MappingProxyType, lists -> tuples."""
    t = type(obj)
    if t is dict or t is MappingProxyType:
        return MappingProxyType({k: freeze(v) for k, v in obj.items()})
    if t is list or t is tuple:
        return tuple(map(freeze, obj))
    return obj


def thaw(obj):
    """Inverse of :func:`freeze`: plain dicts and lists (a copy), e.g. for ``SensorUnit.from_dict``."""
    t = type(obj)
    if t is dict or t is MappingProxyType:
        return {k: thaw(v) for k, v in obj.items()}
    if t is list or t is tuple:
        return list(map(thaw, obj))
    return obj


@dataclass(frozen=True)
class Provenance:
    source: str                          # meta "source": "sim" | "recording"
    scenario: str | None = None
    drive_key: str | None = None         # the scenario's name in the seed tree
    truth_mode: str | None = None
    software_version: str | None = None
    imported_from: str | None = None     # a recording's own file
    mapping: Mapping[str, str] | None = None   # drive column -> the file's column
    resampled: Mapping[str, Any] | None = None  # an import's resampling report (``accelcal import --resample``)
    layout: str = "current"              # "current" | "pre-seeds" (:func:`_seeds`)

    @property
    def kind(self) -> str:
        """``simulated`` or ``imported``."""
        return PROVENANCES[self.source]

    @property
    def simulated(self) -> bool:
        return self.source == "sim"


@dataclass(frozen=True)
class SensorInfo:
    """The part as its datasheet gives it: ``sensor.name`` (else ``sensor.spec.name``) and the spec."""

    name: str | None
    spec: Mapping[str, Any] | None = None
    spec_source: str | None = None

    def section(self, name: str) -> Mapping[str, Any] | None:
        """A table of the spec (``output``, ``bias``, ...), None when the spec has none."""
        s = None if self.spec is None else self.spec.get(name)
        return s if isinstance(s, _MAPS) else None


@dataclass(frozen=True)
class Seeds:
    """The seed tree's record (``accelcal.sim.seeds.record``); every field None for a recording."""

    unit_seed: int | None = None
    scenario: str | None = None
    scenario_key: int | None = None
    seed: int | None = None
    power_up: int | None = None


@dataclass(frozen=True)
class Reference:
    """A reference channel: ``columns`` a calibration may train on, what made them, the band they hold."""

    name: str                            # "encoder", "pose", ...
    columns: tuple[str, ...]             # e.g. ("a_enc",) or ("f_ref_x", "f_ref_y", "f_ref_z")
    band_hz: tuple[float, float] | None  # where the reference follows the quantity; None: not known
    settings: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))


@dataclass(frozen=True)
class RecordingInfo:
    """A real drive's own facts (``accelcal import --format comma2k19|streams``): the log's format and
    segment, the log clock's time of row 0, the CAN latency estimated and the one applied (s; 0 unless
    asked), the GNSS receiver its ``gnss_*`` columns come from."""

    format: str | None = None
    segment: str | None = None
    t0_boot_s: float | None = None
    can_latency_s: float | None = None
    can_latency_applied: float = 0.0
    gnss_receiver: str | None = None


@dataclass(frozen=True)
class Truth:
    """What only the oracle may read: the truth columns the drive has and the simulator's draws."""

    columns: tuple[str, ...]
    sensor: Mapping[str, Any] | None     # meta "sensor" whole (spec and realized): the unit
    meta: Mapping[str, Any]              # every TRUTH_META path present -> its value

    @property
    def realized(self) -> Mapping[str, Any] | None:
        r = None if self.sensor is None else self.sensor.get("realized")
        return r if isinstance(r, _MAPS) else None

    def turn_on(self) -> tuple[float, float, float] | None:
        """The unit's drawn turn-on bias of this power-up (m/s^2, raw axes), None where not recorded."""
        r = None if self.realized is None else self.realized.get("turn_on")
        if not isinstance(r, tuple) or len(r) != 3:
            return None
        return tuple(float(v) for v in r)

    def unit_dict(self) -> dict | None:
        """The unit as ``SensorUnit.from_dict`` reads it (a plain copy)."""
        return None if self.sensor is None else thaw(self.sensor)


@dataclass(frozen=True)
class DriveRecord:
    provenance: Provenance
    sensor: SensorInfo | None = None
    seeds: Seeds = Seeds()
    references: tuple[Reference, ...] = ()
    odr_hz: float | None = None
    attitude: Mapping[str, Any] | None = None   # accelcal.sim.vehicle.attitude.attitude_summary
    gravity: float | None = None                 # the simulated world's g (meta vehicle.gravity)
    vehicle: Mapping[str, Any] | None = None     # the car's geometry (lever arm, track, ...)
    encoder: Mapping[str, Any] | None = None     # the encoder's settings, without TRUTH_META
    events: tuple = ()                           # the scenario's events (simulated; TRUTH_META: not in a view)
    surface_stats: Mapping[str, Any] | None = None   # the road's roughness (likewise)
    truth: Truth | None = None
    recording: RecordingInfo | None = None       # a real drive's log facts (None for a table import or sim)

    def reference(self, name: str) -> Reference | None:
        """The reference called ``name`` ("encoder", "pose"), or the one whose columns are ``name_x/y/z``
        ("f_ref")."""
        return next((r for r in self.references if r.name == name
                     or (r.columns and r.columns[0].rsplit("_", 1)[0] == name)), None)

    @property
    def unit(self) -> tuple[str, int] | None:
        """(sensor name, unit seed): which unit recorded the drive; None for a recording that does not say."""
        if self.sensor is None or self.sensor.name is None or self.seeds.unit_seed is None:
            return None
        return str(self.sensor.name), int(self.seeds.unit_seed)

    @property
    def power_up(self) -> tuple | None:
        """(sensor name, unit seed, power-up): the power cycle; None without both seeds."""
        s = self.seeds
        if s.unit_seed is None or s.power_up is None:
            return None
        return (None if self.sensor is None else self.sensor.name, s.unit_seed, s.power_up)


# -- reading the metadata ----------------------------------------------------

def _get(meta: Mapping, path: tuple[str, ...]):
    cur = meta
    for k in path:
        if not isinstance(cur, _MAPS) or k not in cur:
            return None
        cur = cur[k]
    return cur


def _bad(where: str, key: str, value, want: str) -> BadInput:
    return BadInput(f"metadata key {key!r} is {value!r}, expected {want}", source=where)


def _int(meta: Mapping, path: tuple[str, ...], where: str) -> int | None:
    v = _get(meta, path)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int) or v < 0:
        raise _bad(where, ".".join(path), v, "a non-negative integer")
    return int(v)


def _str(meta: Mapping, path: tuple[str, ...], where: str) -> str | None:
    v = _get(meta, path)
    if v is not None and not isinstance(v, str):
        raise _bad(where, ".".join(path), v, "a string")
    return v


def _number(meta: Mapping, path: tuple[str, ...], where: str, positive: bool = True) -> float | None:
    v = _get(meta, path)
    if v is None:
        return None
    if (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
            or (positive and v <= 0)):
        raise _bad(where, ".".join(path), v, "a positive number" if positive else "a number")
    return float(v)


def _table(meta: Mapping, path: tuple[str, ...], where: str) -> Mapping | None:
    v = _get(meta, path)
    if v is not None and not isinstance(v, _MAPS):
        raise _bad(where, ".".join(path), v, "a JSON object")
    return v


def _seeds(meta: Mapping, where: str) -> tuple[Seeds, str]:
    """The seeds and the layout they were read from: ``seeds`` (the seed tree, main 156913f on), each
    field else the top-level ``unit_seed`` / ``seed`` / ``power_up`` that drives written before it carry
    alone (no scenario key, no power-up: their turn-on was the unit's; layout ``pre-seeds``)."""
    tree = _table(meta, ("seeds",), where) is not None

    def pick(key: str, read):
        v = read(meta, ("seeds", key), where) if tree else None
        return read(meta, (key,), where) if v is None and key != "scenario_key" else v

    scenario = _str(meta, ("seeds", "scenario"), where) if tree else None
    seeds = Seeds(unit_seed=pick("unit_seed", _int), scenario=scenario or _str(meta, ("scenario",), where),
                  scenario_key=pick("scenario_key", _int), seed=pick("seed", _int), power_up=pick("power_up", _int))
    old = not tree and meta.get("source", "sim") == "sim" and "unit_seed" in meta
    return seeds, "pre-seeds" if old else "current"


def _sensor(meta: Mapping, where: str) -> SensorInfo | None:
    s = _get(meta, ("sensor",))
    if s is None or isinstance(s, str):
        return None if s is None else SensorInfo(name=s)
    if not isinstance(s, _MAPS):
        raise _bad(where, "sensor", s, "a JSON object")
    spec = _table(meta, ("sensor", "spec"), where)
    name = _str(meta, ("sensor", "name"), where)
    if name is None and spec is not None:
        name = _str(meta, ("sensor", "spec", "name"), where)
    _table(meta, ("sensor", "realized"), where)
    return SensorInfo(name=name, spec=None if spec is None else freeze(spec),
                      spec_source=_str(meta, ("sensor", "spec_source"), where))


def _encoder_band(meta: Mapping, where: str) -> tuple[float, float] | None:
    """The encoder reference's band from its differentiator's settings (:data:`SAVGOL_BAND_X_WINDOW`;
    ``butter2``: its low-pass's cutoff); None where the drive does not say how ``a_enc`` was made."""
    method = _get(meta, ("encoder", "method")) or "savgol"
    window = _number(meta, ("encoder", "window_s"), where)
    cutoff = _number(meta, ("encoder", "cutoff_hz"), where)
    if method == "savgol" and window is not None:
        return 0.0, SAVGOL_BAND_X_WINDOW / window
    if method == "butter2" and cutoff is not None:
        return 0.0, cutoff
    return None


def _references(meta: Mapping, columns, where: str, encoder: Mapping | None) -> tuple[Reference, ...]:
    """``a_enc`` (the encoder, its settings without TRUTH_META) and the drive's own ``references`` list."""
    out = []
    if "a_enc" in columns:
        out.append(Reference("encoder", ("a_enc",), _encoder_band(meta, where), freeze(encoder or {})))
    listed = _get(meta, ("references",))
    if listed is not None:
        if isinstance(listed, _MAPS):
            # the keyed form a real drive writes: {"f_ref": {"name": "pose", "columns": [...], "band_hz": ...}};
            # an entry without a name is named by its key, without columns has KEY_x/y/z
            items = [(f"references.{k}", {"name": k, "columns": [f"{k}_{a}" for a in AXES], **dict(r)}
                      if isinstance(r, _MAPS) else r) for k, r in listed.items()]
        elif isinstance(listed, list):
            items = [(f"references[{i}]", r) for i, r in enumerate(listed)]
        else:
            raise _bad(where, "references", listed, "a list of {name, columns, band_hz} or an object of them")
        for key, r in items:
            if isinstance(r, _MAPS) and isinstance(r.get("columns"), tuple):
                r = {**r, "columns": list(r["columns"])}
            if not isinstance(r, _MAPS) or not isinstance(r.get("name"), str) \
                    or not isinstance(r.get("columns"), list) or not r["columns"]:
                raise _bad(where, key, r, "{name: str, columns: [str, ...], band_hz: [lo, hi] | null}")
            band = r.get("band_hz")
            band = list(band) if isinstance(band, tuple) else band        # a frozen record's
            if band is not None and (not isinstance(band, list) or len(band) != 2
                                     or not all(isinstance(b, (int, float)) and not isinstance(b, bool) for b in band)
                                     or not 0 <= band[0] < band[1]):
                raise _bad(where, f"{key}.band_hz", band, "[lo, hi] in Hz with 0 <= lo < hi")
            missing = [c for c in r["columns"] if c not in columns]
            if missing:
                raise BadInput(f"metadata key {key!r} names column {missing[0]!r}, which the drive lacks",
                               source=where)
            out.append(Reference(r["name"], tuple(r["columns"]), None if band is None else tuple(map(float, band)),
                                 freeze({k: v for k, v in r.items() if k not in ("name", "columns", "band_hz")})))
    return tuple(out)


def _without(meta: Mapping, paths) -> dict:
    """``meta`` with every key path of ``paths`` removed: the dicts along those paths are copied, the
    rest is shared (nothing here or in the calibrator edits metadata in place)."""
    out = dict(meta)
    for path in paths:
        cur = out
        for k in path[:-1]:
            nxt = cur.get(k)
            if not isinstance(nxt, _MAPS):
                cur = None
                break
            cur[k] = nxt = dict(nxt)
            cur = nxt
        if cur is not None:
            cur.pop(path[-1], None)
    return out


def build(meta: Mapping, columns, where: str = "drive") -> DriveRecord:
    """The record of a drive's metadata ``meta`` and column names ``columns``; BadInput naming
    ``where`` and the key for a key of the wrong type. Keys it does not type are left to their readers."""
    if not isinstance(meta, _MAPS):
        raise BadInput("metadata is not a JSON object", source=where)
    source = meta.get("source", "sim")
    if source not in PROVENANCES:
        raise _bad(where, "source", source, f"one of {sorted(PROVENANCES)}")
    seeds, layout = _seeds(meta, where)
    mapping = _table(meta, ("mapping",), where)
    prov = Provenance(source=source, scenario=_str(meta, ("scenario",), where),
                      drive_key=_str(meta, ("drive_key",), where), truth_mode=_str(meta, ("truth_mode",), where),
                      software_version=_str(meta, ("software_version",), where),
                      imported_from=_str(meta, ("imported_from",), where),
                      mapping=None if mapping is None else freeze(mapping), layout=layout,
                      resampled=freeze(r) if (r := _table(meta, ("resampled",), where)) is not None else None)
    vehicle = _get(meta, ("vehicle",))
    vehicle = vehicle if isinstance(vehicle, _MAPS) else None      # a bare name in a hand-made drive
    gravity = _number(meta, ("vehicle", "gravity"), where) if vehicle is not None else None
    enc = _table(meta, ("encoder",), where)
    clean = _without(meta, TRUTH_META)
    encoder = None if enc is None else freeze(clean["encoder"])
    att = _table(meta, ("attitude",), where)
    events = _get(meta, ("events",))
    if events is not None and not isinstance(events, list):
        raise _bad(where, "events", events, "a list")
    surface = _get(meta, ("surface", "stats"))
    truth = None
    if source == "sim" and not meta.get(VIEW_KEY):
        have = tuple(c for c in TRUTH_COLUMNS if c in columns)
        drawn = {".".join(p): freeze(v) for p in TRUTH_META if (v := _get(meta, p)) is not None}
        unit = _get(meta, ("sensor",))
        truth = Truth(columns=have, sensor=freeze(unit) if isinstance(unit, _MAPS) else None,
                      meta=MappingProxyType(drawn))
    return DriveRecord(
        provenance=prov, sensor=_sensor(meta, where), seeds=seeds,
        references=_references(meta, columns, where, clean.get("encoder")),
        odr_hz=_number(meta, ("odr_hz",), where), attitude=None if att is None else freeze(att),
        gravity=gravity, vehicle=None if vehicle is None else freeze(clean["vehicle"]), encoder=encoder,
        events=freeze(events or []), surface_stats=freeze(surface) if isinstance(surface, _MAPS) else None,
        truth=truth, recording=_recording(meta, where))


def _recording(meta: Mapping, where: str) -> RecordingInfo | None:
    """The real-drive keys (:class:`RecordingInfo`), None where the drive has none of them."""
    if source_format := _str(meta, ("format",), where):
        applied = _number(meta, ("can_latency_applied",), where, positive=False)
        return RecordingInfo(format=source_format, segment=_str(meta, ("segment",), where),
                             t0_boot_s=_number(meta, ("t0_boot_s",), where, positive=False),
                             can_latency_s=_number(meta, ("can_latency_s",), where, positive=False),
                             can_latency_applied=0.0 if applied is None else applied,
                             gnss_receiver=_str(meta, ("gnss", "receiver"), where))
    return None


def calib_view(drive, keep=()):
    """``drive`` as the calibrator may see it: without the truth columns (:data:`TRUTH_COLUMNS`) but
    those named in ``keep`` (the training reference and the scoring truth a call chose: in simulation
    ``reference="truth"`` trains on the truth on purpose), and without :data:`TRUTH_META` in its
    metadata (the unit's realized parameters first). The columns are not copied. Its record's
    ``truth`` is None: a calibrator has nothing to ask it."""
    keep = set(keep)
    cols = {k: v for k, v in drive.columns.items() if k not in TRUTH_COLUMNS or k in keep}
    meta = _without(drive.meta, TRUTH_META)
    meta[VIEW_KEY] = {"kept": sorted(c for c in keep if c in drive.columns and c in TRUTH_COLUMNS)}
    view = type(drive)(cols, meta, drive.path)
    view._cached_record = replace(drive.record, truth=None, events=(), surface_stats=None)
    return view
