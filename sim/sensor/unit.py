"""One manufactured sensor unit: the realized parameters of a part drawn from its spec.

:func:`draw_unit` realizes a unit from a :class:`~accelcal.sim.sensor.spec.SensorSpec`'s means
and 3-sigma spreads (``N(mean, (spread/3)^2)``); :func:`power_up` redraws only what changes at a
power-up (the turn-on bias); :func:`unit_for` is unit ``unit_seed`` at power cycle ``power_up``
on the seed tree of :mod:`accelcal.sim.seeds`, what every caller builds. :class:`SensorUnit`
holds the realized parameters in SI (m/s^2, 1, rad, s, K) and round-trips through a drive's
``meta["sensor"]`` (:meth:`SensorUnit.to_dict`, :meth:`SensorUnit.from_dict`), so the
simulator's forward model and its oracle inverse (:mod:`accelcal.sim.sensor.chain`) can be rerun on a
saved drive. :class:`GyroUnit` is the same for the part's gyroscope (``SensorUnit.gyro``; drawn
by :func:`unit_for` on the gyro's own streams of the seed tree, ``None`` when the spec has none).
The temperature sensor's offset (``SensorUnit.temp_offset_c``, :func:`draw_temp_sensor`) is drawn
on its own stream too, so adding ``[temp_sensor]`` leaves every other realized parameter as it was.

The accelerometer's draw is a table, :data:`TERMS`: one :class:`Term` per realized parameter (its
SensorUnit fields and their SI units, the spec section that switches it, its random stream's
*name*, its distribution). Units come from the one table of :mod:`accelcal.core.units`. Each
term draws on the stream its name keys (:func:`accelcal.sim.seeds.streams`): a new term is one
entry in :data:`TERMS` under a new name, plus its field of :class:`SensorUnit`, and moves no other
term's draw (``tests/test_named_streams.py``).
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field, fields

import numpy as np

from accelcal.core.errors import BadInput
from accelcal.core.units import G0, to_si

from accelcal.sim import seeds

from accelcal.sim.sensor import noise
from accelcal.sim.sensor.spec import SECTIONS, SIGMA_CONVENTIONS, SensorSpec
from accelcal.sim.sensor.spec_file import build_spec


def _rot_zyx(rpy: np.ndarray) -> np.ndarray:
    """Rotation sensor -> nominal frame from roll, pitch, yaw (rad): R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


#: random Fourier features per axis of the micro-nonlinearity (:func:`micro_nonlinearity`)
MICRO_FEATURES = 32



@dataclass(frozen=True, eq=False)
class GyroUnit:
    """Realized gyroscope parameters of one unit at one power-up (SI, arrays per axis x, y, z).

    bias, turn_on : rad/s;  scale : 1;  cross : 3x3 axes matrix of the gyro (it shares the
    package's mounting rotation, ``SensorUnit.mounting_rad``);  g_sens : rad/s per m/s^2 of
    specific force on the same axis;  tc_bias : rad/s/K;  tc_scale : 1/K;  n2 : two-sided white
    density (Allan N, rad/s/sqrt(Hz));  flicker_b : B (rad/s);  rw_k : K (rad/s/sqrt(s)).
    """

    bias: np.ndarray
    turn_on: np.ndarray
    scale: np.ndarray
    cross: np.ndarray
    g_sens: np.ndarray
    tc_bias: np.ndarray
    tc_scale: np.ndarray
    n2: np.ndarray
    flicker_b: np.ndarray
    rw_k: np.ndarray

    @property
    def total_bias(self) -> np.ndarray:
        return self.bias + self.turn_on

    def to_dict(self) -> dict:
        return {"realized": {k: np.asarray(getattr(self, k)).tolist() for k in _GYRO_ARRAYS},
                "units": {k: u for t in GYRO_TERMS for k, u in t.fields.items()}}

    @classmethod
    def from_dict(cls, d: dict) -> "GyroUnit":
        return cls(**_arrays(d, _GYRO_ARRAYS, {"cross": (3, 3)}, "meta['sensor']['gyro']"))


