"""The main job on defaults (``accelcal demo`` / ``make demo``): calibrate on a mix of drives, test
on a drive the calibrators have not seen, repeat, and report the spread.

Each repeat generates, end to end (highway-env or a manoeuvre -> MuJoCo dynamic truth with
suspension pitch and roll -> MEMS sensor -> wheel encoder), the drives of the training mix
(:attr:`DemoConfig.train`, default highway + slalom + accel-brake) and one test drive of another
scenario (:attr:`DemoConfig.test`, default intersection: it stops, so the online protocol has rest
to use), all of ONE sensor unit, each its own power
cycle (:meth:`DemoConfig.seeds`: repeat r uses drive seed ``seed + 2 r``); trains Levenberg-Marquardt
and every baseline on the mix (chronological train/validation blocks, 85/15 per drive) and scores
them on the whole test drive against the band-limited truth, with both floors beside them
(:mod:`accelcal.evaluate.oracle`). :func:`accelcal.evaluate.repeat.aggregate` gives per trainer
and axis the mean +/- 95 % CI over the repeats, the ``unexcited`` flags and the win rates of LM
against every other trainer; :func:`accelcal.calib.online.rescore` the same under the online
protocol (:attr:`DemoConfig.online`), and :mod:`accelcal.evaluate.demo_summary` the short tables and
verdicts the CLI prints (``results.json`` key ``summary``). gd and adam run at most
:attr:`DemoConfig.first_order_epochs` epochs (:func:`first_order_budget` says what the cap did). The
output folder receives:

=====================  =====================================================
``drive.parquet``      the test drive of repeat 0 (documented schema, readable by pandas)
``results.json``       summary rows, per-repeat rows, win rates, drives and seeds, timings, both
                       protocols, the short form (``summary``)
``comparison.png``     first the RMSE per trainer and axis with its CI and its protocol's floor,
                       offline and online on one scale; then repeat 0's calibrated outputs vs
                       truth on the test drive and the networks' training curves
``recording.rrd``      the test drive of repeat 0, its calibrated outputs and training, in Rerun
``lm.model.npz``       repeat 0's trained LM calibrator (``accelcal apply`` takes it)
=====================  =====================================================

The Rerun recording is the viewer's (``accelcal.viewer``, a layer above this one): :func:`run_demo`
writes the rest and returns the test drive, the reports and the recording's path, the caller writes
the recording there, and :func:`finish_demo` writes ``results.json``, which names it.
"""
from __future__ import annotations

import concurrent.futures as cf
import time
from dataclasses import dataclass, replace
from pathlib import Path

from accelcal.calib.api import calibrate
from accelcal.calib.online import rescore
from accelcal.calib.signals import STANDARD_GRAVITY
from accelcal.calib.registry import parse_trainers
from accelcal.calib.report import CalibrationReport, protocol_floor
from accelcal.calib.plots import plot_report
from accelcal.core.atomic import write_json
from accelcal.core.cache import Cache
from accelcal.core.drive import Drive
from accelcal.core.progress import log
from accelcal.evaluate.datasheet import check_features, turn_on_sigma
from accelcal.evaluate.demo_config import AUTO_WORKERS, DemoConfig
from accelcal.evaluate.demo_summary import summarize_demo
from accelcal.evaluate.oracle import oracle_floor
from accelcal.evaluate.pool import WorkerPool
from accelcal.evaluate.repeat import RepeatReport, aggregate
from accelcal.sim.pipeline import drive_is_cheap, generate_drive


@dataclass
class DemoRun:
    """What :func:`run_demo` computed and wrote, and where the recording goes."""

    cfg: DemoConfig
    drive: Drive                   # repeat 0's test drive
    report: CalibrationReport      # repeat 0's report
    summary: RepeatReport          # every repeat, aggregated
    online: RepeatReport | None    # the same under cfg.online (None when "none")
    online_drives: list            # per repeat, what the estimator did on the test drive
    budget: dict                   # what the first-order trainers' epoch cap did (first_order_budget)
    drive_path: Path
    plot_path: Path
    model_path: Path | None
    recording: Path                # the caller writes the Rerun recording here
    timings: dict                  # drive_s, calibrate_s so far; finish_demo adds outputs_s, total_s
    started: float                 # time.perf_counter() at the start, and when the outputs began
    outputs_started: float


