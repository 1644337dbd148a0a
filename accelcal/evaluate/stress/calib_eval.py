"""The real evaluator: simulate the cell's drives (accelcal.sim.pipeline) and calibrate (accelcal.calib.api).

Protocols (the train / test data of one cell; ``k`` = ``train_fraction`` of the rows):

* ``cross-drive`` (the default) -- train (and validate, the last 15 %) on the whole drive
  (scenario, seed, unit = seed), test on every row of an independent drive of the same unit and
  scenario: seed ``seed + drive_offset``, so another power cycle (turn-on bias), independent noise
  and, for the traffic scenarios, another trajectory (:mod:`accelcal.sim.seeds`). This is how a
  calibration is used: fitted once, applied to the drives that follow; on a highway pair whose
  test drive leaves the training drive's range the paper's network was 4x worse than raw there
  while it looked fine on its own drive's last block (issue 16).
* ``same`` -- one drive; train (and validate) on its first ``k`` rows, test on the rest: a
  chronological split, as accelcal.calib.protocol argues. The test rows share the drive's power
  cycle and excitation, so it is the optimistic case.
* ``cross-unit`` -- the ``same`` split, but the test rows come from the same scenario and
  seed driven with another unit of the same part (``unit_seed = seed + unit_offset``):
  only the unit differs from ``same``, so the gap between the two is the cost of
  calibrating one unit and deploying the calibration on another (``calibrate`` is told that
  the test drive is another unit's on purpose, ``allow_other_unit``).
* ``cross-scenario`` -- train on the whole drives of the other scenarios (or
  ``train_scenarios``), test on the whole drive of the cell's scenario; same seed,
  so the same unit throughout.

Swept keys: dotted sensor keys (``noise.density_ug``, ``flicker.b_ug``,
``misalignment.cross_axis_3sigma_pct``, ... validated by ``accelcal.sim.sensor.spec.load_spec``)
go to ``sensor_overrides``; keys under ``drive.`` set the temperature profile of the
drive (:class:`accelcal.sim.pipeline.TemperatureProfile`): ``drive.temp_start_c``,
``drive.temp_end_c``, ``drive.temp_tau_s`` and ``drive.temp_swing_c``
(end = start + swing).

Reference paths and truth come from the content-addressed cache whose folder the
driver passes in (``cache_dir``); ``build_drive`` fills it in the sweep's first
phase, one task per (scenario, seed), so the cells only read it.
"""
from __future__ import annotations

import contextlib
import inspect
import time
from dataclasses import replace
from pathlib import Path

import torch

# Not used here: generate_drive imports them inside a function, and a worker imports them once,
# with this module, so that the first cell's sim_s does not carry scipy.signal (1.0 s of CPU).
import accelcal.sim.sensor.chain  # noqa: F401
import accelcal.sim.sensor.thermal  # noqa: F401
from accelcal.core.cache import Cache
from accelcal.core.errors import BadInput

from accelcal.calib.api import calibrate
from accelcal.calib.features import check_part, resolve
from accelcal.calib.protocol import reference_columns
from accelcal.calib.registry import TRAINERS
from accelcal.calib.signals import STANDARD_GRAVITY
from accelcal.evaluate.datasheet import drive_turn_on_sigma
from accelcal.evaluate.oracle import oracle_floor
from accelcal.evaluate.stress.grid import sensor_variants
from accelcal.sim.path import manoeuvres
from accelcal.sim.sensor import spec_file
from accelcal.sim.path import scenario as _scenario
from accelcal.sim.pipeline import DEFAULT_TEMPERATURE, generate_drive

DRIVE_KEYS = ("drive.temp_start_c", "drive.temp_end_c", "drive.temp_tau_s", "drive.temp_swing_c")
#: cross-unit tests on another unit's drive on purpose; ``calibrate`` refuses that unless told
#: (``allow_other_unit``, issue 16), and an older ``calibrate`` without the flag never refused it.
_OTHER_UNIT = {"allow_other_unit": True} if "allow_other_unit" in inspect.signature(calibrate).parameters else {}


def _cache(cache_dir):
    return None if cache_dir is None else Cache(Path(cache_dir))


def default_cache_dir() -> str:
    return str(Cache().root)


def split_params(params: dict, where: str = "sensor") -> tuple[dict, object]:
    """(sensor overrides, TemperatureProfile) from a cell's params; the profile is None (the
    scenario's own, or the default) when no ``drive.`` key is set."""
    sensor, prof = {}, None
    if any(k.startswith("drive.") for k in params):
        prof = DEFAULT_TEMPERATURE
    swing = None
    for k, v in params.items():
        if not k.startswith("drive."):
            sensor[k] = v
            continue
        if k not in DRIVE_KEYS:
            raise BadInput(f"unknown drive key {k!r} (known: {', '.join(DRIVE_KEYS)})", source=where, field="vary")
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise BadInput(f"{k} must be a number, got {v!r}", source=where, field="vary")
        if k == "drive.temp_swing_c":
            swing = float(v)
        elif k == "drive.temp_tau_s":
            if v <= 0:
                raise BadInput(f"{k} must be > 0 s, got {v!r}", source=where, field="vary")
            prof = replace(prof, tau_s=float(v))
        else:
            prof = replace(prof, **{k[len("drive.temp_"):]: float(v)})
    if swing is not None:
        prof = replace(prof, end_c=prof.start_c + swing)
    return sensor, prof