def _arrays(d, keys, shapes: dict, where: str) -> dict:
    """The ``realized`` arrays of a unit record, checked for presence, shape and finiteness."""
    r = d.get("realized") if isinstance(d, dict) else None
    if not isinstance(r, dict):
        raise BadInput("has no 'realized' table", source=where)
    vals = {}
    for k in keys:
        if k not in r and k in _OPTIONAL_ARRAYS:
            vals[k] = np.zeros(shapes.get(k, (3,)))
            continue
        if k not in r:
            raise BadInput(f"'realized.{k}' is missing", source=where)
        try:
            a = np.asarray(r[k], dtype=float).reshape(shapes.get(k, (3,)))
        except (TypeError, ValueError):
            raise BadInput(f"'realized.{k}' has the wrong shape or type", source=where) from None
        if not np.isfinite(a).all():
            raise BadInput(f"'realized.{k}' has a non-finite value", source=where)
        vals[k] = a
    return vals


@dataclass(frozen=True, eq=False)
class SensorUnit:
    """Realized parameters of one unit at one power-up (SI units; arrays per axis x, y, z).

    bias, turn_on : m/s^2;  scale : 1 (fractional error);  k2 : 1/(m/s^2);  k3 : 1/(m/s^2)^2;
    cross : 3x3 sensing-axes matrix T;  mounting_rad : roll, pitch, yaw;  tc_bias : m/s^2/K;
    tc_scale : 1/K;  n2 : two-sided white density m/s^2/sqrt(Hz) (= Allan N);  gm_sigma : m/s^2;
    gm_tau : s;  flicker_b : m/s^2 (B);  rw_k : m/s^2/sqrt(s) (K);  vib_psd : one-sided (m/s^2)^2/Hz;
    order_amp : (n_orders, 3) m/s^2. Terms switched off in the spec are realized as zeros.
    gyro : the gyroscope's :class:`GyroUnit` (``None``: none drawn, or the part has none).
    temp_offset_c : the temperature sensor's offset, degC (reading - die temperature at rest;
    ``[temp_sensor]``; 0 when none drawn).
    """

    spec: SensorSpec
    bias: np.ndarray
    turn_on: np.ndarray
    scale: np.ndarray
    k2: np.ndarray
    k3: np.ndarray
    cross: np.ndarray
    mounting_rad: np.ndarray
    tc_bias: np.ndarray
    tc_scale: np.ndarray
    n2: np.ndarray
    gm_sigma: np.ndarray
    gm_tau: np.ndarray
    flicker_b: np.ndarray
    rw_k: np.ndarray
    vib_psd: np.ndarray
    order_amp: np.ndarray
    tc_bias2: np.ndarray = field(default_factory=lambda: np.zeros(3))     # m/s^2/K^2
    tc_scale2: np.ndarray = field(default_factory=lambda: np.zeros(3))    # 1/K^2
    hyst: np.ndarray = field(default_factory=lambda: np.zeros(3))         # m/s^2, loop height
    vre: np.ndarray = field(default_factory=lambda: np.zeros(3))          # 1/(m/s^2): shift per power
    k_ip: np.ndarray = field(default_factory=lambda: np.zeros(3))         # 1/(m/s^2)
    k_io: np.ndarray = field(default_factory=lambda: np.zeros(3))         # 1/(m/s^2)
    micro_amp: np.ndarray = field(default_factory=lambda: np.zeros(3))    # m/s^2 RMS
    micro_freq: np.ndarray = field(default_factory=lambda: np.zeros((3, MICRO_FEATURES)))   # rad/(m/s^2)
    micro_phase: np.ndarray = field(default_factory=lambda: np.zeros((3, MICRO_FEATURES)))  # rad
    gyro: GyroUnit | None = None
    temp_offset_c: float = 0.0

    @property
    def C(self) -> np.ndarray:
        """Nominal frame -> sensed axes: ``u = C f``, ``C = T R_mount^T``."""
        return self.cross @ _rot_zyx(self.mounting_rad).T

    @property
    def C_gyro(self) -> np.ndarray:
        """Nominal frame -> the gyro's sensed axes: ``T_gyro R_mount^T`` (the same package mounting)."""
        return self.gyro.cross @ _rot_zyx(self.mounting_rad).T

    @property
    def total_bias(self) -> np.ndarray:
        return self.bias + self.turn_on

    def to_dict(self) -> dict:
        """JSON-able: the spec (TOML-shaped) and the realized SI parameters (drive meta["sensor"])."""
        return {"name": self.spec.name, "spec": self.spec.to_dict(), "spec_source": self.spec.source,
                "realized": {k: np.asarray(getattr(self, k)).tolist() for k in _UNIT_ARRAYS},
                "units": {k: u for t in TERMS for k, u in t.fields.items()},
                **({"gyro": self.gyro.to_dict()} if self.gyro is not None else {}),
                "temp_sensor": {"realized": {"offset_c": float(self.temp_offset_c)}, "units": {"offset_c": "degC"}}}

    @classmethod
    def from_dict(cls, d: dict) -> "SensorUnit":
        where = "meta['sensor']"
        if not isinstance(d, dict) or "spec" not in d or "realized" not in d:
            raise BadInput("is not a sensor unit record (needs 'spec' and 'realized')", source=where)
        spec_d = d["spec"]
        if not isinstance(spec_d, dict):
            raise BadInput("'spec' is not a table", source=where)
        spec = build_spec(_legacy_spec(spec_d), d.get("spec_source", where))
        vals = _arrays(d, _UNIT_ARRAYS, {k: t.shape(k, spec) for t in TERMS for k in t.fields}, where)
        gyro = GyroUnit.from_dict(d["gyro"]) if "gyro" in d else None
        return cls(spec=spec, **vals, gyro=gyro, temp_offset_c=_temp_offset(d.get("temp_sensor")))


