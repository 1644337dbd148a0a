"""One synthetic drive end to end, in memory: reference path -> truth -> sensor -> encoder -> Drive.

``generate_drive`` is what ``accelcal drive`` and the stress sweep call. Stages and their
random streams, all on the seed tree of :mod:`accelcal.sim.seeds` (``scenario`` below is the
name the drive records, ``meta["scenario"]``; ``meta["seeds"]`` records every integer):

* reference path: ``accelcal.sim.path.scenario.reference_path(name, seed=seed, ...)`` for scenario
  files, else ``accelcal.sim.path.manoeuvres.build`` for the canonical manoeuvres (``static``,
  ``skidpad``, ``brake``, ``accel-brake``, ``slalom``, ``lane-change``), or a
  ReferencePath given directly;
* truth: :func:`accelcal.sim.vehicle.truth.compute_truth` (deterministic); with a ``Cache`` the truth
  arrays are stored under kind ``truth`` keyed by the reference-path hash, the truth
  mode, the physics rate, the vehicle (model file hash, lever arm) and the software
  version, so a sweep pays for MuJoCo once per (scenario, seed);
* sensor unit: ``sensor_unit.unit_for(spec, unit_seed, power_up)``: the manufacturing draw
  of ``unit_seed`` (defaults to ``seed``) and the turn-on bias of power cycle ``power_up``
  (defaults to ``seeds.default_power_up(scenario, seed)``, so drives of different scenarios or
  seeds are different power cycles of the unit; pass the same ``power_up`` for the same one);
* sensor noise: ``simulate(..., seeds.noise_rng(unit_seed, scenario, seed, power_up))``, so two
  drives share noise only when unit, scenario, seed and power cycle are all equal;
* temperature: :func:`accelcal.sim.sensor.thermal.warmup_profile` with the drive's own draw of
  :class:`TemperatureProfile` (``seeds.temperature_rng(unit_seed, scenario, seed, power_up)``)
  around :data:`DEFAULT_TEMPERATURE`, or exactly the profile given when it has no spread: the die
  temperature ``temp_true`` that drives the tempcos; ``temp`` is the part's reading of it
  (:func:`accelcal.sim.sensor.thermal.read_temperature`, ``seeds.temp_sensor_noise_rng(...)``);
* gyro (a part with one): ``sensor.simulate_gyro(..., seeds.gyro_noise_rng(unit_seed, scenario,
  seed, power_up))`` on the truth angular rate, ``w_raw_*`` at the same output instants; its own
  streams, so the accelerometer's columns are the same bytes with the gyro on or off;
* encoder: :mod:`accelcal.sim.sensor.encoder` on the truth wheel angle at the output instants.

Rows are at the sensor ODR, at the instants ``t_k`` that close each output block
(:mod:`accelcal.sim.sensor.chain`, timing convention): ``f_true_*`` and ``a_kin_*`` are the
instantaneous physics-rate truth at ``SensorOutput.idx``; ``f_band_*`` and ``a_band_*`` are the
same truths through the sensor's linear chain alone (``SensorOutput.f_band`` and
:func:`accelcal.sim.sensor.chain.band_limit`), what a perfect unit of the part would output.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from accelcal.core.cache import code_fingerprint
from accelcal.core.drive import SCHEMA_VERSION, Drive, json_default
from accelcal.core.errors import BadInput
from accelcal.core.version import __version__
from accelcal.core.vocab import TRUTH_MODES
from accelcal.sim.sensor import encoder as _encoder
from accelcal.sim.path import manoeuvres as _manoeuvres
from accelcal.sim.path import scenario as _scenario
from accelcal.sim import seeds as _seeds
from accelcal.sim.sensor import chain as _sensor
from accelcal.sim.sensor import spec_file
from accelcal.sim.sensor import unit as _sensor_unit
from accelcal.sim.sensor import thermal as _thermal
from accelcal.sim.vehicle import attitude as _attitude
from accelcal.sim.vehicle import truth as _truth
from accelcal.sim.vehicle import car as _vehicle
from accelcal.sim.path.reference import ReferencePath

TRUTH_FORMAT = 2


@dataclass(frozen=True)
class TemperatureProfile:
    """The sensor's warm-up in a drive (:func:`accelcal.sim.sensor.thermal.warmup_profile`) and how much
    one drive departs from it.

    Nominal: powered on in a ``start_c`` = 20 degC cabin, warming to ``end_c`` = 45 degC with a
    ``tau_s`` = 600 s time constant, typical of a dashboard ECU. Each drive draws its own
    profile (:meth:`draw`), uniform within half-widths: the cabin at power-on ``start_c +-
    start_spread_c`` (3 degC: one car from one day to the next in one season), the rise ``end_c -
    start_c`` scaled by ``1 +- rise_spread`` (10 %: load-dependent self-heating and heater use),
    ``tau_s`` scaled by ``1 +- tau_spread`` (5 %: airflow). These spreads are this simulator's
    plausible assumptions, not figures from a datasheet or a measured fleet. ``end_c`` moves with
    ``start_c`` (the same ambient), so a profile with no rise stays constant. A profile whose
    spreads are all zero is *exact* (:meth:`pinned`): every drive gets it as given.

    ``ambient_spread_c`` is the day-to-day ambient: a uniform shift of the whole profile within
    +- it, drawn once per power-up (``seeds.ambient_rng``), so the drives of one power-up share one
    day; 0 (the default) draws nothing. A scenario may carry its own profile (``[temperature]``,
    :func:`accelcal.sim.path.scenario_spec.parse_temperature`), e.g. ``cold-start`` (-10 -> +45 degC
    in a cabin over 20 minutes); :func:`generate_drive` uses it when no profile is passed.
    """

    start_c: float = 20.0
    end_c: float = 45.0
    tau_s: float = 600.0
    start_spread_c: float = 3.0
    rise_spread: float = 0.10
    tau_spread: float = 0.05
    ambient_spread_c: float = 0.0

    def __post_init__(self):
        for name, v, hi in (("start_spread_c", self.start_spread_c, math.inf),
                            ("rise_spread", self.rise_spread, 1.0), ("tau_spread", self.tau_spread, 1.0),
                            ("ambient_spread_c", self.ambient_spread_c, math.inf)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= v < hi:
                raise BadInput(f"must be a number in [0, {hi:g}), got {v!r}", source="TemperatureProfile",
                               field=name)

    @property
    def exact(self) -> bool:
        return (self.start_spread_c == 0 and self.rise_spread == 0 and self.tau_spread == 0
                and self.ambient_spread_c == 0)

    def pinned(self) -> "TemperatureProfile":
        """This profile with no spread: every drive gets exactly ``start_c``, ``end_c``, ``tau_s``."""
        return replace(self, start_spread_c=0.0, rise_spread=0.0, tau_spread=0.0, ambient_spread_c=0.0)

    @classmethod
    def from_dict(cls, d: dict) -> "TemperatureProfile":
        """From a scenario's validated ``[temperature]`` table (the keys of this class)."""
        return cls(**{k: float(v) for k, v in d.items()})

    def draw(self, rng: np.random.Generator, ambient_rng: np.random.Generator | None = None) -> "TemperatureProfile":
        """One drive's exact profile (``self`` when exact: nothing is drawn); ``ambient_rng`` the
        power-up's stream for the day's ambient (``seeds.ambient_rng``; unused at no spread)."""
        if self.exact:
            return self
        u_start, u_rise, u_tau = rng.uniform(-1.0, 1.0, 3)
        start = self.start_c + self.start_spread_c * u_start
        if self.ambient_spread_c > 0:
            if ambient_rng is None:
                raise BadInput("an ambient spread needs the power-up's stream", source="TemperatureProfile",
                               field="ambient_spread_c")
            start += self.ambient_spread_c * ambient_rng.uniform(-1.0, 1.0)
        rise = (self.end_c - self.start_c) * (1.0 + self.rise_spread * u_rise)
        return TemperatureProfile(start_c=start, end_c=start + rise, tau_s=self.tau_s * (1.0 + self.tau_spread * u_tau),
                                  start_spread_c=0.0, rise_spread=0.0, tau_spread=0.0)

    def to_dict(self) -> dict:
        return {"kind": "warmup", "start_c": self.start_c, "end_c": self.end_c, "tau_s": self.tau_s,
                "start_spread_c": self.start_spread_c, "rise_spread": self.rise_spread, "tau_spread": self.tau_spread,
                **({"ambient_spread_c": self.ambient_spread_c} if self.ambient_spread_c else {})}


