"""Sensor specification: the schema of a sensor preset TOML and its units (reading and validating a file:
:mod:`accelcal.sim.sensor.spec_file`).

A spec is a preset name (``sim/sensor/presets/NAME.toml``, found with :mod:`accelcal.core.resources`
like every shipped preset) or a path to a TOML file, plus dotted-key overrides. Every section is
a frozen dataclass whose fields declare their kind, unit, constraint and meaning (:func:`_key`),
so the dataclasses *are* the schema: ``accelcal sensors --schema`` lists every key.

Every term is switchable on its own: each section has ``enabled`` (and zero magnitudes are off).
White noise has an explicit convention, ``noise.convention``: ``"one-sided"`` is the datasheet
density D (RMS in a bandwidth BW is D sqrt(BW)); ``"two-sided"`` is IEEE 952's / Kalibr's N, the
Allan deviation at tau = 1 s. They differ by sqrt(2): N = D / sqrt(2).

Units: specs use the unit named in each key (``offset_mg`` in mg, ``density_ug`` in ug/sqrt(Hz),
...); a value may also be a string with an explicit unit, e.g. ``density_ug = "0.0011 m/s^2/rtHz"``.
Each unit's factor to SI is in the one table of :mod:`accelcal.core.units`; 1 g = g_n = ``G0``.
Spreads named ``*_3sigma`` are the datasheet's +- limits read as 3 sigma
(:func:`accelcal.sim.sensor.unit.draw_unit` draws ``N(mean, (spread/3)^2)``). The turn-on bias
is a 1-sigma run-to-run figure.

The part's gyroscope is one more section, ``[gyro]`` (:class:`GyroSpec`: rates in dps, mdps or
deg/h, off unless ``gyro.enabled``); it shares the accelerometer's ODR and filters. Its
temperature sensor is ``[temp_sensor]`` (:class:`TempSensorSpec`: resolution, noise, offset and
lag of the reading in the drive's ``temp`` column; the die temperature is ``temp_true``).
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

# G0 is re-exported: ``from accelcal.sim.sensor.spec import G0`` is the one constant of accelcal.core.units
from accelcal.core.units import G0, QUANTITIES  # noqa: F401
from accelcal.core.units import UNITS as UNIT_TABLE


# -- units ---------------------------------------------------------------------------------------
#: dimension -> {unit spelling: factor to SI}: a view of the one table (:mod:`accelcal.core.units`,
#: ``QUANTITIES`` and ``UNITS``). A key's own unit must be one of its dimension's.
UNITS: dict[str, dict[str, float]] = {dim: {u: UNIT_TABLE[u].factor for u in spellings}
                                      for dim, spellings in QUANTITIES.items()}


def _key(kind: str, default: Any, *, unit: str = "1", dim: str = "count", check: str | None = None,
         doc: str = ""):
    """Declare a spec key: its value kind, unit, constraint and meaning (the schema is the dataclass)."""
    md = {"kind": kind, "unit": unit, "dim": dim, "check": check, "doc": doc}
    return field(default=default, metadata=md)


V0 = (0.0, 0.0, 0.0)


I3 = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


@dataclass(frozen=True)
class OutputSpec:
    odr_hz: float = _key("float", 100.0, unit="Hz", dim="freq", check=">0", doc="output data rate")
    range_g: float = _key("float", 16.0, unit="g", dim="accel", check=">0", doc="measurement range +-")
    saturation: bool = _key("bool", True, doc="clip the output at +-range")


@dataclass(frozen=True)
class FilterSpec:
    enabled: bool = _key("bool", True, doc="decimating average + low-pass; off = plain sampling (aliasing)")
    bandwidth_hz: float = _key("float", 40.0, unit="Hz", dim="freq", check=">0",
                               doc="-3 dB corner of the digital low-pass at the ODR (< odr/2)")
    order: int = _key("int", 2, check="1..8", doc="Butterworth order of the low-pass")


@dataclass(frozen=True)
class QuantizationSpec:
    enabled: bool = _key("bool", True, doc="quantize the output to the LSB (quantization.mode)")
    lsb_mg: float = _key("float", 0.488, unit="mg", dim="accel", check=">0", doc="resolution per LSB")
    mode: str = _key("choice", "round",
                     doc="round: each sample to the nearest code; error-feedback: the rounding residual "
                         "carried to the next sample, for a part documented to do it (sensor.quantize)")


@dataclass(frozen=True)
class BiasSpec:
    enabled: bool = _key("bool", True)
    offset_mg: tuple = _key("vec3", V0, unit="mg", dim="accel", doc="mean zero-g offset per axis")
    offset_3sigma_mg: tuple = _key("vec3", V0, unit="mg", dim="accel", check=">=0",
                                   doc="unit-to-unit spread of the offset (datasheet +- as 3 sigma)")
    turn_on_mg: tuple = _key("vec3", V0, unit="mg", dim="accel", check=">=0",
                             doc="run-to-run (turn-on) bias, 1 sigma, drawn per power-up")


@dataclass(frozen=True)
class ScaleSpec:
    enabled: bool = _key("bool", True)
    error_ppm: tuple = _key("vec3", V0, unit="ppm", dim="ratio", doc="mean scale-factor error")
    error_3sigma_ppm: tuple = _key("vec3", V0, unit="ppm", dim="ratio", check=">=0", doc="unit spread")
    quadratic_pct_fs: tuple = _key("vec3", V0, unit="%", dim="ratio",
                                   doc="quadratic term at full scale: k2 FS^2 = pct/100 FS")
    quadratic_3sigma_pct_fs: tuple = _key("vec3", V0, unit="%", dim="ratio", check=">=0")
    cubic_pct_fs: tuple = _key("vec3", V0, unit="%", dim="ratio",
                               doc="cubic term at full scale: k3 FS^3 = pct/100 FS")
    cubic_3sigma_pct_fs: tuple = _key("vec3", V0, unit="%", dim="ratio", check=">=0")
    # g-squared cross-coupling of the IEEE Std 1293 model equation (the input axis i times the
    # pendulous p and output o axes; for the triad p, o are the next two axes cyclically: x -> y, z).
    # Zero by default: no shipped preset's datasheet gives a figure.
    cross_ip_ug_per_g2: tuple = _key("vec3", V0, unit="ug/g^2", dim="vre",
                                     doc="cross-coupling K_ip: y_i += K_ip u_i u_p (p = next axis, x->y->z->x)")
    cross_ip_3sigma_ug_per_g2: tuple = _key("vec3", V0, unit="ug/g^2", dim="vre", check=">=0")
    cross_io_ug_per_g2: tuple = _key("vec3", V0, unit="ug/g^2", dim="vre",
                                     doc="cross-coupling K_io: y_i += K_io u_i u_o (o = the axis after p)")
    cross_io_3sigma_ug_per_g2: tuple = _key("vec3", V0, unit="ug/g^2", dim="vre", check=">=0")
    # micro-nonlinearity: a small smooth wiggle of each axis's transfer curve, one realization per unit
    # (a Gaussian process in the input with a squared-exponential kernel: RMS micro_rms_ug, correlation
    # length micro_length_g). Some datasheets specify it, e.g. ADI's ADXL313 (Table 1: "micro-nonlinearity
    # +-2 %, measured over any 50 mg interval"); the Gaussian-process form is this simulator's. Zero by
    # default: no shipped preset's part gives a figure.
    micro_rms_ug: tuple = _key("vec3", V0, unit="ug", dim="accel", check=">=0",
                               doc="RMS of the transfer curve's smooth deviation from its polynomial")
    micro_length_g: float = _key("float", 0.5, unit="g", dim="accel", check=">0",
                                 doc="correlation length of that deviation along the input")


@dataclass(frozen=True)
class MisalignmentSpec:
    enabled: bool = _key("bool", True)
    matrix: tuple = _key("mat3", I3, doc="sensing-axes matrix T (rows = actual axes in the sensor frame); "
                                         "off-diagonals are cross-axis sensitivities; must be non-singular")
    cross_axis_3sigma_pct: float = _key("float", 0.0, unit="%", dim="ratio", check=">=0",
                                        doc="unit spread of each off-diagonal element")
    mounting_deg: tuple = _key("vec3", V0, unit="deg", dim="angle",
                               doc="mounting roll, pitch, yaw of the part vs the nominal frame (ZYX)")
    mounting_3sigma_deg: tuple = _key("vec3", V0, unit="deg", dim="angle", check=">=0")


@dataclass(frozen=True)
class NoiseSpec:
    enabled: bool = _key("bool", True)
    density_ug: tuple = _key("vec3", V0, unit="ug/rtHz", dim="density", check=">=0",
                             doc="white-noise density per axis")
    convention: str = _key("choice", "one-sided", doc="one-sided (datasheet) or two-sided (IEEE 952 N)")


@dataclass(frozen=True)
class GaussMarkovSpec:
    enabled: bool = _key("bool", True)
    sigma_ug: tuple = _key("vec3", V0, unit="ug", dim="accel", check=">=0", doc="stationary 1 sigma")
    tau_s: tuple = _key("vec3", (100.0, 100.0, 100.0), unit="s", dim="time", check=">0",
                        doc="correlation time")


@dataclass(frozen=True)
class FlickerSpec:
    enabled: bool = _key("bool", True)
    b_ug: tuple = _key("vec3", V0, unit="ug", dim="accel", check=">=0",
                       doc="bias instability B (IEEE 952): Allan floor = 0.664 B")
    tau_min_s: float = _key("float", 0.5, unit="s", dim="time", check=">0", doc="fastest correlation time")
    tau_max_s: float = _key("float", 5000.0, unit="s", dim="time", check=">0", doc="slowest correlation time")
    poles_per_decade: int = _key("int", 2, check="1..6", doc="Gauss-Markov processes per decade")


@dataclass(frozen=True)
class RandomWalkSpec:
    enabled: bool = _key("bool", True)
    k_ug_rts: tuple = _key("vec3", V0, unit="ug/rts", dim="rw", check=">=0",
                           doc="bias random walk K: Allan deviation K sqrt(tau/3)")


@dataclass(frozen=True)
class TemperatureSpec:
    enabled: bool = _key("bool", True)
    reference_c: float = _key("float", 25.0, unit="degC", dim="temp", doc="temperature of zero effect")
    bias_mg_per_k: tuple = _key("vec3", V0, unit="mg/K", dim="tc_accel", doc="mean bias tempco")
    bias_3sigma_mg_per_k: tuple = _key("vec3", V0, unit="mg/K", dim="tc_accel", check=">=0")
    scale_ppm_per_k: tuple = _key("vec3", V0, unit="ppm/K", dim="tc_ratio", doc="mean scale tempco")
    scale_3sigma_ppm_per_k: tuple = _key("vec3", V0, unit="ppm/K", dim="tc_ratio", check=">=0")
    # second order in temperature: bias and sensitivity curve over the range (MEMS offset-vs-temperature
    # plots are parabolas rather than lines over -40..85 degC; e.g. ADI's ADXL355 datasheet, offset vs
    # temperature figures, from memory). Zero by default: no shipped preset's source gives a figure.
    bias2_mg_per_k2: tuple = _key("vec3", V0, unit="mg/K^2", dim="tc2_accel",
                                  doc="mean bias curvature: + k_b2 (T - reference)^2")
    bias2_3sigma_mg_per_k2: tuple = _key("vec3", V0, unit="mg/K^2", dim="tc2_accel", check=">=0")
    scale2_ppm_per_k2: tuple = _key("vec3", V0, unit="ppm/K^2", dim="tc2_ratio",
                                    doc="mean sensitivity curvature: gain + k_s2 (T - reference)^2")
    scale2_3sigma_ppm_per_k2: tuple = _key("vec3", V0, unit="ppm/K^2", dim="tc2_ratio", check=">=0")
    # thermal hysteresis: the offset on a warming branch differs from the one on a cooling branch at
    # the same temperature (Colibrys/Safran MS-series datasheets list a "bias temperature hysteresis";
    # from memory, not verified). Modelled with one play operator (Krasnosel'skii & Pokrovskii,
    # *Systems with Hysteresis*, 1989; Brokate & Sprekels 1996, ch. 2): the branch flips after the
    # temperature reverses by hysteresis_width_k. Zero by default: no shipped preset's source gives it.
    hysteresis_mg: tuple = _key("vec3", V0, unit="mg", dim="accel",
                                doc="loop height: offset on the warming branch minus the cooling branch")
    hysteresis_3sigma_mg: tuple = _key("vec3", V0, unit="mg", dim="accel", check=">=0")
    hysteresis_width_k: float = _key("float", 5.0, unit="K", dim="temp_diff", check=">0",
                                     doc="play width: the temperature reversal that takes one branch to the other")


@dataclass(frozen=True)
class VibrationSpec:
    enabled: bool = _key("bool", False)
    random_g2_hz: tuple = _key("vec3", V0, unit="g^2/Hz", dim="psd", check=">=0",
                               doc="flat one-sided PSD of random (road) vibration, nominal frame")
    band_hz: tuple = _key("pair", (5.0, 200.0), unit="Hz", dim="freq", check=">=0",
                          doc="band [low, high] of the random vibration")
    engine_rpm: float = _key("float", 0.0, unit="rpm", dim="rpm", check=">=0", doc="engine speed")
    orders: tuple = _key("floats", (), check=">0", doc="engine orders (frequency = order rpm / 60)")
    order_amp_mg: tuple = _key("vec3s", (), unit="mg", dim="accel", check=">=0",
                               doc="sine amplitude per order, [x, y, z] in the nominal frame")
    # a named mount profile (accelcal.sim.sensor.vibration): a PSD per axis with its speed law and wheel
    # orders, in place of the flat band and the engine orders above when vibration is enabled (the measured
    # vibration of a mount stands in for the generic model)
    profile: str = _key("profile", "", doc="mount vibration profile: a name (sim/sensor/presets/vibration/NAME.toml, "
                                           "e.g. windshield-phone, chassis-ecu), a path to one, or '' for none")


@dataclass(frozen=True)
class RectificationSpec:
    """Vibration rectification: a DC shift of each axis proportional to the vibration power on it,
    ``shift_i = VRE_i P_i`` (datasheets give VRE in ug/g^2 or mg/g^2, e.g. ADXL1001/1002, ADXL354/355
    "vibration rectification"; from memory, not verified). ``P_i`` (g^2) is the mean square, within
    each output block, of the input ``f_true`` high-passed at ``band_hz[0]`` (band-limited at
    ``band_hz[1]`` or the input Nyquist, whichever is lower: the drive's own road and tyre content
    on a dynamic drive), plus the constant in-band power of the ``[vibration]`` model (PSD times the
    overlap of the bands, half the square of each engine order's amplitude). The road enters twice
    when a dynamic drive on a rough road also turns on ``vibration.random_g2_hz``: that model stands
    for the road where the truth has none (kinematic truth). Zero by default (no shipped preset's
    source gives a figure); ``meta["rectification"]`` records each source's power."""

    enabled: bool = _key("bool", True)
    vre_ug_per_g2: tuple = _key("vec3", V0, unit="ug/g^2", dim="vre", doc="mean rectification coefficient")
    vre_3sigma_ug_per_g2: tuple = _key("vec3", V0, unit="ug/g^2", dim="vre", check=">=0")
    band_hz: tuple = _key("pair", (5.0, 5000.0), unit="Hz", dim="freq", check=">=0",
                          doc="band [low, high] of the vibration that rectifies (high capped at the input Nyquist)")


@dataclass(frozen=True)
class GyroSpec:
    """The part's 3-axis gyroscope, one section: each term is off at zero magnitude; ``enabled =
    false`` (the default, so a spec without ``[gyro]`` has none) means the part has no gyro and a
    drive no ``w_raw_*`` columns. It shares the accelerometer's ODR, decimating average and low-pass
    (``output``, ``filter``), the package mounting (``misalignment.mounting_*``) and
    ``temperature.reference_c``; its own register range and LSB are below."""

    enabled: bool = _key("bool", False, doc="the part has a gyro (w_raw_x/y/z in the drive)")
    range_dps: float = _key("float", 2000.0, unit="dps", dim="rate", check=">0", doc="measurement range +-")
    saturation: bool = _key("bool", True, doc="clip the output at +-range_dps")
    lsb_mdps: float = _key("float", 0.0, unit="mdps", dim="rate", check=">=0",
                           doc="resolution per LSB ('round' quantization); 0 = not quantized")
    bias_dps: tuple = _key("vec3", V0, unit="dps", dim="rate", doc="mean zero-rate level per axis")
    bias_3sigma_dps: tuple = _key("vec3", V0, unit="dps", dim="rate", check=">=0",
                                  doc="unit-to-unit spread of the zero-rate level (datasheet +- as 3 sigma)")
    turn_on_dps: tuple = _key("vec3", V0, unit="dps", dim="rate", check=">=0",
                              doc="run-to-run (turn-on) bias, 1 sigma, drawn per power-up")
    scale_ppm: tuple = _key("vec3", V0, unit="ppm", dim="ratio", doc="mean sensitivity error")
    scale_3sigma_ppm: tuple = _key("vec3", V0, unit="ppm", dim="ratio", check=">=0", doc="unit spread")
    cross_axis_3sigma_pct: float = _key("float", 0.0, unit="%", dim="ratio", check=">=0",
                                        doc="unit spread of each off-diagonal of the gyro's axes matrix")
    density_mdps: tuple = _key("vec3", V0, unit="mdps/rtHz", dim="rate_density", check=">=0",
                               doc="white rate-noise density (angle random walk)")
    noise_convention: str = _key("choice", "one-sided", doc="one-sided (datasheet) or two-sided (IEEE 952 N)")
    flicker_b_dph: tuple = _key("vec3", V0, unit="deg/h", dim="rate", check=">=0",
                                doc="bias instability B (IEEE 952): Allan floor = 0.664 B")
    flicker_tau_min_s: float = _key("float", 0.5, unit="s", dim="time", check=">0", doc="fastest correlation time")
    flicker_tau_max_s: float = _key("float", 5000.0, unit="s", dim="time", check=">0",
                                    doc="slowest correlation time")
    flicker_poles_per_decade: int = _key("int", 2, check="1..6", doc="Gauss-Markov processes per decade")
    rw_k_mdps_rts: tuple = _key("vec3", V0, unit="mdps/rts", dim="rate_rw", check=">=0",
                                doc="rate random walk K: Allan deviation K sqrt(tau/3)")
    g_sens_dps_per_g: tuple = _key("vec3", V0, unit="dps/g", dim="g_sens",
                                   doc="mean g-sensitivity: w_i += k_i f_i (specific force on the same axis)")
    g_sens_3sigma_dps_per_g: tuple = _key("vec3", V0, unit="dps/g", dim="g_sens", check=">=0")
    tc_bias_dps_per_k: tuple = _key("vec3", V0, unit="dps/K", dim="tc_rate", doc="mean zero-rate tempco")
    tc_bias_3sigma_dps_per_k: tuple = _key("vec3", V0, unit="dps/K", dim="tc_rate", check=">=0")
    tc_scale_ppm_per_k: tuple = _key("vec3", V0, unit="ppm/K", dim="tc_ratio", doc="mean sensitivity tempco")
    tc_scale_3sigma_ppm_per_k: tuple = _key("vec3", V0, unit="ppm/K", dim="tc_ratio", check=">=0")


@dataclass(frozen=True)
class TempSensorSpec:
    """The part's temperature sensor: what the drive's ``temp`` column reads, as opposed to the die
    temperature ``temp_true`` that drives the tempcos (:func:`accelcal.sim.sensor.thermal.read_temperature`).
    The reading lags the die by a first-order time constant (a sensor on the die beside the MEMS
    hardly lags; a sensor on the board does), then carries a per-unit offset, white noise and the
    register's resolution. ``enabled = false``, or every magnitude at zero (the default, so a spec
    without ``[temp_sensor]`` reads the truth), gives ``temp == temp_true`` bit for bit."""

    enabled: bool = _key("bool", True, doc="model the reading's errors; off = temp is the die temperature")
    resolution_c: float = _key("float", 0.0, unit="degC", dim="temp", check=">=0",
                               doc="degC per LSB of the temperature register (1/256 for 256 LSB/degC); "
                                   "0 = not quantized")
    noise_c: float = _key("float", 0.0, unit="degC", dim="temp", check=">=0",
                          doc="white noise of each reading, RMS")
    offset_c: float = _key("float", 0.0, unit="degC", dim="temp", doc="mean offset of the reading vs the die")
    offset_3sigma_c: float = _key("float", 0.0, unit="degC", dim="temp", check=">=0",
                                  doc="unit-to-unit spread of the offset (datasheet +- as 3 sigma)")
    tau_s: float = _key("float", 0.0, unit="s", dim="time", check=">=0",
                        doc="first-order lag of the reading behind the die temperature; 0 = none")


SECTIONS: dict[str, type] = {
    "output": OutputSpec, "filter": FilterSpec, "quantization": QuantizationSpec, "bias": BiasSpec,
    "scale": ScaleSpec, "misalignment": MisalignmentSpec, "noise": NoiseSpec,
    "gauss_markov": GaussMarkovSpec, "flicker": FlickerSpec, "random_walk": RandomWalkSpec,
    "temperature": TemperatureSpec, "vibration": VibrationSpec, "rectification": RectificationSpec,
    "gyro": GyroSpec,
    "temp_sensor": TempSensorSpec,
}


TOP_KEYS = ("name", "description", "part", "datasheet", "sigma_convention")
#: how many sigma a datasheet's "typ +-" figure (every ``*_3sigma`` spread) is: ``3sigma`` (the default:
#: the +- limit covers 99.7 % of the parts) or ``1sigma`` (some manufacturers' application notes read
#: "typ" figures as one standard deviation: then the spreads are 3x wider). Stated per preset.
SIGMA_CONVENTIONS = {"3sigma": 3.0, "1sigma": 1.0}


CHOICES = {("noise", "convention"): ("one-sided", "two-sided"), ("quantization", "mode"): ("round", "error-feedback"),
           ("gyro", "noise_convention"): ("one-sided", "two-sided")}


@dataclass(frozen=True)
class SensorSpec:
    """A validated sensor specification (a preset TOML plus overrides). Trusted once built."""

    name: str
    description: str
    part: str
    datasheet: str
    sigma_convention: str
    source: str
    output: OutputSpec
    filter: FilterSpec
    quantization: QuantizationSpec
    bias: BiasSpec
    scale: ScaleSpec
    misalignment: MisalignmentSpec
    noise: NoiseSpec
    gauss_markov: GaussMarkovSpec
    flicker: FlickerSpec
    random_walk: RandomWalkSpec
    temperature: TemperatureSpec
    vibration: VibrationSpec
    rectification: RectificationSpec
    gyro: GyroSpec
    temp_sensor: TempSensorSpec

    def to_dict(self) -> dict:
        """TOML-shaped dict (sections -> keys) in each key's own unit; ``load_spec``-round-trippable."""
        d: dict[str, Any] = {k: getattr(self, k) for k in TOP_KEYS}
        for sec in SECTIONS:
            d[sec] = {f.name: _jsonable(getattr(getattr(self, sec), f.name)) for f in fields(SECTIONS[sec])}
        return d

    @staticmethod
    def schema() -> dict:
        """Every key with its kind, unit, constraint and meaning (the documentation of the format)."""
        return {sec: {f.name: {"kind": f.metadata["kind"], "unit": f.metadata["unit"],
                               "check": f.metadata["check"], "default": _jsonable(f.default),
                               "doc": f.metadata["doc"],
                               **({"choices": list(CHOICES[(sec, f.name)])} if (sec, f.name) in CHOICES else {})}
                      for f in fields(cls)}
                for sec, cls in SECTIONS.items()}


def _jsonable(v):
    if isinstance(v, tuple):
        return [_jsonable(x) for x in v]
    return v