def _drive(cfg: DemoConfig, scenario: str, seeds: dict, cache: Cache) -> Drive:
    return generate_drive(scenario, sensor=cfg.sensor, truth=cfg.truth, duration=cfg.duration,
                          seed=seeds["drive_seed"], unit_seed=seeds["unit_seed"], cache=cache,
                          sensor_overrides=cfg.sensor_overrides or None)


#: the trainers :attr:`DemoConfig.first_order_epochs` caps
FIRST_ORDER = ("gd", "adam")


def first_order_options(cfg: DemoConfig) -> dict:
    """``calibrate``'s ``options`` for the chosen first-order trainers: their epoch cap (none without one)."""
    if cfg.first_order_epochs is None:
        return {}
    return {t: {"epochs": int(cfg.first_order_epochs)} for t in parse_trainers(cfg.trainers) if t in FIRST_ORDER}


def _calibrate(cfg: DemoConfig, train: list, test: Drive, seeds: dict, turn_on) -> CalibrationReport:
    return calibrate(train, trainers=cfg.trainers, reference=cfg.reference, axes=cfg.axes,
                     features=cfg.features, hidden=cfg.hidden, test=[test], options=first_order_options(cfg) or None,
                     seed=seeds["weights_seed"], floor=oracle_floor, timing=cfg.timing, turn_on_sigma=turn_on)


def first_order_budget(cfg: DemoConfig, reports) -> dict:
    """What the epoch cap did, per capped trainer over the repeats: ``n``, ``capped`` (repeats it
    stopped), ``improving`` (of those, the repeats whose best validation epoch was the last: still
    improving at the cap), ``best_min``/``best_max`` (best validation epochs), ``epochs`` (run, per repeat)."""
    out: dict = {"epochs": cfg.first_order_epochs, "trainers": {}}
    for t in FIRST_ORDER:
        ms = [rep.models[t] for rep in reports if t in rep.models]
        if not ms:
            continue
        capped = [m.stop_reason == "epochs" for m in ms]
        best = [int(m.best_iteration) for m in ms]
        out["trainers"][t] = {"n": len(ms), "capped": sum(capped),
                              "improving": sum(c and b == int(m.iterations) for c, b, m in zip(capped, best, ms)),
                              "best_min": min(best), "best_max": max(best), "best": best,
                              "epochs_run": [int(m.iterations) for m in ms]}
    return out


def _drive_task(task) -> Drive:
    """A worker's drive (module-level: the pool pickles it by name); the cache is the default folder (this
    process's environment, passed to each worker)."""
    cfg, scenario, seeds = task
    return _drive(cfg, scenario, seeds, Cache())


def _calibrate_task(task) -> CalibrationReport:
    return _calibrate(*task)


def _run_serial(cfg: DemoConfig, turn_on, timings: dict) -> list[tuple[list, Drive, CalibrationReport]]:
    """Every repeat in this process, one after another: the reference :func:`_run_pool` must equal."""
    cache = Cache()
    out = []
    for r in range(cfg.repeats):
        seeds = cfg.seeds(r)
        _announce(cfg, r, seeds)
        t = time.perf_counter()
        train = [_drive(cfg, s, seeds, cache) for s in cfg.train]
        test = _drive(cfg, cfg.test, seeds, cache)
        timings["drive_s"] += time.perf_counter() - t
        t = time.perf_counter()
        out.append((train, test, _calibrate(cfg, train, test, seeds, turn_on)))
        timings["calibrate_s"] += time.perf_counter() - t
    return out


