"""What a user of a simulated part knows from its datasheet, for the calibrator's options.

The evaluation layer may hand the calibrator knowledge a real user has (the datasheet of the
part), never the realized parameters of the simulated unit (those are the oracle's:
:mod:`accelcal.evaluate.oracle`). Today that is the turn-on-to-turn-on bias repeatability, which
``calibrate(turn_on_sigma=)`` puts into the predictive band of a new power cycle: from a preset
(:func:`turn_on_sigma`) or from the spec a simulated drive records beside its unit
(:func:`drive_turn_on_sigma`, the spec's ``bias`` table, never the unit's ``realized`` one); the
published ranges a ladder's rungs are held against (:data:`DATASHEET_RANGES`, :func:`rung_outside`:
a rung past them is a part no datasheet of that preset describes); and whether the part has the
sensors a feature set reads (:func:`check_features`: a gyro), before anything is simulated.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from accelcal.calib.features import check_part, resolve
from accelcal.core.vocab import AXES
from accelcal.sim.sensor.spec import G0
from accelcal.sim.sensor.spec_file import load_spec


def turn_on_sigma(sensor: str, axes: Sequence[str], overrides: dict | None = None) -> list[float] | None:
    """1-sigma turn-on bias repeatability of ``sensor`` (preset or TOML) per calibrated axis in m/s^2
    (the spec's ``bias.turn_on_mg``, the datasheet figure the unit's power-ups are drawn from); None
    when the spec has no bias term."""
    spec = load_spec(sensor, overrides)
    if not spec.bias.enabled:
        return None
    mg = np.asarray(spec.bias.turn_on_mg, dtype=np.float64)
    return [float(mg[AXES.index(a)] * G0 * 1e-3) for a in axes]


def check_features(sensor: str, features: str, axes: Sequence[str], overrides: dict | None = None, *,
                   source: str | None = None, field: str = "--features") -> None:
    """BadInput (one line naming ``field`` and the preset) when ``features`` reads a sensor the part
    ``sensor`` (preset or TOML, with ``overrides``) does not have: today the gyro (``full+gyro``, a
    custom ``gyro`` term) on a part whose spec has ``gyro.enabled = false``. Issue 37: such a drive has
    no ``w_raw_*``, and its ``w_true_*`` is truth no calibrator may read."""
    spec = load_spec(sensor, overrides)
    part = f"the {sensor} preset" if "/" not in str(sensor) and not str(sensor).endswith(".toml") else \
        f"the sensor spec {sensor}"
    check_part(resolve(features, tuple(axes)), has_gyro=spec.gyro.enabled, part=part, source=source, field=field)


def drive_turn_on_sigma(drives: Sequence, axes: Sequence[str]) -> list[float] | None:
    """The turn-on repeatability (1 sigma, m/s^2, per axis) of the part the drives were recorded
    with, read from the datasheet figures their record names (its spec's ``bias`` table,
    ``meta["sensor"]["spec"]["bias"]``: ``turn_on_mg`` of the preset the unit was drawn from); None
    when a drive does not say (a
    recording: give ``--turn-on-sigma``), the drives name different figures, or the bias term is off."""
    found = set()
    for d in drives:
        sensor = d.record.sensor          # the spec (datasheet) part of the record, never its truth
        bias = None if sensor is None else sensor.section("bias")
        if bias is None or not bias.get("enabled", True) or "turn_on_mg" not in bias:
            return None
        mg = np.broadcast_to(np.asarray(bias["turn_on_mg"], dtype=np.float64), (3,))
        found.add(tuple(float(v) for v in mg))
    if len(found) != 1:
        return None
    mg = np.asarray(found.pop())
    return [float(mg[AXES.index(a)] * G0 * 1e-3) for a in axes]


# -- the published ranges a ladder's rungs are held against ------------------------------------
@dataclass(frozen=True)
class DatasheetRange:
    """What a preset's part is published to stay within, for :func:`rung_outside`.

    ``nonlinearity_pct_fs``: the part's nonlinearity figure in % FS, read as every preset reads it
    (``scale.quadratic_3sigma_pct_fs`` = the figure: a quadratic term of that size at full scale, 3
    sigma), so one polynomial term of the rung may reach it and no more; ``basis`` says where it comes
    from ("datasheet": a table read; "from memory": recalled, not verified; "grade": typical of the
    grade, not the part's datasheet); ``operating_c`` the operating temperature range. None: no figure."""

    preset: str
    nonlinearity_pct_fs: float | None
    basis: str
    source: str
    operating_c: tuple[float, float] | None = None


#: per shipped preset with a nonlinear term (sources as each preset's header names them)
DATASHEET_RANGES = {
    "adxl355": DatasheetRange("adxl355", 0.1, "datasheet",
                              "ADXL354/ADXL355 data sheet Rev. 0, Table 2: nonlinearity 0.1 % FS typ at +-2 g; "
                              "operating -40 to +125 degC (shared/datasheets/adxl355.md)", (-40.0, 125.0)),
    "automotive": DatasheetRange("automotive", None, "none",
                                 "figures of the grade, no single datasheet; none names a nonlinearity "
                                 "(sim/sensor/presets/automotive.toml)"),
    "consumer": DatasheetRange("consumer", 0.2, "grade",
                               "not in LSM6DSO DS12140 Rev 2 Table 2: ~0.2 % FS typical of the consumer grade "
                               "(ST community characterization, sim/sensor/presets/consumer.toml)"),
    "iim42652": DatasheetRange("iim42652", 0.1, "from memory",
                               "IIM-42652 data sheet, +-0.1 %: from memory, not verified "
                               "(sim/sensor/presets/iim42652.toml)"),
    "paper": DatasheetRange("paper", 0.3, "datasheet",
                            "ADXL335 data sheet Rev. B, Specifications: nonlinearity +-0.3 % FS "
                            "(sim/sensor/presets/paper.toml)"),
    "tactical": DatasheetRange("tactical", 0.1, "datasheet",
                               "ADIS16470 data sheet Rev. C: nonlinearity 0.1 % FS, best fit "
                               "(sim/sensor/presets/tactical.toml)"),
}

#: the ladder keys whose rungs are one polynomial term of the transfer curve (``sim/sensor/chain.py``)
NONLINEAR_KEYS = {"scale.quadratic_pct_fs": ("quadratic_pct_fs", "quadratic_3sigma_pct_fs"),
                  "scale.cubic_pct_fs": ("cubic_pct_fs", "cubic_3sigma_pct_fs")}


def datasheet_range(sensor: str) -> DatasheetRange:
    """The published ranges of a shipped preset; a preset or file not in the table has none."""
    return DATASHEET_RANGES.get(sensor, DatasheetRange(sensor, None, "none", "no datasheet ranges on record"))


def term_bound_pct_fs(spec, key: str) -> float:
    """The largest size of one polynomial term at full scale over the axes, in % FS, as the presets
    compare it with the figure: |mean| + the unit spread (``*_3sigma_pct_fs``)."""
    mean, spread = NONLINEAR_KEYS[key]
    return float(np.max(np.abs(np.asarray(getattr(spec.scale, mean), dtype=float))
                        + np.asarray(getattr(spec.scale, spread), dtype=float)))


def rung_outside(sensor: str, overrides: dict, vary: str, temps_c: tuple[float, float] | None = None) -> dict:
    """Whether one rung lies outside what ``sensor``'s datasheet allows.

    A nonlinear key (:data:`NONLINEAR_KEYS`): the climbed term's bound (:func:`term_bound_pct_fs`, of the
    spec with the rung's ``overrides``) against the nonlinearity figure; ``drive.temp_swing_c``: the
    drives' temperatures ``temps_c`` (lowest, highest) against the operating range. ``{"outside": True |
    False | None (no figure for this key), "value", "limit", "basis"}``."""
    ds = datasheet_range(sensor)
    if vary in NONLINEAR_KEYS:
        value = term_bound_pct_fs(load_spec(sensor, overrides), vary)
        limit = ds.nonlinearity_pct_fs
        outside = None if limit is None else bool(value > limit * (1 + 1e-9))
        return {"outside": outside, "value": value, "limit": limit, "basis": ds.basis, "unit": "% FS"}
    if vary == "drive.temp_swing_c" and temps_c is not None:
        lim = ds.operating_c
        outside = None if lim is None else bool(temps_c[0] < lim[0] or temps_c[1] > lim[1])
        return {"outside": outside, "value": list(temps_c), "limit": None if lim is None else list(lim),
                "basis": ds.basis if lim else "none", "unit": "degC"}
    return {"outside": None, "value": None, "limit": None, "basis": "none", "unit": None}