def _temp_offset(d) -> float:
    """The realized temperature-sensor offset of a unit record; 0 for a drive written before
    ``[temp_sensor]`` existed (its ``temp`` column is the die temperature)."""
    if d is None:
        return 0.0
    where = "meta['sensor']['temp_sensor']"
    r = d.get("realized") if isinstance(d, dict) else None
    v = r.get("offset_c") if isinstance(r, dict) else None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise BadInput(f"'realized.offset_c' must be a finite number, got {v!r}", source=where)
    return float(v)


def _legacy_spec(spec_d: dict) -> dict:
    """A spec table as drives written before ``quantization.mode`` store it: their boolean
    ``quantization.carry`` becomes the mode it meant, so such a drive's unit rebuilds as simulated."""
    spec_d = dict(spec_d)
    q = spec_d.get("quantization")
    if isinstance(q, dict) and "carry" in q and "mode" not in q:
        q = dict(q)
        carry = q.pop("carry")
        if not isinstance(carry, bool):
            raise BadInput(f"'quantization.carry' must be true or false, got {carry!r}", source="meta['sensor']")
        spec_d["quantization"] = {**q, "mode": "error-feedback" if carry else "round"}
    return spec_d


def _draw(rng: np.random.Generator, mean, spread3, k: float = 3.0) -> np.ndarray:
    """``N(mean, (spread / k)^2)``: ``k`` = 3 where the datasheet's +- limit is read as 3 sigma,
    1 where it is read as 1 sigma (the spec's ``sigma_convention``, :func:`spread_k`)."""
    return np.asarray(mean, dtype=float) + rng.standard_normal(len(mean)) * (np.asarray(spread3) / k)


def spread_k(spec: SensorSpec) -> float:
    """How many sigma a ``*_3sigma`` spread of ``spec`` is (its ``sigma_convention``)."""
    return SIGMA_CONVENTIONS[spec.sigma_convention]


def draw_unit(spec: SensorSpec, rng: np.random.Generator) -> SensorUnit:
    """Realize one unit of the part from the spec's means and 3-sigma spreads: every entry of
    :data:`TERMS`, each on its own named stream below ``rng`` (``seeds.streams(rng, "unit")``), so
    switching one term off, changing its spread or adding a term leaves the other draws unchanged.
    """
    return SensorUnit(spec=spec, **_realize(TERMS, spec, seeds.streams(rng, "unit")))