def _run_pool(cfg: DemoConfig, turn_on, timings: dict) -> list[tuple[list, Drive, CalibrationReport]]:
    """The repeats on ``cfg.workers`` processes: every drive is submitted first (repeat by repeat, so the
    manoeuvres that drive one path at every seed find their truth cached), and a repeat's fit as soon as
    its drives are in; the fits are deterministic and single-threaded in either case, so the reports are
    those of :func:`_run_serial`. ``timings``: ``drive_s`` the wall time until the last drive was in,
    ``calibrate_s`` the rest."""
    t0 = time.perf_counter()
    pool = WorkerPool(cfg.workers, preload=(__name__,))
    try:
        drives, fits, waiting = {}, {}, {}
        for r in range(cfg.repeats):
            seeds = cfg.seeds(r)
            _announce(cfg, r, seeds)
            for j, s in enumerate((*cfg.train, cfg.test)):
                waiting[pool.submit(_drive_task, (cfg, s, seeds))] = ("drive", r, j)
        n_drives = len(cfg.train) + 1
        while waiting:
            done, _ = cf.wait(waiting, return_when=cf.FIRST_COMPLETED)
            for fut in done:
                kind, r, j = waiting.pop(fut)
                if kind == "fit":
                    fits[r] = fut.result()
                    continue
                drives[r, j] = fut.result()
                if all((r, i) in drives for i in range(n_drives)):
                    if len(drives) == cfg.repeats * n_drives:
                        timings["drive_s"] = time.perf_counter() - t0
                    train = [drives[r, i] for i in range(n_drives - 1)]
                    waiting[pool.submit(_calibrate_task, (cfg, train, drives[r, n_drives - 1], cfg.seeds(r),
                                                               turn_on))] = ("fit", r, 0)
    except cf.process.BrokenProcessPool:
        raise RuntimeError("a demo worker process died (out of memory? a crash in native code?); rerun with "
                           "--workers 1") from None
    finally:
        pool.close()
    timings["calibrate_s"] = time.perf_counter() - t0 - timings["drive_s"]
    return [([drives[r, i] for i in range(n_drives - 1)], drives[r, n_drives - 1], fits[r]) for r in range(cfg.repeats)]


def _auto_workers(cfg: DemoConfig) -> int:
    """:data:`AUTO_WORKERS` when some drive of the demo has to be simulated (its highway-env path or its dynamic
    truth is not cached), else 1."""
    if AUTO_WORKERS == 1:
        return 1
    cache = Cache()
    todo = sum(not drive_is_cheap(s, seed=cfg.seeds(r)["drive_seed"], duration=cfg.duration, truth=cfg.truth,
                                  cache=cache)
               for r in range(cfg.repeats) for s in dict.fromkeys((*cfg.train, cfg.test)))
    log(f"demo: {todo} drive(s) to simulate: {AUTO_WORKERS if todo else 1} process(es)"
        + ("" if todo else " (every drive's path and truth is cached; --workers K to choose)"))
    return AUTO_WORKERS if todo else 1


def _announce(cfg: DemoConfig, r: int, seeds: dict) -> None:
    log(f"demo: repeat {r + 1}/{cfg.repeats}: training on {'+'.join(cfg.train)}, testing on {cfg.test} "
        f"({cfg.truth} truth, '{cfg.sensor}' unit {seeds['unit_seed']}, drive seed {seeds['drive_seed']})")


