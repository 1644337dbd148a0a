"""The scenario file schema: a TOML table validated once into a frozen :class:`ScenarioSpec`.

A scenario names either a highway-env environment (``env_id``) and how its ego
vehicle is driven, or a canonical manoeuvre (``manoeuvre``, built by
:func:`accelcal.sim.path.manoeuvres.build`). Everything downstream trusts the spec; finding
and reading the files is :mod:`accelcal.sim.path.scenario`.

File format (every key optional unless marked)::

    description = "one line shown by `accelcal scenarios`"     # required
    env_id = "highway-v0"      # highway-env id; absent for a canonical manoeuvre
    manoeuvre = "skidpad"      # canonical manoeuvre kind; absent for highway-env
    duration = 60.0            # s, default drive length (> 0)
    seed = 0                   # default seed
    rate_hz = 15               # highway-env simulation == policy frequency (>= 15)
    max_retries = 5            # an ego crash retries with seed + 1, at most this often
    smoothing_s = 0.25         # time scale of the C2 smoothing spline (accelcal.sim.path.smoothing)

    [traffic]                  # highway-env only
    density = 1.5              # -> config "vehicles_density"
    vehicles = 25              # -> "vehicles_count" / "other_vehicles" / "initial_vehicle_count"
    collisions = "ego"         # "ego": only the ego checks collisions (faster) | "all"

    [ego]                      # highway-env only
    policy = "idm"             # "idm" (self-driving IDM/MOBIL) | "script" | "continuous"
    style = "normal"           # driver style: "calm" | "normal" | "aggressive" (accelcal.sim.path.ego.STYLES)
    target_speed = 28.0        # idm: desired speed, m/s
    politeness = 0.0           # idm: MOBIL politeness
    lane_change = true         # idm: MOBIL lane changes on/off
    destination = "o1"         # idm/continuous: route destination node of the road network
    actions = [[2.0, "FASTER"], [6.0, "LANE_LEFT"]]   # script: (time s, meta-action) events
    target_speeds = [20.0, 25.0, 30.0]                # script: DiscreteMetaAction speed set, m/s
    speed_profile = [[0.0, 8.0], [4.0, 0.0]]          # continuous: (time s, target speed m/s)
    accel_limits = [-4.0, 3.0] # continuous: m/s^2
    speed_gain = 1.5           # continuous: 1/s, speed tracking gain
    lane_changes = [[3.0, "right"]]                   # continuous: (time s, "left"/"right") lane changes
    max_braking_imposed = 2.0  # idm: MOBIL safety limit on the new follower's braking, m/s^2

    [config]                   # highway-env config overrides, checked against the env's defaults

    [params]                   # canonical manoeuvres: passed to accelcal.sim.path.manoeuvres.build

    [road]                     # both kinds: the road surface (accelcal.sim.path.road); absent = flat and level
    grade = [[0.0, 0.0], [200.0, 0.04]]   # (distance m along the path, grade rise/run), |grade| <= 0.3;
                               # distances >= 0 strictly increasing; C2 smootherstep between rows,
                               # constant outside; one row = a constant grade
    bank = [[0.0, 0.0], [150.0, 3.0]]     # (distance m, bank angle deg), |bank| <= 15; positive: the road
                               # rises to the LEFT of travel (a left-hand curve's banking)
    roughness = "C"            # ISO 8608 class "A".."E" (Gd(n0) = 16e-6 .. 4096e-6 m^3)
    gd_n0 = 256e-6             # explicit Gd(n0) m^3 (>= 0), overrides the class
    waviness = 2.0             # ISO 8608 waviness w (0 < w <= 4)
"""
from __future__ import annotations

import hashlib
import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from accelcal.core.errors import BadInput, did_you_mean
from accelcal.sim.path import manoeuvres
from accelcal.sim.path.ego import DEFAULT_STYLE, STYLES
from accelcal.sim.path.highway_adapter import VEHICLE_COUNT_KEYS, env_registry
from accelcal.sim.path.road import ISO8608, RoadSpec