def check(spec) -> None:
    """Every name and key of ``spec`` exists (BadInput naming it otherwise); nothing is simulated."""
    where = spec.source
    for name in spec.scenarios:
        if name in manoeuvres.KINDS:
            continue
        try:
            _scenario.load_scenario(name)
        except BadInput as exc:
            raise BadInput(f"scenario {name!r}: {exc} (manoeuvres: {', '.join(manoeuvres.KINDS)})",
                           source=where, field="scenarios") from None
    for t in spec.trainers:   # one registered trainer per cell ("all" is not one)
        if t not in TRAINERS:
            raise BadInput(f"trainer {t!r} is not one of {', '.join(TRAINERS)}", source=where, field="trainers")
    try:
        reference_columns(spec.reference, tuple(spec.axes))
    except BadInput as exc:
        raise BadInput(str(exc), source=where, field="reference") from None
    try:
        features = resolve(spec.features, tuple(spec.axes))
    except BadInput as exc:
        raise BadInput(str(exc), source=where, field="features") from None
    for v in sensor_variants(spec):
        sensor, _ = split_params(dict(v.params), where)
        try:
            part = spec_file.load_spec(v.preset, sensor or None)
        except BadInput as exc:
            raise BadInput(f"sensor {v.label!r}: {exc}", source=where, field="sensors") from None
        # a feature set the part cannot feed (the gyro's on a part without one) is refused here, before any
        # cell is simulated, not in every cell (issue 37: w_true_* is truth)
        check_part(features, has_gyro=part.gyro.enabled, part=f"sensor {v.label!r} (the {v.preset} preset)",
                   source=where, field="features")


@contextlib.contextmanager
def one_thread():
    """torch on one thread while a cell runs (bit-identical reductions whatever the worker count),
    restored afterwards so the inline backend leaves the caller's process as it was."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


# Relative cost of one trainer on the same data (measured on the benchmark sweep: an LM
# cell takes 5-50x a linear one); only the ORDER of the cells depends on it, never a number.
# A registered trainer not listed costs DEFAULT_COST, an LM cell's.
TRAINER_COST = {"none": 0.05, "linear": 0.1, "fir": 0.1, "lm": 1.0, "gn": 1.0, "gd": 3.0, "adam": 3.0}
DEFAULT_COST = 1.0


def cost(cell: dict, settings: dict) -> float:
    """Expected relative cost of a cell: trainer weight x rows trained on (x drives)."""
    n_train = len(cell["train_scenarios"]) if cell["protocol"] == "cross-scenario" else 1
    return TRAINER_COST.get(cell["trainer"], DEFAULT_COST) * (settings["duration"] or 60.0) * n_train


def build_drive(scenario: str, seed: int, settings: dict, options: dict, cache_dir) -> None:
    """Phase 1: reference path + truth of (scenario, seed) into the cache (the sensor part is cheap)."""
    with one_thread():
        generate_drive(scenario, sensor=options.get("build_sensor", "ideal"), truth=settings["truth"],
                       duration=settings["duration"], seed=seed, cache=_cache(cache_dir))


def evaluate(task: dict) -> dict:
    with one_thread():
        return _evaluate(task)


def _evaluate(task: dict) -> dict:
    cell, st = task["cell"], task["settings"]
    cache = _cache(task["cache_dir"])
    overrides, temperature = split_params(cell["params"])
    sim_s = 0.0

    def drive(scenario: str, unit_seed: int | None = None, seed: int | None = None):
        nonlocal sim_s
        t0 = time.perf_counter()
        d = generate_drive(scenario, sensor=cell["sensor"], truth=st["truth"], duration=st["duration"],
                           seed=cell["seed"] if seed is None else seed, unit_seed=unit_seed,
                           sensor_overrides=overrides or None, cache=cache, temperature=temperature)
        sim_s += time.perf_counter() - t0
        return d

    protocol = cell["protocol"]
    extra = {}
    if protocol == "cross-scenario":
        train = [drive(s) for s in cell["train_scenarios"]]
        test = [drive(cell["scenario"])]
    elif protocol == "cross-drive":
        train = [drive(cell["scenario"])]
        test = [drive(cell["scenario"], unit_seed=cell["seed"], seed=cell["seed"] + st["drive_offset"])]
    else:
        extra = _OTHER_UNIT if protocol == "cross-unit" else {}
        a = drive(cell["scenario"])
        b = drive(cell["scenario"], unit_seed=cell["seed"] + st["unit_offset"]) if protocol == "cross-unit" else a
        k = int(round(st["train_fraction"] * a.n))
        if k < 2 or b.n - k < 2:
            raise BadInput(f"drive of {a.n} rows is too short to split at {st['train_fraction']}",
                           field="duration")
        train, test = [a.slice(0, k)], [b.slice(k, b.n)]
    online = st.get("online", "none")
    if online != "none":
        # the estimator's prior: the part's datasheet turn-on repeatability, as on the command line
        extra = {**extra, "online": online, "turn_on_sigma": drive_turn_on_sigma(train, st["axes"]),
                 "gravity": (train[0].meta.get("vehicle") or {}).get("gravity", STANDARD_GRAVITY)}
    t0 = time.perf_counter()
    rep = calibrate(train, trainers=(cell["trainer"],), reference=st["reference"], features=st["features"],
                    axes=tuple(st["axes"]), test=test, seed=cell["seed"], floor=oracle_floor, **extra)
    train_s = time.perf_counter() - t0
    rows = [r for r in rep.rows if r["trainer"] == cell["trainer"]]
    return {"rows": rows, "sim_s": sim_s, "train_s": train_s}
