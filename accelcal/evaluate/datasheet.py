"""What a user of a simulated part knows from its datasheet, for the calibrator's options.

The evaluation layer may hand the calibrator knowledge a real user has (the datasheet of the
part), never the realized parameters of the simulated unit (those are the oracle's:
:mod:`accelcal.evaluate.oracle`). Today that is the turn-on-to-turn-on bias repeatability, which
``calibrate(turn_on_sigma=)`` puts into the predictive band of a new power cycle: from a preset
(:func:`turn_on_sigma`) or from the spec a simulated drive records beside its unit
(:func:`drive_turn_on_sigma`, the spec's ``bias`` table, never the unit's ``realized`` one); and
whether the part has the sensors a feature set reads (:func:`check_features`: a gyro), before
anything is simulated.
"""
from __future__ import annotations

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