POLICIES = ("idm", "script", "continuous")
META_ACTIONS = ("LANE_LEFT", "IDLE", "LANE_RIGHT", "FASTER", "SLOWER")
#: Config keys accelcal.sim.path.highway_adapter.make_env owns (set from rate_hz / the ego policy).
RESERVED_CONFIG = ("simulation_frequency", "policy_frequency", "observation", "action",
                   "manual_control", "offscreen_rendering", "real_time_rendering", "render_agent")


@dataclass(frozen=True)
class TrafficSpec:
    density: float | None = None
    vehicles: int | None = None
    collisions: str = "all"


@dataclass(frozen=True)
class EgoSpec:
    policy: str = "idm"
    style: str = DEFAULT_STYLE
    target_speed: float | None = None
    politeness: float | None = None
    lane_change: bool = True
    destination: str | None = None
    actions: tuple[tuple[float, str], ...] = ()
    target_speeds: tuple[float, ...] | None = None
    speed_profile: tuple[tuple[float, float], ...] = ()
    accel_limits: tuple[float, float] = (-5.0, 4.0)
    speed_gain: float = 1.5
    lane_changes: tuple[tuple[float, str], ...] = ()
    max_braking_imposed: float | None = None


@dataclass(frozen=True)
class ScenarioSpec:
    """A validated scenario. ``env_id`` xor ``manoeuvre`` is set."""

    name: str
    description: str
    env_id: str | None = None
    manoeuvre: str | None = None
    params: dict = field(default_factory=dict)
    duration: float = 30.0
    seed: int = 0
    rate_hz: int = 15
    max_retries: int = 5
    smoothing_s: float = 0.25
    traffic: TrafficSpec = field(default_factory=TrafficSpec)
    ego: EgoSpec = field(default_factory=EgoSpec)
    config: dict = field(default_factory=dict)
    path: str | None = None
    #: sha256 of the scenario file bytes (or of the canonical spec for in-code specs).
    fingerprint: str = ""
    #: The road surface ([road]; flat and level by default).
    road: RoadSpec = field(default_factory=RoadSpec)
    #: The sensor's temperature profile in this scenario ([temperature], :func:`parse_temperature`;
    #: empty: the pipeline's default warm-up).
    temperature: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        d = asdict(self)
        d.pop("fingerprint")
        d.pop("path")
        # a flat road is left out, so the canonical form (and fingerprint) of a spec without [road] is
        # what it was before the table existed
        d.pop("road")
        if not self.road.is_flat:
            d["road"] = self.road.to_dict()
        if not self.temperature:
            d.pop("temperature")
        return d

    def summary(self) -> dict:
        return {"name": self.name, "env_id": self.env_id, "description": self.description,
                "manoeuvre": self.manoeuvre, "duration": self.duration, "seed": self.seed,
                "policy": self.ego.policy if self.env_id else None, "path": self.path}


# -- validation ---------------------------------------------------------------
_TOP = {"description", "env_id", "manoeuvre", "duration", "seed", "rate_hz", "max_retries",
        "smoothing_s", "traffic", "ego", "config", "params", "road", "temperature"}
#: [temperature]: the keys of :class:`accelcal.sim.pipeline.TemperatureProfile`
_TEMPERATURE = ("start_c", "end_c", "tau_s", "start_spread_c", "rise_spread", "tau_spread", "ambient_spread_c")
_TRAFFIC = {"density", "vehicles", "collisions"}
_ROAD = {"grade", "bank", "roughness", "gd_n0", "waviness"}
#: Largest |grade| (rise/run) and |bank| (deg) a [road] table may ask for: 30 % is beyond the steepest public
#: roads (about 35 % at the very extreme), 15 deg beyond motorway banking (a few degrees).
MAX_GRADE, MAX_BANK_DEG = 0.3, 15.0
MAX_WAVINESS = 4.0
_EGO = {"policy", "style", "target_speed", "politeness", "lane_change", "destination", "actions",
        "target_speeds", "speed_profile", "accel_limits", "speed_gain", "lane_changes", "max_braking_imposed"}