def _realize(terms, spec: SensorSpec, streams: seeds.Streams) -> dict[str, np.ndarray]:
    """Every field of ``terms`` realized for ``spec``, each term on its named stream (:class:`Term`)."""
    k = spread_k(spec)
    vals: dict[str, np.ndarray] = {}
    for term in terms:
        if term.section is None or getattr(spec, term.section).enabled:
            out = term.realize(spec, streams(term.stream) if term.stream else None, k)
        else:
            out = term.off(spec) if term.off else tuple(np.zeros(term.shape(f, spec)) for f in term.fields)
        vals.update(zip(term.fields, out))
    return vals


# -- the accelerometer's terms: one entry each ----------------------------------------------------
@dataclass(frozen=True)
class Term:
    """One realized term of :class:`SensorUnit` (module docstring; README "Where to add things").

    ``fields``: the SensorUnit fields it fills -> their SI unit (``meta["sensor"]["units"]``);
    ``section``: the spec section whose ``enabled`` switches it (off: zeros, or ``off(spec)``, and
    nothing drawn; None: always realized); ``stream``: its named random stream (:func:`accelcal.sim.seeds.streams`,
    draw ``"unit"``; None: nothing random); ``realize(spec, rng, k)``: one SI array per field, ``k``
    the spread's sigma count (:func:`spread_k`); ``optional``: drives written before the term existed
    lack it (read as zeros); ``shapes``: a field's shape when it is not (3,)."""

    fields: dict[str, str]
    section: str | None
    stream: str | None
    realize: Callable[[SensorSpec, np.random.Generator | None, float], tuple]
    off: Callable[[SensorSpec], tuple] | None = None
    optional: bool = False
    shapes: dict[str, tuple[int, ...]] = field(default_factory=dict)

    def shape(self, name: str, spec: SensorSpec | None = None) -> tuple[int, ...]:
        if name == "order_amp":                       # one row per engine order of the spec
            return (len(spec.vibration.orders) if spec is not None else 0, 3)
        return self.shapes.get(name, (3,))


def _unit_of(section: str, key: str) -> str:
    """The unit a spec key is written in (its schema entry)."""
    return next(f.metadata["unit"] for f in fields(SECTIONS[section]) if f.name == key)


def _normal(section: str, mean: str, spread: str, per_fs: int = 0):
    """``N(mean, (spread / k)^2)`` of two keys of ``section`` in SI (the one unit table,
    :mod:`accelcal.core.units`); ``per_fs``: over the full scale to that power (a ``*_pct_fs`` term:
    ``k_n FS^n = pct/100 FS``)."""
    unit = _unit_of(section, mean)

    def realize(spec, rng, k):
        sec = getattr(spec, section)
        x = to_si(_draw(rng, getattr(sec, mean), getattr(sec, spread), k), unit)
        return (x / (spec.output.range_g * G0) ** per_fs if per_fs else x,)
    return realize


def _fixed(section: str, key: str, convert=None):
    """A key's value in SI, nothing drawn (``convert``: applied first, e.g. the noise convention)."""
    unit = _unit_of(section, key)

    def realize(spec, rng, k):
        sec = getattr(spec, section)
        x = convert(sec) if convert else np.asarray(getattr(sec, key))
        return (to_si(x, unit, stepwise=True),)
    return realize


def _turn_on(spec, rng, k):
    return (to_si(rng.standard_normal(3) * np.asarray(spec.bias.turn_on_mg), "mg"),)


def _axes(spec, rng, k):
    m = spec.misalignment
    cross = np.array(m.matrix, dtype=float)
    cross[~np.eye(3, dtype=bool)] += rng.standard_normal(6) * (to_si(m.cross_axis_3sigma_pct, "%") / k)
    return (cross,)


def _order_amp(spec, rng, k):
    v = spec.vibration
    return (to_si(np.asarray(v.order_amp_mg, dtype=float).reshape(len(v.orders), 3), "mg"),)


