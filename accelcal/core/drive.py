"""The drive file: one Parquet file per drive (README, "The drive file").

Columns are SI (m/s^2, rad/s, m, s, degC); the time column ``t`` is strictly
increasing. Metadata is one JSON object stored under the Parquet schema key
``accelcal`` (readable with ``pyarrow.parquet.read_schema(path).metadata``):
scenario, seed, vehicle, realized sensor parameters, software version, schema
version and the unit of every column.

Two sources share the format:

* ``sim`` -- a synthetic drive; every column of :data:`SIM_REQUIRED` is present, and the
  band-limited truths ``f_band_*``/``a_band_*`` in drives written since they exist (row ``k``
  is at the instant ``t_k`` that closes the sensor's output block: ``f_true_*``/``a_kin_*`` are
  the instantaneous truth there, the band columns the truth as a perfect unit outputs it).
* ``recording`` -- a user's real recording imported with :func:`import_table` or a real drive's
  streams aligned by ``accelcal import --format comma2k19|streams`` (:mod:`accelcal.real`); only ``t``
  and the raw accelerometer are required, references are optional.

Loading validates once at the boundary (schema version, required columns,
monotonic time, finite values, the metadata's typed keys); everything past :meth:`Drive.load` trusts it.
:attr:`Drive.record` is the metadata as typed, read-only dataclasses (:mod:`accelcal.core.record`:
provenance, sensor spec, seeds, references, and the truth part only the evaluation layer reads).
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np
import pyarrow as pa
import pyarrow.csv as pcsv
import pyarrow.parquet as pq

from accelcal.core import record as _record
from accelcal.core.atomic import atomic_path
from accelcal.core.errors import BadInput, did_you_mean, require_file
from accelcal.core.quality import refuse_implausible
from accelcal.core.record import DriveRecord
from accelcal.core.version import __version__

SCHEMA_VERSION = 1
META_KEY = b"accelcal"

#: Documented columns: name -> (unit, meaning). Names are a public contract.
COLUMNS: dict[str, tuple[str, str]] = {
    "t": ("s", "time since the start of the drive, strictly increasing"),
    **{f"f_true_{a}": ("m/s^2", f"true specific force at the sensor, sensor frame, {a} axis") for a in "xyz"},
    **{f"a_kin_{a}": ("m/s^2", f"true kinematic acceleration (no gravity), sensor frame, {a} axis") for a in "xyz"},
    **{f"f_band_{a}": ("m/s^2", f"f_true_{a} through the sensor's linear chain alone (decimating average and "
                                 "low-pass, no error term): what a perfect unit outputs; optional") for a in "xyz"},
    **{f"a_band_{a}": ("m/s^2", f"a_kin_{a} through the sensor's linear chain alone, like f_band_{a}; optional")
       for a in "xyz"},
    **{f"w_true_{a}": ("rad/s", f"true angular rate, sensor frame, {a} axis") for a in "xyz"},
    "x": ("m", "sensor site position, world frame (z up)"),
    "y": ("m", "sensor site position, world frame"),
    "z": ("m", "sensor site position, world frame"),
    "qw": ("1", "sensor site orientation quaternion (MuJoCo w,x,y,z convention), world from sensor"),
    "qx": ("1", "quaternion x"),
    "qy": ("1", "quaternion y"),
    "qz": ("1", "quaternion z"),
    "v": ("m/s", "vehicle speed"),
    "enc_counts": ("count", "rear wheel encoder counts (cumulative, quantized)"),
    "a_enc": ("m/s^2", "longitudinal acceleration derived from the wheel encoder"),
    **{f"a_raw_{a}": ("m/s^2", f"raw accelerometer output, {a} axis") for a in "xyz"},
    **{f"w_raw_{a}": ("rad/s", f"raw gyroscope output, sensor frame, {a} axis, at the accelerometer's instants; "
                               "optional (a part with a gyro)") for a in "xyz"},
    "temp": ("degC", "sensor temperature reading: the part's temperature sensor, with its lag behind the die, "
                     "offset, noise and resolution (sim: sensor spec [temp_sensor]); what a calibrator gets"),
    "temp_true": ("degC", "true die temperature, the one that drives the sensor's temperature coefficients; "
                          "optional, simulation only"),
    "steer": ("rad", "front wheel steering angle (optional)"),
    "slip": ("1", "longitudinal slip ratio of the encoder wheel, (omega r - v_x) / max(|v_x|, 1 m/s), from the "
                  "dynamic truth's tyres (optional: dynamic drives only)"),
    "grade": ("1", "road grade (rise/run) under the car along the path (optional: scenarios with a [road] "
                   "grade or roughness)"),
    # a real drive's streams (``accelcal import --format comma2k19|streams``; accelcal.real): each on the
    # accelerometer's rows, in the drive frame forward-left-up (README, "Importing a real drive")
    **{f"v_wheel_{w}": ("m/s", f"{name} wheel speed from the car's CAN bus, interpolated onto the rows; optional")
       for w, name in (("fl", "front left"), ("fr", "front right"), ("rl", "rear left"), ("rr", "rear right"))},
    "steering_wheel": ("rad", "steering wheel angle from the CAN bus (at the steering wheel, not the road wheels: "
                              "the steering ratio is the car's); optional"),
    "gnss_lat": ("deg", "GNSS latitude of the fix held on this row (zero-order hold from the row where it "
                        "arrived: a row never holds a fix newer than itself); optional"),
    "gnss_lon": ("deg", "GNSS longitude of the held fix; optional"),
    "gnss_alt": ("m", "GNSS altitude of the held fix (as the receiver reports it); optional"),
    "gnss_speed": ("m/s", "GNSS ground speed of the held fix; optional"),
    "gnss_bearing": ("deg", "GNSS course over ground of the held fix, clockwise from north; optional"),
    "gnss_age": ("s", "time since the held fix arrived (the log's clock); optional"),
    "gnss_fix": ("1", "1.0 on the first row that holds a new fix, else 0.0; optional"),
    **{f"f_ref_{a}": ("m/s^2", f"a fused pose's specific force, drive frame, {a} axis: d/dt of its ECEF velocity + "
                               "Coriolis + WGS-84 normal gravity, rotated into the device frame; a REFERENCE good "
                               "in the band its metadata gives (references.f_ref.band_hz), never truth; optional")
       for a in "xyz"},
    **{f"pose_{a}": ("m", f"the fused pose's position, local ENU at its first sample, {name}; optional")
       for a, name in (("e", "east"), ("n", "north"), ("u", "up"))},
    **{f"pose_v{a}": ("m/s", f"the fused pose's velocity, local ENU, {name}; optional")
       for a, name in (("e", "east"), ("n", "north"), ("u", "up"))},
    "pose_yaw": ("rad", "Z-Y-X Euler yaw of the device's forward-left-up frame in the pose's ENU frame (about up, "
                        "counter-clockwise from east), in (-pi, pi]; optional"),
    "pose_pitch": ("rad", "Z-Y-X Euler pitch of the device frame in ENU (positive nose down, about the left "
                          "axis); optional"),
    "pose_roll": ("rad", "Z-Y-X Euler roll of the device frame in ENU (about forward); optional"),
}
SIM_REQUIRED: tuple[str, ...] = (
    "t", "f_true_x", "f_true_y", "f_true_z", "a_kin_x", "a_kin_y", "a_kin_z",
    "w_true_x", "w_true_y", "w_true_z", "x", "y", "z", "qw", "qx", "qy", "qz",
    "v", "enc_counts", "a_enc", "a_raw_x", "a_raw_y", "a_raw_z", "temp",
)
RECORDING_REQUIRED: tuple[str, ...] = ("t", "a_raw_x", "a_raw_y", "a_raw_z")
SOURCES = {"sim": SIM_REQUIRED, "recording": RECORDING_REQUIRED}
POSE_COLUMNS = ("x", "y", "z", "qw", "qx", "qy", "qz")
INTEGER_COLUMNS = {"enc_counts"}


@dataclass
class Drive:
    """Columns (name -> 1-D array, equal lengths) plus JSON-serializable metadata."""

    columns: dict[str, np.ndarray]
    meta: dict = field(default_factory=dict)
    path: Path | None = None
    #: the typed record of ``meta`` (:mod:`accelcal.core.record`), built on first use or by validate()
    _cached_record: DriveRecord | None = field(default=None, init=False, repr=False, compare=False)

    @property
    def record(self) -> DriveRecord:
        """The metadata as a typed, read-only record (:func:`accelcal.core.record.build`), built once:
        a drive whose ``meta`` is edited in place afterwards must be rebuilt (``Drive(columns, meta)``)."""
        if self._cached_record is None:
            self._cached_record = _record.build(self.meta, self.columns, str(self.path or "drive"))
        return self._cached_record

    def __getstate__(self):
        # the record is rebuilt from ``meta`` on first use (a view's meta carries its mark, so it stays a
        # view); its read-only mappings do not pickle, and pool workers receive drives by pickle
        state = dict(self.__dict__)
        state["_cached_record"] = None
        return state

    # -- access ------------------------------------------------------------
    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.columns[name]
        except KeyError:
            raise BadInput(f"column {name!r} is missing (has: {', '.join(self.columns)})",
                           source=str(self.path or "drive")) from None

    def __contains__(self, name: str) -> bool:
        return name in self.columns

    @property
    def t(self) -> np.ndarray:
        return self.columns["t"]

    @property
    def n(self) -> int:
        return len(self.columns["t"])

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def rate_hz(self) -> float:
        return (self.n - 1) / self.duration

    def stack(self, prefix: str) -> np.ndarray:
        """``stack('a_raw')`` -> (n, 3) array of ``a_raw_x, a_raw_y, a_raw_z``."""
        return np.stack([self[f"{prefix}_{a}"] for a in "xyz"], axis=1)

    def slice(self, start: int, stop: int) -> "Drive":
        out = Drive({k: v[start:stop] for k, v in self.columns.items()}, dict(self.meta), self.path)
        out._cached_record = self._cached_record      # the same metadata and column names
        return out

    # -- validation --------------------------------------------------------
    def validate(self, source_name: str | None = None) -> "Drive":
        """Check the drive against the schema; raise :class:`BadInput` naming what is wrong."""
        where = source_name or str(self.path or "drive")
        meta = self.meta
        if not isinstance(meta, dict):
            raise BadInput("metadata is not a JSON object", source=where)
        sv = meta.get("schema_version")
        if sv != SCHEMA_VERSION:
            hint = " (written by a newer accelcal; upgrade)" if isinstance(sv, int) and sv > SCHEMA_VERSION else ""
            raise BadInput(f"metadata 'schema_version' is {sv!r}, expected {SCHEMA_VERSION}{hint}", source=where)
        src = meta.get("source")
        if src not in SOURCES:
            raise BadInput(f"metadata 'source' is {src!r}, expected one of {sorted(SOURCES)}", source=where)
        missing = [c for c in SOURCES[src] if c not in self.columns]
        if missing:
            raise BadInput(f"required column {missing[0]!r} is missing"
                           + (f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""), source=where)
        lengths = {len(v) for v in self.columns.values()}
        if len(lengths) != 1:
            raise BadInput(f"columns have different lengths {sorted(lengths)}", source=where)
        for name, col in self.columns.items():
            if col.ndim != 1:
                raise BadInput(f"column {name!r} is not one-dimensional", source=where)
            if not (np.issubdtype(col.dtype, np.floating) or np.issubdtype(col.dtype, np.integer)):
                raise BadInput(f"column {name!r} has non-numeric type {col.dtype}", source=where)
            bad = ~np.isfinite(col) if np.issubdtype(col.dtype, np.floating) else None
            if bad is not None and bad.any():
                i = int(np.argmax(bad))
                raise BadInput(f"column {name!r} has a non-finite value {float(col[i])} at row {i}", source=where)
        t = self.columns["t"]
        if len(t) < 2:
            raise BadInput(f"column 't' has {len(t)} rows; a drive needs at least 2", source=where)
        dt = np.diff(t)
        if (dt <= 0).any():
            i = int(np.argmax(dt <= 0))
            # plain numbers (a numpy scalar's repr is np.float64(4.99))
            raise BadInput(f"column 't' is not strictly increasing at row {i + 1} ({float(t[i])!r} -> "
                           f"{float(t[i + 1])!r})", source=where)
        self._cached_record = _record.build(meta, self.columns, where)   # the metadata's keys, checked once here
        return self

    # -- I/O -----------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> Path:
        """Validate, then write atomically. Same drive -> same bytes."""
        path = Path(path)
        meta = dict(self.meta)
        meta.setdefault("schema_version", SCHEMA_VERSION)
        meta.setdefault("source", "sim")
        meta.setdefault("software_version", __version__)
        meta["units"] = {c: COLUMNS[c][0] for c in self.columns if c in COLUMNS}
        cols = {k: self._typed(k, np.asarray(v)) for k, v in self.columns.items()}
        Drive(cols, meta).validate(str(path))
        try:
            meta_json = json.dumps(meta, sort_keys=True, allow_nan=False, default=json_default)
        except (TypeError, ValueError) as exc:
            raise BadInput(f"metadata is not JSON-serializable: {exc}", source=str(path)) from None
        table = pa.table(cols).replace_schema_metadata({META_KEY: meta_json.encode()})
        with atomic_path(path) as tmp:
            pq.write_table(table, tmp, compression="zstd")
        self.meta, self.path, self._cached_record = meta, path, None
        return path

    @staticmethod
    def _typed(name: str, col: np.ndarray) -> np.ndarray:
        if name in INTEGER_COLUMNS:
            return np.ascontiguousarray(col, dtype=np.int64)
        if np.issubdtype(col.dtype, np.number):
            return np.ascontiguousarray(col, dtype=np.float64)
        return col

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Drive":
        """Read and validate a drive file; raise :class:`BadInput` if anything is off."""
        path = Path(path)
        where = require_file(path, "a .parquet drive file")
        try:
            table = pq.read_table(path)
        except Exception as exc:  # pyarrow raises several types for non-Parquet bytes
            raise BadInput(f"not a readable Parquet file ({type(exc).__name__}: {str(exc).splitlines()[0]})",
                           source=where) from None
        raw_meta = (table.schema.metadata or {}).get(META_KEY)
        if raw_meta is None:
            raise BadInput("no 'accelcal' metadata in the Parquet schema; for your own recording use "
                           "`accelcal import FILE --map ...`", source=where)
        try:
            meta = json.loads(raw_meta)
        except ValueError as exc:
            raise BadInput(f"metadata 'accelcal' is not valid JSON ({exc})", source=where) from None
        columns = {}
        for name in table.column_names:
            try:
                col = table.column(name).to_numpy()
            except Exception:
                raise BadInput(f"column {name!r} cannot be read as a numeric array", source=where) from None
            columns[name] = col
        drive = cls(columns, meta, path).validate(where)
        _refuse_implausible(drive.columns, where, declared_range_g(drive.record))
        return drive


def declared_range_g(record: DriveRecord) -> float | None:
    """The full scale in g the drive's sensor spec declares (``[output] range_g``) where its output clips
    there (``saturation``, the default); None where it names none (a recording) or simulates no clipping
    (its output then follows the truth beyond the range)."""
    sensor = record.sensor
    out = None if sensor is None else sensor.section("output")
    g = None if out is None else out.get("range_g")
    if out is None or not out.get("saturation", True):
        return None
    return float(g) if isinstance(g, (int, float)) and not isinstance(g, bool) else None


def _refuse_implausible(columns, where: str, range_g: float | None) -> None:
    refuse_implausible(columns, where, range_g)      # the physical bounds live with the other checks


def json_default(obj):
    """``json.dumps(default=...)`` for numpy scalars/arrays and tuples in metadata."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, (np.ndarray, tuple)):
        return obj.tolist() if isinstance(obj, np.ndarray) else list(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON-serializable")


def parse_mapping(spec: str | Mapping[str, str] | None) -> dict[str, str]:
    """Parse ``"t=time,a_raw_x=ax,a_enc=ref"`` into ``{drive column: source column}``."""
    if spec is None:
        return {}
    if isinstance(spec, Mapping):
        items = dict(spec)
    else:
        items = {}
        for part in filter(None, (p.strip() for p in spec.split(","))):
            if "=" not in part:
                raise BadInput(f"mapping entry {part!r} is not NAME=SOURCE_COLUMN", field="--map")
            k, v = (s.strip() for s in part.split("=", 1))
            if k in items:
                raise BadInput(f"drive column {k!r} is mapped twice ({k}={items[k]} and {k}={v}); map it once",
                               field="--map")
            items[k] = v
    unknown = [k for k in items if k not in COLUMNS]
    if unknown:
        raise BadInput(f"unknown drive column {unknown[0]!r} (known: {', '.join(COLUMNS)})", field="--map")
    return items


def read_table(path: str | os.PathLike) -> pa.Table:
    """A CSV (``.csv``/``.txt``) or Parquet (``.parquet``/``.pq``) file as an Arrow table; :class:`BadInput`
    naming the file if it is missing or cannot be parsed. (Also what ``accelcal.sim.trajectory`` reads.)"""
    path = Path(path)
    where = require_file(path, "a .csv or .parquet file")
    try:
        if path.suffix.lower() in (".csv", ".txt"):
            return pcsv.read_csv(path)
        if path.suffix.lower() in (".parquet", ".pq"):
            return pq.read_table(path)
    except Exception as exc:  # pyarrow raises several types for unparsable bytes
        raise BadInput(f"cannot be parsed ({type(exc).__name__}: {str(exc).splitlines()[0]})", source=where) from None
    raise BadInput(f"unsupported extension {path.suffix!r}; expected .csv or .parquet", source=where)


def mapped_columns(table, mapping: dict, wanted, where: str) -> dict[str, np.ndarray]:
    """``{name: float64 column}`` for each of ``wanted`` found in the pyarrow ``table``: through
    ``mapping`` (our name -> the file's column) or under its own name. Every mapped source column
    must exist (BadInput with a did-you-mean) and be numeric."""
    names = table.column_names
    for k, v in mapping.items():
        if v not in names:
            raise BadInput(f"{k}={v}: the file has no column {v!r}{did_you_mean(v, names)} "
                           f"(has: {', '.join(names)})", source=where, field="--map")
    out = {}
    for name in wanted:
        src = mapping.get(name, name if name in names else None)
        if src is None:
            continue
        if names.count(src) > 1:
            at = [i + 1 for i, n in enumerate(names) if n == src]
            raise BadInput(f"the header names column {src!r} {len(at)} times (columns {', '.join(map(str, at))}): "
                           f"which one is {name!r}? rename one", source=where, field=f"column {src}")
        try:
            out[name] = np.asarray(table.column(src).to_numpy(zero_copy_only=False), dtype=np.float64)
        except (ValueError, TypeError):
            raise BadInput(f"column {src!r} (for {name!r}) is not numeric", source=where,
                           field=f"column {src}") from None
    return out


def import_table(path: str | os.PathLike, mapping: str | Mapping[str, str] | None = None,
                 *, meta: dict | None = None) -> Drive:
    """Import a user's recording (CSV or Parquet) into a validated ``recording`` drive.

    ``mapping`` maps drive column names to the file's column names; a drive column
    absent from the mapping is taken from a file column of the same name if one exists.
    """
    path = Path(path)
    where = require_file(path, "a .csv or .parquet recording")
    mapping = parse_mapping(mapping)
    table = read_table(path)
    columns = mapped_columns(table, mapping, COLUMNS, where)
    m = {"schema_version": SCHEMA_VERSION, "source": "recording", "software_version": __version__,
         "scenario": None, "seed": None, "vehicle": None, "sensor": None,
         "imported_from": path.name, "mapping": mapping}
    m.update(meta or {})
    drive = Drive(columns, m, path)
    missing = [c for c in RECORDING_REQUIRED if c not in columns]
    if missing:
        raise BadInput(f"required column {missing[0]!r} not found; map it with --map {missing[0]}=YOUR_COLUMN",
                       source=where)
    drive.validate(where)
    _refuse_implausible(drive.columns, where, declared_range_g(drive.record))
    return drive


def load_drive(path, mapping: str | Mapping[str, str] | None = None) -> Drive:
    """A drive file, or a user's recording (CSV / Parquet without accelcal metadata) imported
    through :func:`import_table` with ``mapping`` (``"a_raw_x=ax,a_enc=ref,..."``)."""
    p = Path(path)
    if mapping or p.suffix.lower() in (".csv", ".txt"):
        return import_table(p, mapping)
    return Drive.load(p)


def load_drives(paths, mapping: str | Mapping[str, str] | None = None) -> list[Drive]:
    return [load_drive(p, mapping) for p in paths]