class _Checker:
    def __init__(self, source: str):
        self.source = source

    def fail(self, key: str, msg: str):
        raise BadInput(msg, source=self.source, field=f"key {key!r}")

    def unknown(self, table: dict, allowed: set, prefix: str = ""):
        for k in table:
            if k not in allowed:
                self.fail(prefix + k, f"unknown key (allowed: {', '.join(sorted(allowed))})")

    def number(self, key: str, v, *, positive=False, nonneg=False, lo=None) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(key, f"expected a number, got {type(v).__name__} {v!r}")
        v = float(v)
        if not math.isfinite(v):
            self.fail(key, f"must be finite, got {v!r}")
        if positive and v <= 0:
            self.fail(key, f"must be > 0, got {v!r}")
        if nonneg and v < 0:
            self.fail(key, f"must be >= 0, got {v!r}")
        if lo is not None and v < lo:
            self.fail(key, f"must be >= {lo}, got {v!r}")
        return v

    def integer(self, key: str, v, *, lo=None) -> int:
        if isinstance(v, bool) or not isinstance(v, int):
            self.fail(key, f"expected an integer, got {type(v).__name__} {v!r}")
        if lo is not None and v < lo:
            self.fail(key, f"must be >= {lo}, got {v!r}")
        return int(v)

    def string(self, key: str, v) -> str:
        if not isinstance(v, str):
            self.fail(key, f"expected a string, got {type(v).__name__} {v!r}")
        return v

    def boolean(self, key: str, v) -> bool:
        if not isinstance(v, bool):
            self.fail(key, f"expected true or false, got {type(v).__name__} {v!r}")
        return v

    def table(self, key: str, v) -> dict:
        if not isinstance(v, dict):
            self.fail(key, f"expected a table, got {type(v).__name__} {v!r}")
        return v

    def pairs(self, key: str, v, second, *, what: str = "time", strict: bool = False) -> tuple:
        """A list of ``[what, value]`` rows, ``what`` >= 0 non-decreasing (``strict``: increasing),
        each value checked by ``second(key, value)``."""
        if not isinstance(v, list):
            self.fail(key, f"expected a list of [{what}, value] pairs, got {type(v).__name__} {v!r}")
        out, last = [], -math.inf
        plural = "times" if what == "time" else "distances"
        for i, p in enumerate(v):
            if not isinstance(p, list) or len(p) != 2:
                self.fail(f"{key}[{i}]", f"expected a [{what}, value] pair, got {p!r}")
            t = self.number(f"{key}[{i}][0]", p[0], nonneg=True)
            if t < last or (strict and t == last):
                order = "strictly increasing" if strict else "non-decreasing"
                self.fail(f"{key}[{i}][0]", f"{plural} must be {order} ({t!r} after {last!r})")
            last = t
            out.append((t, second(f"{key}[{i}][1]", p[1])))
        return tuple(out)