DEFAULT_TEMPERATURE = TemperatureProfile()

#: 1-sigma fraction by which the rolling radius the encoder assumes differs from the tyre's true one
#: in a drive: tyre pressure, tread wear (8 mm of tread on a 0.31 m radius is 2.6 %) and load move the
#: effective rolling radius by 0.5-2 % (Gillespie, *Fundamentals of Vehicle Dynamics*, 1992, ch. 10,
#: and Pacejka, *Tire and Vehicle Dynamics*, 2012, sec. 7.2: from memory, not verified); 1 % here.
RADIUS_SPREAD = 0.01
#: the largest spread accepted: a tyre 20 % off its nominal radius is another tyre
MAX_RADIUS_SPREAD = 0.20


def resolve_reference(scenario: str | ReferencePath, *, seed: int = 0, duration: float | None = None,
                      cache=None) -> ReferencePath:
    """A scenario name/path (accelcal.sim.path.scenario) or a canonical manoeuvre name -> validated ReferencePath."""
    if isinstance(scenario, ReferencePath):
        return scenario.validate(str(scenario.meta.get("scenario", "reference path")))
    if not isinstance(scenario, str) or not scenario:
        raise BadInput(f"scenario must be a name or a ReferencePath, got {scenario!r}", field="--scenario")
    try:
        spec = _scenario.load_scenario(scenario)
    except BadInput:
        if scenario not in _manoeuvres.KINDS:
            raise
    else:
        return _scenario.reference_path(spec, seed=seed, duration=duration, cache=cache)
    if scenario in _manoeuvres.KINDS:
        return _manoeuvres.build(scenario, duration, {}, seed)
    raise BadInput(f"unknown scenario {scenario!r} (manoeuvres: {', '.join(_manoeuvres.KINDS)})",
                   field="--scenario")