def run_demo(cfg: DemoConfig) -> DemoRun:
    """Generate every repeat's drives, train and score every trainer, write every output but the recording."""
    cfg = cfg.validate()
    # features the part cannot feed (full+gyro without a gyro) are refused before any drive is simulated
    check_features(cfg.sensor, cfg.features, cfg.axes, cfg.sensor_overrides or None)
    cfg.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    workers = cfg.workers if cfg.workers is not None else _auto_workers(cfg)
    cfg = replace(cfg, workers=workers)
    timings = {"drive_s": 0.0, "calibrate_s": 0.0, "workers": workers}
    # the datasheet's turn-on repeatability: what a user knows about the next power cycle's bias
    turn_on = turn_on_sigma(cfg.sensor, cfg.axes, cfg.sensor_overrides or None)
    runs = (_run_pool if workers > 1 else _run_serial)(cfg, turn_on, timings)
    reports, labels, tests = [], [], []
    for r, (train, test, report) in enumerate(runs):
        seeds = cfg.seeds(r)
        reports.append(report)
        labels.append({"repeat": r, **seeds, "label": f"seed {seeds['drive_seed']}",
                       "train": [_describe(d) for d in train], "test": [_describe(test)]})
        tests.append(test)
    first_test = tests[0]
    summary = aggregate(reports, labels)
    # the online protocol on the same models (no retraining): what a causal estimate of each test
    # drive's new power-up offset buys over the static map
    rescored = [] if cfg.online == "none" else [
        rescore(rep, [test], cfg.online, gravity=(test.meta.get("vehicle") or {}).get("gravity", STANDARD_GRAVITY))
        for rep, test in zip(reports, tests)]
    online = aggregate(rescored, labels) if rescored else None
    # what the estimator had to work with: standstill rows (standstill) per repeat's test drive
    online_drives = [(rep.info.get("online_drives") or [{}])[0] for rep in rescored]

    t2 = time.perf_counter()
    report = reports[0]
    drive_path = first_test.save(cfg.out / "drive.parquet")
    model_path = report.models["lm"].save(cfg.out / "lm.model.npz") if "lm" in report.models else None
    plot_report(report, cfg.out / "comparison.png", summary_rows=summary.rows,
                online_rows=None if online is None else online.rows, online_method=cfg.online, floor_of=protocol_floor)
    return DemoRun(cfg=cfg, drive=first_test, report=report, summary=summary, online=online,
                   online_drives=online_drives, budget=first_order_budget(cfg, reports), drive_path=drive_path,
                   plot_path=cfg.out / "comparison.png", model_path=model_path, recording=cfg.out / "recording.rrd",
                   timings=timings, started=t0, outputs_started=t2)


def _describe(d: Drive) -> dict:
    """Which drive it was: enough to regenerate it (``meta["seeds"]``) and its length."""
    seeds = d.meta.get("seeds") or {}
    return {"scenario": d.meta.get("scenario"), "seed": seeds.get("seed"), "unit_seed": seeds.get("unit_seed"),
            "power_up": seeds.get("power_up"), "rows": d.n, "duration_s": float(d.duration)}


def finish_demo(run: DemoRun) -> dict:
    """Write ``results.json`` once the recording is written; return it (the ``demo --json`` object):
    ``results`` (summary rows, :func:`accelcal.evaluate.repeat.aggregate`), ``repeats`` (each repeat's
    seeds, drives and rows), ``wins``, and ``first_repeat`` (repeat 0's full report: its info and the
    table of the calibration whose model, plot and recording are written)."""
    cfg, timings = run.cfg, dict(run.timings)
    now = time.perf_counter()
    timings["outputs_s"] = now - run.outputs_started
    timings["total_s"] = now - run.started
    out = {**run.summary.to_dict(), "drive": str(run.drive_path), "plot": str(run.plot_path),
           "recording": str(run.recording), "model": str(run.model_path) if run.model_path else None,
           "train_scenarios": list(cfg.train), "test_scenario": cfg.test, "sensor": cfg.sensor,
           "sensor_overrides": dict(cfg.sensor_overrides), "truth": cfg.truth, "seed": cfg.seed, "features": cfg.features,
           "hidden": list(cfg.hidden), "axes": cfg.axes, "reference": cfg.reference,
           "first_repeat": {"info": run.report.info, "features": run.report.feature_spec,
                            "table": run.report.table()},
           "timings": timings, "table": run.summary.table(), "first_order_epochs": cfg.first_order_epochs,
           "online": None if run.online is None else {"method": cfg.online, **run.online.to_dict(),
                                                      "estimator": run.online_drives, "table": run.online.table()}}
    out["summary"] = summarize_demo(out, run.budget)
    write_json(cfg.out / "results.json", out)
    return out