def parse_scenario(data: dict, *, name: str, source: str, fingerprint: str = "") -> ScenarioSpec:
    """Validate a parsed TOML table into a :class:`ScenarioSpec` (raises :class:`BadInput`)."""
    c = _Checker(source)
    c.unknown(data, _TOP)
    if "description" not in data:
        c.fail("description", "is required (one line shown by `accelcal scenarios`)")
    description = c.string("description", data["description"])
    env_id = data.get("env_id")
    manoeuvre = data.get("manoeuvre")
    if env_id is not None:
        env_id = c.string("env_id", env_id)
    if manoeuvre is not None:
        manoeuvre = c.string("manoeuvre", manoeuvre)
    if (env_id is None) == (manoeuvre is None):
        c.fail("env_id", "set exactly one of 'env_id' (a highway-env environment) or 'manoeuvre'")
    kw: dict[str, Any] = {}
    if "duration" in data:
        kw["duration"] = c.number("duration", data["duration"], positive=True)
    if "seed" in data:
        kw["seed"] = c.integer("seed", data["seed"], lo=0)
    if "max_retries" in data:
        kw["max_retries"] = c.integer("max_retries", data["max_retries"], lo=0)
    if "road" in data:
        kw["road"] = parse_road(c, data["road"])
    if "temperature" in data:
        kw["temperature"] = parse_temperature(c, data["temperature"])
    if manoeuvre is not None:
        for k in ("traffic", "ego", "config", "rate_hz", "smoothing_s"):
            if k in data:
                c.fail(k, "only applies to highway-env scenarios (this file sets 'manoeuvre')")
        if manoeuvre not in manoeuvres.KINDS:
            c.fail("manoeuvre", f"unknown manoeuvre {manoeuvre!r} (known: {', '.join(manoeuvres.KINDS)})")
        params = c.table("params", data.get("params", {}))
        return ScenarioSpec(name=name, description=description, manoeuvre=manoeuvre, params=dict(params),
                            path=source, fingerprint=fingerprint, **kw)

    if "params" in data:
        c.fail("params", "only applies to canonical manoeuvres (this file sets 'env_id')")
    registry = env_registry()
    known = sorted(registry)
    if env_id not in known:
        c.fail("env_id", f"highway-env has no environment {env_id!r} (known: {', '.join(known)})")
    if "rate_hz" in data:
        kw["rate_hz"] = c.integer("rate_hz", data["rate_hz"], lo=15)
    if "smoothing_s" in data:
        kw["smoothing_s"] = c.number("smoothing_s", data["smoothing_s"], positive=True)
    defaults = registry[env_id]

    tr = c.table("traffic", data.get("traffic", {}))
    c.unknown(tr, _TRAFFIC, "traffic.")
    tkw: dict[str, Any] = {}
    if "density" in tr:
        if "vehicles_density" not in defaults:
            c.fail("traffic.density", f"{env_id} has no traffic density setting")
        tkw["density"] = c.number("traffic.density", tr["density"], positive=True)
    if "vehicles" in tr:
        if not any(k in defaults for k in VEHICLE_COUNT_KEYS):
            c.fail("traffic.vehicles", f"{env_id} has no vehicle count setting")
        tkw["vehicles"] = c.integer("traffic.vehicles", tr["vehicles"], lo=0)
    if "collisions" in tr:
        v = c.string("traffic.collisions", tr["collisions"])
        if v not in ("ego", "all"):
            c.fail("traffic.collisions", f"expected 'ego' or 'all', got {v!r}")
        tkw["collisions"] = v

    eg = c.table("ego", data.get("ego", {}))
    c.unknown(eg, _EGO, "ego.")
    ekw: dict[str, Any] = {}
    policy = c.string("ego.policy", eg.get("policy", "idm"))
    if policy not in POLICIES:
        c.fail("ego.policy", f"unknown policy {policy!r} (known: {', '.join(POLICIES)})")
    ekw["policy"] = policy
    if "style" in eg:
        ekw["style"] = check_style(eg["style"], source=source, field="key 'ego.style'")
    only = {"target_speed": ("idm",), "politeness": ("idm",), "lane_change": ("idm",),
            "destination": ("idm", "continuous"), "actions": ("script",), "target_speeds": ("script",),
            "speed_profile": ("continuous",), "accel_limits": ("continuous",), "speed_gain": ("continuous",),
            "lane_changes": ("continuous",), "max_braking_imposed": ("idm",)}
    for k, pols in only.items():
        if k in eg and policy not in pols:
            c.fail(f"ego.{k}", f"does not apply to policy {policy!r} (only to {', '.join(pols)})")
    if "target_speed" in eg:
        ekw["target_speed"] = c.number("ego.target_speed", eg["target_speed"], nonneg=True)
    if "politeness" in eg:
        ekw["politeness"] = c.number("ego.politeness", eg["politeness"], nonneg=True)
    if "lane_change" in eg:
        ekw["lane_change"] = c.boolean("ego.lane_change", eg["lane_change"])
    if "destination" in eg:
        ekw["destination"] = c.string("ego.destination", eg["destination"])
    if "actions" in eg:
        def label(key, v):
            v = c.string(key, v)
            if v not in META_ACTIONS:
                c.fail(key, f"unknown meta-action {v!r} (known: {', '.join(META_ACTIONS)})")
            return v
        ekw["actions"] = c.pairs("ego.actions", eg["actions"], label)
    if "target_speeds" in eg:
        ts = eg["target_speeds"]
        if not isinstance(ts, list) or len(ts) < 1:
            c.fail("ego.target_speeds", f"expected a non-empty list of speeds, got {ts!r}")
        vals = tuple(c.number(f"ego.target_speeds[{i}]", v, nonneg=True) for i, v in enumerate(ts))
        if any(b <= a for a, b in zip(vals, vals[1:])):
            c.fail("ego.target_speeds", "must be strictly increasing")
        ekw["target_speeds"] = vals
    if "speed_profile" in eg:
        ekw["speed_profile"] = c.pairs("ego.speed_profile", eg["speed_profile"],
                                       lambda k, v: c.number(k, v, nonneg=True))
    if "accel_limits" in eg:
        al = eg["accel_limits"]
        if not isinstance(al, list) or len(al) != 2:
            c.fail("ego.accel_limits", f"expected [braking (< 0), acceleration (> 0)], got {al!r}")
        lo = c.number("ego.accel_limits[0]", al[0])
        hi = c.number("ego.accel_limits[1]", al[1])
        if not lo < 0 < hi:
            c.fail("ego.accel_limits", f"expected braking < 0 < acceleration, got {al!r}")
        ekw["accel_limits"] = (lo, hi)
    if "max_braking_imposed" in eg:
        ekw["max_braking_imposed"] = c.number("ego.max_braking_imposed", eg["max_braking_imposed"], positive=True)
    if "lane_changes" in eg:
        def side(key, v):
            v = c.string(key, v)
            if v not in ("left", "right"):
                c.fail(key, f"expected 'left' or 'right', got {v!r}")
            return v
        ekw["lane_changes"] = c.pairs("ego.lane_changes", eg["lane_changes"], side)
    if "speed_gain" in eg:
        ekw["speed_gain"] = c.number("ego.speed_gain", eg["speed_gain"], positive=True)
    if policy == "continuous" and "speed_profile" not in ekw:
        c.fail("ego.speed_profile", "is required for policy 'continuous'")

    cfg = c.table("config", data.get("config", {}))
    for k, v in cfg.items():
        if k in RESERVED_CONFIG:
            c.fail(f"config.{k}", "is set by accelcal (rate_hz / the ego policy); remove it")
        if k not in defaults:
            c.fail(f"config.{k}", f"{env_id} has no config key {k!r}")
        _check_like(c, f"config.{k}", v, defaults[k])
        if k in POSITIVE_CONFIG and not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
            c.fail(f"config.{k}", f"is {v!r}; a road needs at least 1 (highway-env fails deep inside otherwise)")
    return ScenarioSpec(name=name, description=description, env_id=env_id, traffic=TrafficSpec(**tkw),
                        ego=EgoSpec(**ekw), config=dict(cfg), path=source, fingerprint=fingerprint, **kw)