def reference_hash(ref: ReferencePath) -> str:
    """sha256 of the path arrays (float64 bytes) and its canonical-JSON metadata."""
    h = hashlib.sha256()
    for k in ("t", "x", "y", "heading", "speed"):
        h.update(k.encode())
        h.update(np.ascontiguousarray(getattr(ref, k), dtype=np.float64).tobytes())
    h.update(json.dumps(ref.meta, sort_keys=True, default=json_default).encode())
    return h.hexdigest()


def _file_hash(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


#: The modules that turn a reference path into a truth: an edit of one invalidates cached truths.
TRUTH_MODULES = ("accelcal.sim.vehicle.truth", "accelcal.sim.vehicle.car", "accelcal.sim.vehicle.control",
                 "accelcal.sim.vehicle.tyre", "accelcal.sim.path.spline", "accelcal.sim.path.reference",
                 "accelcal.sim.path.road", "accelcal.sim.vehicle.pose")


def _truth_key(ref: ReferencePath, mode: str, physics_hz: float, veh, pose=None) -> dict:
    key = {"what": "truth", "format": TRUTH_FORMAT, "reference": reference_hash(ref), "mode": mode,
           "physics_hz": float(physics_hz), "model": veh.name, "model_sha256": _file_hash(veh.path),
           "lever_arm": list(veh.config.lever_arm), "software_version": __version__,
           "code": code_fingerprint(*TRUTH_MODULES)}
    if pose is not None:  # a trajectory's height and tilt (only then: a scenario's key is unchanged)
        key["pose"] = pose.sha256()
    return key


def drive_is_cheap(scenario: str, *, seed: int, duration: float | None, truth: str, cache,
                   physics_hz: float = 1000.0, vehicle=None) -> bool:
    """Whether :func:`generate_drive` of a named scenario would find its expensive parts in ``cache``: the
    highway-env path (a manoeuvre's is built in milliseconds) and, for dynamic truth, the truth (kinematic
    truth runs at hundreds of times real time). Nothing is simulated to find out; for a scheduler that
    puts only the drives worth a process on a pool."""
    try:
        if not _scenario.reference_is_cheap(scenario, seed=seed, duration=duration, cache=cache):
            return False
    except BadInput:
        pass     # not a scenario file: a canonical manoeuvre, built in milliseconds (resolve_reference)
    if truth != "dynamic":
        return True
    ref = resolve_reference(scenario, seed=seed, duration=duration, cache=cache)
    veh = vehicle if isinstance(vehicle, _vehicle.Vehicle) else _vehicle.load(vehicle)
    return cache.has("truth", _truth_key(ref, truth, physics_hz, veh))


def truth_for(ref: ReferencePath, mode: str, *, physics_hz: float = 1000.0, vehicle=None, cache=None, pose=None):
    """compute_truth, through the cache when one is given; ``pose``: a trajectory's
    :class:`accelcal.sim.vehicle.pose.BodyPose` (kinematic truth), None for a level car."""
    veh = vehicle if isinstance(vehicle, _vehicle.Vehicle) else _vehicle.load(vehicle)
    if cache is None:
        return _truth.compute_truth(ref, mode, physics_hz=physics_hz, vehicle=veh, pose=pose)
    key = _truth_key(ref, mode, physics_hz, veh, pose)

    def build():
        tr = _truth.compute_truth(ref, mode, physics_hz=physics_hz, vehicle=veh, pose=pose)
        return ({k: np.ascontiguousarray(v) for k, v in tr.arrays().items()},
                {"tracking": tr.tracking, "mode": tr.mode, "physics_hz": tr.physics_hz, "surface": tr.surface})

    arrays, meta = cache.get_or_build("truth", key, build)
    return _truth.Truth.from_arrays(arrays, meta)


#: peak memory of one drive per physics step (measured: a 200 s and an 800 s `brake` drive at 1000 Hz
#: peaked at 263 and 536 MB resident, 455 bytes per step; rounded up)
BYTES_PER_PHYSICS_STEP = 500


def check_memory(duration: float, physics_hz: float) -> None:
    """BadInput on ``--duration`` when one drive would need more than 80 % of this machine's memory:
    found before the work, not as a MemoryError after minutes of it."""
    need = float(duration) * float(physics_hz) * BYTES_PER_PHYSICS_STEP
    try:
        have = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return
    if need > 0.8 * have:
        raise BadInput(f"a {duration:g} s drive at {physics_hz:g} Hz physics needs about {need / 2 ** 30:.0f} GiB "
                       f"(about {BYTES_PER_PHYSICS_STEP} bytes per physics step), this machine has "
                       f"{have / 2 ** 30:.0f} GiB: make shorter drives (at most about "
                       f"{0.8 * have / (physics_hz * BYTES_PER_PHYSICS_STEP):.0f} s here)", field="--duration")


def drive_key(name: str, ref: ReferencePath) -> str:
    """The name the seed tree (:mod:`accelcal.sim.seeds`) keys a drive's noise, temperature and default
    power-up by: the scenario's name where the path is that of the shipped scenario of that name (so
    every shipped drive keeps its bytes), else the name plus the scenario's fingerprint (another driver
    style, road or any override of the spec) or a hash of the path itself (a trajectory file): two
    different drives never share noise or power-up unless asked (``power_up=``). Sensor overrides are
    left out on purpose: a sweep's sensor variants of one drive share its noise (common random numbers,
    so that their differences are the variant's)."""
    meta = ref.meta if isinstance(ref.meta, dict) else {}
    fp = meta.get("scenario_fingerprint")
    if fp is None:
        blob = b"".join(np.ascontiguousarray(a, dtype=np.float64).tobytes() for a in (ref.t, ref.x, ref.y))
        return f"{name}#path-{hashlib.sha256(blob).hexdigest()[:16]}"
    try:
        shipped = _scenario.fingerprint(_scenario.load_scenario(name))
    except BadInput:
        shipped = None
    return name if fp == shipped else f"{name}#{str(fp)[:16]}"


def generate_drive(scenario: str | ReferencePath, *, sensor: str = "automotive", truth: str = "kinematic",
                   duration: float | None = None, seed: int = 0, unit_seed: int | None = None,
                   power_up: int | None = None, sensor_overrides: dict | None = None, ppr: int = 200,
                   cache=None, vehicle: _vehicle.VehicleConfig | None = None, physics_hz: float = 1000.0,
                   temperature: TemperatureProfile | None = None,
                   encoder: _encoder.EncoderSpec | None = None, radius_spread: float = RADIUS_SPREAD,
                   pose=None) -> Drive:
    """Generate one synthetic drive in memory (module docstring: stages and seeds).

    ``power_up``: the power cycle of the unit (default ``seeds.default_power_up(scenario, seed)``);
    ``temperature``: the nominal profile and its per-drive spread (:class:`TemperatureProfile`;
    ``TemperatureProfile(...).pinned()`` for exactly that profile); None: the scenario's own
    ``[temperature]`` table where it has one, else :data:`DEFAULT_TEMPERATURE`; ``radius_spread``: the
    1-sigma fraction of the drive's rolling-radius error (:data:`RADIUS_SPREAD`): the encoder assumes
    the car's measured rolling radius, the tyre rolls on ``radius / (1 + error)`` that day (drawn per
    drive and power-up, ``seeds.rolling_radius_rng``; 0 draws nothing). An ``encoder`` passed in is
    taken as it is, radius included. ``pose``: the chassis's height and tilt along a trajectory file's
    path (:class:`accelcal.sim.vehicle.pose.BodyPose`, :mod:`accelcal.sim.trajectory`), None for a level car."""
    seed = _check_seed(seed, "seed")
    unit_seed = seed if unit_seed is None else _check_seed(unit_seed, "unit_seed")
    if power_up is not None:
        power_up = _check_seed(power_up, "power_up")
    if temperature is not None and not isinstance(temperature, TemperatureProfile):
        raise BadInput(f"temperature must be a TemperatureProfile, got {type(temperature).__name__}",
                       field="temperature")
    if truth not in TRUTH_MODES:
        raise BadInput(f"truth mode {truth!r} is not one of {', '.join(TRUTH_MODES)}", field="--truth")
    if duration is not None and not (isinstance(duration, (int, float)) and math.isfinite(duration)
                                     and duration > 0):
        raise BadInput(f"duration {duration!r} must be a positive number of seconds", field="--duration")
    if duration is not None:
        check_memory(duration, physics_hz)
    veh = _vehicle.load(vehicle)
    if (isinstance(radius_spread, bool) or not isinstance(radius_spread, (int, float))
            or not 0.0 <= radius_spread <= MAX_RADIUS_SPREAD):
        raise BadInput(f"must be a fraction in [0, {MAX_RADIUS_SPREAD:g}] (1 sigma), got {radius_spread!r}",
                       field="--radius-spread")
    enc = encoder or _encoder.EncoderSpec(ppr=ppr, radius=veh.params.wheel_radius)
    enc.validate()
    spec = spec_file.load_spec(sensor, sensor_overrides)
    ref = resolve_reference(scenario, seed=seed, duration=duration, cache=cache)
    tr = truth_for(ref, truth, physics_hz=physics_hz, vehicle=veh, cache=cache, pose=pose)

    ref_meta = ref.meta if isinstance(ref.meta, dict) else {}
    scenario_name = str(ref_meta.get("scenario", scenario if isinstance(scenario, str) else "custom"))
    name = drive_key(scenario_name, ref)
    if power_up is None:
        power_up = _seeds.default_power_up(name, seed)
    unit = _sensor_unit.unit_for(spec, unit_seed, power_up)
    radius_error = 0.0
    if encoder is None and radius_spread > 0:
        # the wheel's true rolling radius is the simulator's; the encoder's distance uses the radius the
        # car's software assumes, off by this fraction on the day (a distance and acceleration scale error)
        radius_error = float(radius_spread * _seeds.rolling_radius_rng(name, seed, power_up).standard_normal())
        enc = replace(enc, radius=veh.params.wheel_radius * (1.0 + radius_error))
    if temperature is None:
        table = ref_meta.get("temperature")
        temperature = TemperatureProfile.from_dict(table) if isinstance(table, dict) else DEFAULT_TEMPERATURE
    prof = temperature.draw(_seeds.temperature_rng(unit_seed, name, seed, power_up),
                            _seeds.ambient_rng(unit_seed, power_up))
    temp = _thermal.warmup_profile(tr.t, prof.start_c, prof.end_c, prof.tau_s)
    out = _sensor.simulate(unit, tr.f, temp, tr.physics_hz, _seeds.noise_rng(unit_seed, name, seed, power_up),
                           speed=tr.v)
    idx = np.asarray(out.idx)
    a_band = _sensor.band_limit(spec, tr.a_kin, tr.physics_hz)
    n_counts, a_enc = _encoder.simulate(tr.wheel_angle[idx], out.fs_out, enc)

    cols: dict[str, np.ndarray] = {"t": tr.t[idx]}
    for prefix, arr in (("f_true", tr.f), ("a_kin", tr.a_kin), ("w_true", tr.w)):
        for j, a in enumerate("xyz"):
            cols[f"{prefix}_{a}"] = arr[idx, j]
    for prefix, arr in (("f_band", out.f_band), ("a_band", a_band)):
        for j, a in enumerate("xyz"):
            cols[f"{prefix}_{a}"] = arr[:, j]
    for j, a in enumerate("xyz"):
        cols[a] = tr.pos[idx, j]
    for j, a in enumerate(("qw", "qx", "qy", "qz")):
        cols[a] = tr.quat[idx, j]
    cols["v"] = tr.v[idx]
    cols["enc_counts"] = n_counts
    cols["a_enc"] = a_enc
    for j, a in enumerate("xyz"):
        cols[f"a_raw_{a}"] = out.a_raw[:, j]
    if unit.gyro is not None:
        w_raw = _sensor.simulate_gyro(unit, tr.w, tr.f, temp, tr.physics_hz,
                                      _seeds.gyro_noise_rng(unit_seed, name, seed, power_up))
        for j, a in enumerate("xyz"):
            cols[f"w_raw_{a}"] = w_raw[:, j]
    cols["temp"] = _thermal.read_temperature(spec.temp_sensor, unit.temp_offset_c, out.temp, out.fs_out,
                                             _seeds.temp_sensor_noise_rng(unit_seed, name, seed, power_up))
    cols["temp_true"] = out.temp
    cols["steer"] = tr.steer[idx]
    if "slip" in tr.extra:
        cols["slip"] = tr.extra["slip"][idx]
    if "grade" in tr.extra:
        cols["grade"] = tr.extra["grade"][idx]

    meta = {
        "schema_version": SCHEMA_VERSION, "source": "sim", "software_version": __version__,
        "scenario": scenario_name, "drive_key": name, "seed": seed, "unit_seed": unit_seed, "power_up": power_up,
        "seeds": _seeds.record(unit_seed, name, seed, power_up), "duration": float(tr.t[-1]),
        "vehicle": veh.meta(), "truth_mode": truth, "physics_hz": float(tr.physics_hz),
        "odr_hz": float(out.fs_out), "sensor": unit.to_dict(),
        "temperature": {"kind": "warmup", "start_c": prof.start_c, "end_c": prof.end_c, "tau_s": prof.tau_s,
                        "nominal": temperature.to_dict(), "reading": {"column": "temp", "truth": "temp_true",
                        "offset_c": unit.temp_offset_c, "spec": spec.to_dict()["temp_sensor"]}},
        "encoder": {**enc.to_dict(), **_encoder.error_summary(a_enc, cols["a_kin_x"], cols["t"]),
                    "true_radius": float(veh.params.wheel_radius), "radius_error": radius_error,
                    "radius_spread": float(radius_spread if encoder is None else 0.0),
                    "reference": "a_kin_x (sensor-frame longitudinal kinematic acceleration)"},
        "tracking": tr.tracking, "reference_sha256": reference_hash(ref),
        "reference": {k: v for k, v in ref_meta.items() if k not in ("traffic", "road", "events", "surface")},
    }
    meta["attitude"] = _attitude.attitude_summary(
        np.column_stack([cols[f"f_true_{a}"] for a in "xyz"]), np.column_stack([cols[f"a_kin_{a}"] for a in "xyz"]),
        tr.quat[idx], -float(veh.model.opt.gravity[2]))
    if out.rectification is not None:
        meta["rectification"] = out.rectification
    if tr.surface:
        meta["surface"] = {"spec": ref_meta.get("surface"), "stats": tr.surface}
    for k in ("traffic", "road", "events"):
        if k in ref_meta:
            meta[k] = ref_meta[k]
    meta = json.loads(json.dumps(meta, sort_keys=True, allow_nan=False, default=json_default))
    return Drive(cols, meta).validate(f"drive {meta['scenario']!r}")


def _check_seed(v, name: str) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
        raise BadInput(f"{name} must be a non-negative integer, got {v!r}", field=f"--{name.replace('_', '-')}")
    return int(v)


