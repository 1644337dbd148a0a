"""A closed-form stand-in evaluator for exercising the sweep machinery.

It simulates nothing and trains nothing: a cell's metrics are a smooth function of
its swept error terms plus seeded jitter, so the backends, resume, failure
recording and the report can be tested in milliseconds, and a Ray cluster's setup
can be checked (``evaluator = "synthetic"`` in a spec) before spending hours on
real cells. Never use its numbers as calibration results.

Options (``[evaluator_options]`` of the spec):

* ``sleep_s`` -- seconds each cell sleeps (to make kill tests land mid-run);
* ``fail_scenarios`` / ``fail_trainers`` -- cells with these raise ``RuntimeError``;
* ``known_scenarios`` / ``known_sensors`` / ``known_trainers`` -- names :func:`check` accepts
  (defaults below; the trainers are those of :mod:`accelcal.calib.registry`), so bad-spec
  handling can be tested without the simulator.

A trainer's made-up metrics follow its gain, the fraction of the raw error above the floor
(``floor_filtered``) it removes (``_TRAINER_GAIN``); a registered trainer without one gets
``DEFAULT_GAIN``. ``floor_static`` is made up above ``floor_filtered``, as the real one is.
"""
from __future__ import annotations

import hashlib
import math
import time

from accelcal.calib.registry import TRAINERS
from accelcal.core.errors import BadInput

KNOWN_SCENARIOS = ("brake", "slalom", "highway", "merge", "skidpad", "static")
KNOWN_SENSORS = ("automotive", "consumer", "tactical")
_TRAINER_GAIN = {"lm": 0.9, "gn": 0.8, "gd": 0.5, "adam": 0.7, "linear": 0.6, "none": 0.0}
DEFAULT_GAIN = 0.5
_SENSOR_NOISE = {"automotive": 100.0, "consumer": 250.0, "tactical": 40.0}
#: the swept sensor keys the made-up metrics follow: white-noise density and bias instability B, keys of
#: the sensor schema (accelcal.sim.sensor.spec), so a sweep of the real evaluator moves the same terms
NOISE_KEY, INSTABILITY_KEY = "noise.density_ug", "flicker.b_ug"
#: bias instability of a cell that does not sweep it (ug)
DEFAULT_INSTABILITY_UG = 20.0


def check(spec) -> None:
    opts = spec.options
    for field, names, known in (("scenarios", spec.scenarios, opts.get("known_scenarios", KNOWN_SCENARIOS)),
                                ("sensors", [s.preset for s in spec.sensors],
                                 opts.get("known_sensors", KNOWN_SENSORS)),
                                ("trainers", spec.trainers, opts.get("known_trainers", tuple(TRAINERS)))):
        for n in names:
            if n not in known:
                raise BadInput(f"unknown name {n!r} (known: {', '.join(known)})", source=spec.source, field=field)
    for v in spec.vary:
        if not v.key.replace("_", "").replace(".", "").isalnum() or "." not in v.key:
            raise BadInput(f"{v.key!r} is not a dotted sensor key", source=spec.source, field="vary")


def build_drive(scenario: str, seed: int, settings: dict, options: dict, cache_dir) -> None:
    """Nothing to simulate; the sleep stands in for a cache build."""
    time.sleep(float(options.get("build_sleep_s", 0.0)))


def _u(*parts) -> float:
    """A uniform number in [0, 1) determined by ``parts`` alone (no RNG state anywhere)."""
    h = hashlib.sha256(repr(parts).encode()).digest()
    return int.from_bytes(h[:8], "big") / 2.0 ** 64


def evaluate(task: dict) -> dict:
    cell, settings, opts = task["cell"], task["settings"], task["options"]
    if cell["scenario"] in opts.get("fail_scenarios", ()) or cell["trainer"] in opts.get("fail_trainers", ()):
        raise RuntimeError(f"synthetic failure for {cell['scenario']}/{cell['trainer']}")
    t0 = time.perf_counter()
    time.sleep(float(opts.get("sleep_s", 0.0)))
    params = cell["params"]
    noise = float(params.get(NOISE_KEY, _SENSOR_NOISE.get(cell["sensor"], 100.0)))
    bias = float(params.get(INSTABILITY_KEY, DEFAULT_INSTABILITY_UG))
    gain = _TRAINER_GAIN.get(cell["trainer"], DEFAULT_GAIN)
    rows = []
    for axis in settings["axes"]:
        key = (cell["scenario"], cell["sensor"], sorted(params.items()), cell["seed"], cell["trainer"],
               cell["protocol"], axis)
        raw = 0.05 + 1e-4 * noise + 2e-4 * bias + 0.01 * _u("raw", *key)
        floor_filtered = 1e-4 * noise * (1.0 + 0.05 * _u("floor", *key))
        floor_static = floor_filtered * (1.2 + 0.3 * _u("static", *key))
        floor = floor_filtered + (raw - floor_filtered) * (1.0 - gain) + 0.002 * _u("fit", *key)
        if cell["protocol"] != "same":
            floor *= 1.1
        rows.append({"axis": axis, "rmse": floor, "raw_rmse": raw, "reduction_pct": 100.0 * (1 - floor / raw),
                     "floor_static": floor_static, "floor_filtered": floor_filtered, "max_error": 3.5 * floor,
                     "iterations": 1 + int(50 * _u("it", *key)), "seconds": time.perf_counter() - t0,
                     "scored_against": "f_band"})
    assert all(math.isfinite(r["rmse"]) for r in rows)
    return {"rows": rows, "sim_s": 0.0, "train_s": time.perf_counter() - t0}