def parse_temperature(c: _Checker, table) -> dict:
    """The ``[temperature]`` table: the die's warm-up in this scenario and its spreads, the keys of
    :class:`accelcal.sim.pipeline.TemperatureProfile` (``start_c``/``end_c`` degC in [-60, 150],
    ``tau_s`` > 0 s, ``start_spread_c`` and ``ambient_spread_c`` >= 0 degC, ``rise_spread`` and
    ``tau_spread`` fractions in [0, 1)); a key left out takes the profile's default."""
    t = c.table("temperature", table)
    c.unknown(t, set(_TEMPERATURE), "temperature.")
    out = {}
    for k in _TEMPERATURE:
        if k not in t:
            continue
        key = f"temperature.{k}"
        v = c.number(key, t[k], positive=k == "tau_s", nonneg=k.endswith("spread_c") or k.endswith("_spread"))
        if k in ("start_c", "end_c") and not -60.0 <= v <= 150.0:
            c.fail(key, f"must lie in [-60, 150] degC, got {v!r}")
        if k in ("rise_spread", "tau_spread") and not v < 1.0:
            c.fail(key, f"must be a fraction below 1, got {v!r}")
        out[k] = v
    return out


def parse_road(c: _Checker, table) -> RoadSpec:
    """The ``[road]`` table (see the file format above) into a :class:`~accelcal.sim.path.road.RoadSpec`."""
    t = c.table("road", table)
    c.unknown(t, _ROAD, "road.")
    kw: dict[str, Any] = {}

    def rows(key: str, limit: float, unit: str) -> tuple:
        def value(k, x):
            x = c.number(k, x)
            if abs(x) > limit:
                c.fail(k, f"|value| must be <= {limit} {unit}, got {x!r}")
            return x
        return c.pairs(key, t[key.removeprefix("road.")], value, what="distance m", strict=True)

    if "grade" in t:
        kw["grade"] = rows("road.grade", MAX_GRADE, "(rise/run)")
    if "bank" in t:
        kw["bank"] = rows("road.bank", MAX_BANK_DEG, "deg")
    if "roughness" in t:
        r = t["roughness"]
        if not isinstance(r, str) or r not in ISO8608:
            c.fail("road.roughness", f"unknown ISO 8608 road class {r!r}{did_you_mean(str(r).upper(), ISO8608, given=str(r))}"
                                     f" (known: {', '.join(ISO8608)})")
        kw["roughness"] = r
    if "gd_n0" in t:
        kw["gd_n0"] = c.number("road.gd_n0", t["gd_n0"], nonneg=True)
    if "waviness" in t:
        w = c.number("road.waviness", t["waviness"], positive=True)
        if w > MAX_WAVINESS:
            c.fail("road.waviness", f"must be <= {MAX_WAVINESS} (ISO 8608: w = 2), got {w!r}")
        kw["waviness"] = w
    return RoadSpec(**kw)