_MICRO_SHAPES = {"micro_freq": (3, MICRO_FEATURES), "micro_phase": (3, MICRO_FEATURES)}

#: every realized term of the accelerometer, in the order of the drive record (``meta["sensor"]``).
#: A new term is one entry here (with a *new* stream name: it takes its own stream and moves no
#: other, :mod:`accelcal.sim.seeds`) and one field of :class:`SensorUnit`.
TERMS: tuple[Term, ...] = (
    Term({"bias": "m/s^2"}, "bias", "bias", _normal("bias", "offset_mg", "offset_3sigma_mg")),
    Term({"turn_on": "m/s^2"}, "bias", "turn_on", _turn_on),
    Term({"scale": "1"}, "scale", "scale", _normal("scale", "error_ppm", "error_3sigma_ppm")),
    Term({"k2": "1/(m/s^2)"}, "scale", "k2", _normal("scale", "quadratic_pct_fs", "quadratic_3sigma_pct_fs", 1)),
    Term({"k3": "1/(m/s^2)^2"}, "scale", "k3", _normal("scale", "cubic_pct_fs", "cubic_3sigma_pct_fs", 2)),
    Term({"cross": "1"}, "misalignment", "cross", _axes, off=lambda spec: (np.eye(3),), shapes={"cross": (3, 3)}),
    Term({"mounting_rad": "rad"}, "misalignment", "mounting",
         _normal("misalignment", "mounting_deg", "mounting_3sigma_deg")),
    Term({"tc_bias": "m/s^2/K"}, "temperature", "tc_bias",
         _normal("temperature", "bias_mg_per_k", "bias_3sigma_mg_per_k")),
    Term({"tc_scale": "1/K"}, "temperature", "tc_scale",
         _normal("temperature", "scale_ppm_per_k", "scale_3sigma_ppm_per_k")),
    Term({"n2": "m/s^2/sqrt(Hz) two-sided"}, "noise", None,
         _fixed("noise", "density_ug", lambda n: noise.two_sided_density(n.density_ug, n.convention))),
    Term({"gm_sigma": "m/s^2"}, "gauss_markov", None, _fixed("gauss_markov", "sigma_ug")),
    Term({"gm_tau": "s"}, None, None, lambda spec, rng, k: (np.asarray(spec.gauss_markov.tau_s, dtype=float),)),
    Term({"flicker_b": "m/s^2"}, "flicker", None, _fixed("flicker", "b_ug")),
    Term({"rw_k": "m/s^2/sqrt(s)"}, "random_walk", None, _fixed("random_walk", "k_ug_rts")),
    Term({"vib_psd": "(m/s^2)^2/Hz one-sided"}, "vibration", None, _fixed("vibration", "random_g2_hz")),
    Term({"order_amp": "m/s^2"}, "vibration", None, _order_amp),
    Term({"tc_bias2": "m/s^2/K^2"}, "temperature", "tc_bias2",
         _normal("temperature", "bias2_mg_per_k2", "bias2_3sigma_mg_per_k2"), optional=True),
    Term({"tc_scale2": "1/K^2"}, "temperature", "tc_scale2",
         _normal("temperature", "scale2_ppm_per_k2", "scale2_3sigma_ppm_per_k2"), optional=True),
    Term({"hyst": "m/s^2"}, "temperature", "hyst", _normal("temperature", "hysteresis_mg", "hysteresis_3sigma_mg"),
         optional=True),
    Term({"vre": "1/(m/s^2)"}, "rectification", "vre",
         _normal("rectification", "vre_ug_per_g2", "vre_3sigma_ug_per_g2"), optional=True),
    Term({"k_ip": "1/(m/s^2)"}, "scale", "k_ip", _normal("scale", "cross_ip_ug_per_g2", "cross_ip_3sigma_ug_per_g2"),
         optional=True),
    Term({"k_io": "1/(m/s^2)"}, "scale", "k_io", _normal("scale", "cross_io_ug_per_g2", "cross_io_3sigma_ug_per_g2"),
         optional=True),
    Term({"micro_amp": "m/s^2", "micro_freq": "rad/(m/s^2)", "micro_phase": "rad"}, "scale", "micro",
         lambda spec, rng, k: _draw_micro(rng, spec), optional=True, shapes=_MICRO_SHAPES),
)
#: the realized arrays of a drive record, and those a drive written before them lacks (read as zeros)
_UNIT_ARRAYS = tuple(k for t in TERMS for k in t.fields)
_OPTIONAL_ARRAYS = tuple(k for t in TERMS if t.optional for k in t.fields)