def check_style(style, *, source: str | None = None, field: str = "--driver") -> str:
    """A driver style name of :data:`accelcal.sim.path.ego.STYLES` (raises :class:`BadInput` naming ``field``)."""
    if not isinstance(style, str) or style not in STYLES:
        raise BadInput(f"unknown driver style {style!r}{did_you_mean(style, STYLES)} (known: {', '.join(STYLES)})",
                       source=source, field=field)
    return style


def with_style(spec: ScenarioSpec, style: str) -> ScenarioSpec:
    """``spec`` driven in another driver style (a highway-env scenario; ``--driver`` of `accelcal drive`).

    The fingerprint (cache key of the reference path) then covers the style too."""
    style = check_style(style)
    if spec.env_id is None:
        raise BadInput(f"applies to highway-env scenarios; {spec.name!r} is the canonical manoeuvre "
                       f"{spec.manoeuvre!r}", field="--driver")
    if style == spec.ego.style:
        return spec
    fp = hashlib.sha256(f"{spec.fingerprint}|style={style}".encode()).hexdigest() if spec.fingerprint else ""
    return replace(spec, ego=replace(spec.ego, style=style), fingerprint=fp)


#: config keys that count something the road cannot do without
POSITIVE_CONFIG = ("lanes_count",)


def _check_like(c: _Checker, key: str, value, default) -> None:
    """A config override must have the type of highway-env's default value."""
    if default is None:
        return
    if isinstance(default, bool):
        c.boolean(key, value)
    elif isinstance(default, int) and not isinstance(value, float):
        c.integer(key, value)
    elif isinstance(default, (int, float)):
        c.number(key, value)
    elif isinstance(default, str):
        c.string(key, value)
    elif isinstance(default, (list, tuple)) and not isinstance(value, list):
        c.fail(key, f"expected a list like the default {default!r}, got {type(value).__name__} {value!r}")
    elif isinstance(default, dict) and not isinstance(value, dict):
        c.fail(key, f"expected a table like the default, got {type(value).__name__} {value!r}")