def _draw_micro(rng: np.random.Generator, spec: SensorSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One unit's micro-nonlinearity: per axis, the random Fourier features of a stationary Gaussian
    process with the squared-exponential kernel ``sigma^2 exp(-(u - u')^2 / (2 l^2))`` (Rahimi & Recht,
    "Random features for large-scale kernel machines", NIPS 2007, Alg. 1: frequencies ``N(0, 1/l^2)``,
    phases uniform in [0, 2 pi)). Returns (amplitude (3,), frequencies (3, K), phases (3, K)), SI."""
    sc = spec.scale
    ell = to_si(sc.micro_length_g, "g")
    freq = rng.standard_normal((3, MICRO_FEATURES)) / ell
    phase = rng.uniform(0.0, 2 * math.pi, (3, MICRO_FEATURES))
    return to_si(np.asarray(sc.micro_rms_ug, dtype=float), "ug", stepwise=True), freq, phase


def micro_nonlinearity(unit: SensorUnit, i: int, u: np.ndarray, derivative: bool = False) -> np.ndarray:
    """Axis ``i``'s micro-nonlinearity at sensed force ``u`` (m/s^2): ``a sqrt(2/K) sum_k cos(w_k u + p_k)``
    (its derivative in ``u`` with ``derivative``). Its variance over units is ``a^2`` at every ``u``."""
    a = unit.micro_amp[i]
    if not a:
        return np.zeros_like(u)
    w, p = unit.micro_freq[i], unit.micro_phase[i]
    arg = np.multiply.outer(u, w) + p
    c = math.sqrt(2.0 / len(w)) * a
    if derivative:
        return -c * (np.sin(arg) @ w)
    return c * np.cos(arg).sum(axis=-1)


def power_up(unit: SensorUnit, rng: np.random.Generator) -> SensorUnit:
    """The same unit after another power-up: only the turn-on bias is redrawn."""
    s = unit.spec
    r_turn = seeds.streams(rng, "power_up")("turn_on")
    turn = (to_si(r_turn.standard_normal(3) * np.asarray(s.bias.turn_on_mg), "mg", stepwise=True) if s.bias.enabled
            else np.zeros(3))
    return dataclasses.replace(unit, turn_on=turn)


def draw_gyro(spec: SensorSpec, rng: np.random.Generator) -> GyroUnit | None:
    """Realize the part's gyroscope (``None`` when ``gyro.enabled`` is false); one named stream
    per term (``seeds.streams(rng, "gyro_unit")``), as :func:`draw_unit`. The turn-on bias is
    :func:`gyro_power_up`'s."""
    if not spec.gyro.enabled:
        return None
    return GyroUnit(**_realize(GYRO_TERMS, spec, seeds.streams(rng, "gyro_unit")))


def _gyro_axes(spec, rng, k):
    cross = np.eye(3)
    cross[~np.eye(3, dtype=bool)] += rng.standard_normal(6) * (to_si(spec.gyro.cross_axis_3sigma_pct, "%") / k)
    return (cross,)


#: every realized term of the gyroscope (:class:`GyroUnit`), as :data:`TERMS` (stream draw ``"gyro_unit"``;
#: the whole gyro is switched by ``gyro.enabled``; the turn-on bias is drawn at power-up)
GYRO_TERMS: tuple[Term, ...] = (
    Term({"bias": "rad/s"}, "gyro", "bias", _normal("gyro", "bias_dps", "bias_3sigma_dps")),
    Term({"turn_on": "rad/s"}, "gyro", None, lambda spec, rng, k: (np.zeros(3),)),
    Term({"scale": "1"}, "gyro", "scale", _normal("gyro", "scale_ppm", "scale_3sigma_ppm")),
    Term({"cross": "1"}, "gyro", "cross", _gyro_axes, shapes={"cross": (3, 3)}),
    Term({"g_sens": "rad/s/(m/s^2)"}, "gyro", "g_sens", _normal("gyro", "g_sens_dps_per_g", "g_sens_3sigma_dps_per_g")),
    Term({"tc_bias": "rad/s/K"}, "gyro", "tc_bias", _normal("gyro", "tc_bias_dps_per_k", "tc_bias_3sigma_dps_per_k")),
    Term({"tc_scale": "1/K"}, "gyro", "tc_scale", _normal("gyro", "tc_scale_ppm_per_k", "tc_scale_3sigma_ppm_per_k")),
    Term({"n2": "rad/s/sqrt(Hz) two-sided"}, "gyro", None,
         _fixed("gyro", "density_mdps", lambda g: noise.two_sided_density(g.density_mdps, g.noise_convention))),
    Term({"flicker_b": "rad/s"}, "gyro", None,
         _fixed("gyro", "flicker_b_dph", lambda g: np.asarray(g.flicker_b_dph, dtype=float))),
    Term({"rw_k": "rad/s/sqrt(s)"}, "gyro", None,
         _fixed("gyro", "rw_k_mdps_rts", lambda g: np.asarray(g.rw_k_mdps_rts, dtype=float))),
)
_GYRO_ARRAYS = tuple(k for t in GYRO_TERMS for k in t.fields)


def gyro_power_up(gyro: GyroUnit, spec: SensorSpec, rng: np.random.Generator) -> GyroUnit:
    """The same gyro after another power-up: only its turn-on bias is redrawn."""
    r_turn = seeds.streams(rng, "gyro_power_up")("turn_on")
    turn = to_si(r_turn.standard_normal(3) * np.asarray(spec.gyro.turn_on_dps), "dps")
    return dataclasses.replace(gyro, turn_on=turn)


def draw_temp_sensor(spec: SensorSpec, rng: np.random.Generator) -> float:
    """The unit's temperature-sensor offset (degC): ``N(offset_c, (offset_3sigma_c / 3)^2)``, the
    datasheet's +- limit read as 3 sigma like every ``*_3sigma`` spread; 0 when ``temp_sensor`` is
    off. One named stream per term (``seeds.streams(rng, "temp_sensor_unit")``, as :func:`draw_unit`)."""
    ts = spec.temp_sensor
    st = seeds.streams(rng, "temp_sensor_unit")
    if not ts.enabled:
        return 0.0
    return float(ts.offset_c + st("offset").standard_normal() * (ts.offset_3sigma_c / spread_k(spec)))


def unit_for(spec: SensorSpec, unit_seed: int, power_up_index: int) -> SensorUnit:
    """Unit ``unit_seed`` of the part ``spec`` at power cycle ``power_up_index`` (the seed tree of
    :mod:`accelcal.sim.seeds`): what ``accelcal drive``, ``accelcal allan`` and sweeps all build,
    so one unit seed is one unit everywhere. The gyro (if the part has one) is drawn on its own
    streams, so the accelerometer's parameters do not depend on it; so is the temperature
    sensor's offset (``seeds.temp_sensor_unit_rng``)."""
    unit = power_up(draw_unit(spec, seeds.unit_rng(unit_seed)), seeds.power_up_rng(unit_seed, power_up_index))
    unit = dataclasses.replace(unit, temp_offset_c=draw_temp_sensor(spec, seeds.temp_sensor_unit_rng(unit_seed)))
    gyro = draw_gyro(spec, seeds.gyro_unit_rng(unit_seed))
    if gyro is None:
        return unit
    return dataclasses.replace(unit, gyro=gyro_power_up(gyro, spec, seeds.gyro_power_up_rng(unit_seed, power_up_index)))
