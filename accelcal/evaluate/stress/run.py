"""Running a sweep: validate, open the store, pre-build drives, evaluate cells.

Backends (same cells, same records, same numbers):

* ``local`` -- a ``concurrent.futures.ProcessPoolExecutor`` with ``workers`` processes
  (``workers=1`` is the serial reference: one worker process, the same environment as
  the parallel case): :class:`accelcal.evaluate.pool.WorkerPool`, forked from a fork server that
  imported torch, MuJoCo and highway-env once (``spawn`` where there is no fork server);
* ``ray`` -- every cell a Ray task (``num_cpus=1``), on a local Ray started here
  with ``num_cpus=workers`` or on the cluster at ``ray_address``; ``ray`` is the
  optional extra ``pip install 'accelcal[ray]'`` and imported only when chosen.
  On a cluster every node needs accelcal installed and, for cache hits, the
  cache folder on a shared file system (otherwise each node builds its own
  entries; the cache is content-addressed, so the numbers are the same);
* ``inline`` -- in this process, one cell after another (debugging, notebooks);
  torch runs on one thread per cell, but the process's BLAS thread count is left as
  the caller set it, so bit-identity with the other backends holds where BLAS is
  single-threaded (``OMP_NUM_THREADS=1``, as in the test suite).

Evaluators (``spec.evaluator``): ``calib`` (:mod:`.calib_eval`, the real one),
``synthetic`` (:mod:`.synthetic`, a closed form for testing the machinery), or any
importable module with ``check(spec)``, ``build_drive(scenario, seed, settings,
options, cache_dir)`` and ``evaluate(task) -> {"rows", "sim_s", "train_s"}``.

Determinism: a cell's numbers depend on its coordinates and seeds only. No RNG
state is shared; BLAS/OpenMP/torch run one thread per worker (set in the worker's
environment before numpy/torch load, and ``torch.set_num_threads(1)``), so a
reduction never changes order with the worker count.

Drives: phase 1 builds every (scenario, seed) reference path + truth of the
pending cells into the content-addressed cache, one task per distinct key, so no
two workers ever build the same entry at once and each is simulated once per
sweep; phase 2 evaluates the cells, which then read the cache.

Order: cells are submitted longest first when the evaluator offers ``cost(cell,
settings)`` (longest-processing-time-first scheduling, Graham 1969: the last cells
to start are the short ones, so no worker idles for long at the end while another
finishes a long cell). Numbers never depend on the order; the store is keyed by
cell id and the summary sorts by the spec's order.

Progress (:mod:`.progress`): a tqdm bar with ETA on a terminal, otherwise one summary line per 10
finished cells (done / total, failed, elapsed, ETA, the worst cell so far), never a line per cell.

Records are appended by this (the driver) process as cells finish; a killed sweep
loses only the cells in flight, and ``resume=True`` runs only the missing ones.
"""
from __future__ import annotations

import concurrent.futures as cf
import contextlib
import importlib
import os
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from accelcal.core.version import __version__
from accelcal.core.errors import BadInput
from accelcal.core.progress import log as _log
from accelcal.evaluate.pool import THREAD_ENV, WorkerPool
from accelcal.evaluate.stress.grid import Cell, drive_keys, expand
from accelcal.evaluate.stress.progress import Progress, resolve_mode
from accelcal.evaluate.stress.spec import EVALUATORS, SweepSpec
from accelcal.evaluate.stress.store import ResultStore

BACKENDS = ("local", "ray", "inline")
ROW_KEYS = ("axis", "rmse", "raw_rmse", "reduction_pct", "floor_static", "floor_filtered", "max_error", "iterations",
            "seconds", "stop_reason", "scored_against", "out_of_envelope_pct", "truth_rms", "noise_rms", "unexcited",
            "sigma_mean", "coverage_2sigma", "floor_blind", "raw_beats_floor_blind", "online", "beats_floor")


# -- evaluators -----------------------------------------------------------------------
def load_evaluator(name: str, source: str = "spec"):
    """The evaluator module for ``name`` (``calib``, ``synthetic`` or a module path)."""
    modname = EVALUATORS.get(name, name)
    try:
        mod = importlib.import_module(modname)
    except ImportError as exc:
        raise BadInput(f"cannot import evaluator module {modname!r} ({exc})", source=source,
                       field="evaluator") from None
    for attr in ("check", "evaluate", "build_drive"):
        if not callable(getattr(mod, attr, None)):
            raise BadInput(f"evaluator module {modname!r} has no function {attr}()", source=source,
                           field="evaluator")
    return mod


def _warm_up(evaluator: str) -> None:
    """A local pool worker's start-up (:func:`accelcal.evaluate.pool.worker_init`): the evaluator's imports
    (``warm_up()``), so a worker's one-off start-up cost lands on no cell."""
    warm = getattr(load_evaluator(evaluator), "warm_up", None)
    if callable(warm):
        warm()


def _clean(x):
    """JSON-safe scalar: numpy -> Python, non-finite floats -> None (JSON has no NaN)."""
    if hasattr(x, "item") and not isinstance(x, (list, dict, str)):
        x = x.item()
    if isinstance(x, float) and (x != x or x in (float("inf"), float("-inf"))):
        return None
    return x


def execute(task: dict) -> dict:
    """Evaluate one cell (in a worker); never raises: an exception becomes a failed record."""
    cell = task["cell"]
    t0 = time.perf_counter()
    rows, sim_s, train_s, status, error = [], None, None, "ok", None
    try:
        ev = load_evaluator(task["evaluator"])
        out = ev.evaluate(task)
        rows = [{k: _clean(r.get(k)) for k in ROW_KEYS} for r in out["rows"]]
        sim_s, train_s = _clean(out.get("sim_s")), _clean(out.get("train_s"))
        if not rows:
            raise RuntimeError("the evaluator returned no rows")
    except Exception as exc:  # a failing cell must not stop the sweep
        status, rows = "failed", []
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        error = f"{type(exc).__name__}: {msg}" if msg else type(exc).__name__
        if os.environ.get("ACCELCAL_DEBUG"):
            traceback.print_exc()
    return _record(cell, status=status, error=error, rows=rows, sim_s=sim_s, train_s=train_s,
                   wall_s=time.perf_counter() - t0)


def _record(cell: dict, *, status: str, error: str | None, rows=(), sim_s=None, train_s=None,
            wall_s=None) -> dict:
    """One results.jsonl line (the format: :mod:`accelcal.evaluate.stress.store`)."""
    return {"cell": cell["cell"], "status": status, "error": error, "scenario": cell["scenario"],
            "sensor": cell["sensor"], "label": cell["label"], "seed": cell["seed"], "trainer": cell["trainer"],
            "protocol": cell["protocol"], "params": cell["params"], "train_scenarios": cell["train_scenarios"],
            "software_version": __version__, "rows": list(rows), "sim_s": sim_s, "train_s": train_s,
            "wall_s": wall_s}


def build(task: dict) -> dict:
    """Phase 1: put one (scenario, seed) drive into the cache; errors are left for the cells to report."""
    t0 = time.perf_counter()
    error = None
    try:
        load_evaluator(task["evaluator"]).build_drive(task["scenario"], task["seed"], task["settings"],
                                                      task["options"], task["cache_dir"])
    except Exception as exc:
        error = f"{type(exc).__name__}: {exc}"
    return {"scenario": task["scenario"], "seed": task["seed"], "seconds": time.perf_counter() - t0,
            "error": error}


# -- backends ---------------------------------------------------------------------------
class _Inline:
    def map(self, fn, tasks):
        for t in tasks:
            yield t, fn(t)

    def close(self):
        pass


class _Local:
    """The local backend: a :class:`accelcal.evaluate.pool.WorkerPool` whose fork server also imports
    the evaluator and whose workers run its ``warm_up()``; results as the cells finish."""

    def __init__(self, workers: int, evaluator: str | None = None):
        modname = EVALUATORS.get(evaluator, evaluator) if evaluator is not None else None
        self.pool = WorkerPool(workers, preload=(modname,) if modname else (),
                               setup=_warm_up if evaluator is not None else None,
                               setup_args=(evaluator,) if evaluator is not None else ())

    def map(self, fn, tasks):
        futures = {self.pool.submit(fn, t): t for t in tasks}
        try:
            for fut in cf.as_completed(futures):
                try:
                    res = fut.result()
                except cf.process.BrokenProcessPool:
                    raise RuntimeError("a worker process died (out of memory? a crash in native code?); the "
                                       "finished cells are stored: rerun with --resume") from None
                yield futures[fut], res
        finally:
            for f in futures:
                f.cancel()

    def close(self):
        self.pool.close()


def import_ray():
    try:
        import ray  # an optional extra, imported only for --backend ray
    except ImportError:
        raise BadInput("the ray backend needs the optional extra: pip install 'accelcal[ray]' "
                       "(or pip install 'ray[default]')", field="--backend") from None
    return ray


class _Ray:
    def __init__(self, workers: int, address: str | None):
        ray = import_ray()
        self.ray = ray
        self.owned = not ray.is_initialized()
        if self.owned:
            kw = dict(include_dashboard=False, log_to_driver=False,
                      runtime_env={"env_vars": dict(THREAD_ENV)})
            if address:
                ray.init(address=address, **kw)
            else:
                ray.init(num_cpus=workers, **kw)
        self._remote = {}

    def map(self, fn, tasks):
        ray = self.ray
        remote = self._remote.get(fn)
        if remote is None:
            remote = self._remote[fn] = ray.remote(num_cpus=1, max_retries=0)(fn).options(
                runtime_env={"env_vars": dict(THREAD_ENV)})
        pending = {remote.remote(t): t for t in tasks}
        try:
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    t = pending.pop(ref)
                    try:
                        res = ray.get(ref)
                    except Exception as exc:   # worker died / system error: that cell failed
                        if fn is not execute:
                            raise
                        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
                        res = _record(t["cell"], status="failed", error=f"{type(exc).__name__}: {first}")
                    yield t, res
        finally:
            for ref in pending:
                with contextlib.suppress(Exception):
                    ray.cancel(ref)

    def close(self):
        if self.owned:
            self.ray.shutdown()


def _make_backend(backend: str, workers: int, ray_address: str | None, evaluator: str | None = None):
    if backend == "inline":
        return _Inline()
    if backend == "local":
        return _Local(workers, evaluator)
    return _Ray(workers, ray_address)


# -- the sweep --------------------------------------------------------------------------
@dataclass
class SweepOutcome:
    out: Path
    spec: SweepSpec
    cells: list[Cell]
    records: dict[str, dict]               # cell id -> record (all finished cells, old and new)
    ran: int = 0                           # cells evaluated by this call
    skipped: int = 0                       # cells already in the store (resume)
    timings: dict = field(default_factory=dict)

    @property
    def failed(self) -> int:
        return sum(1 for r in self.records.values() if r["status"] != "ok")


def validate(spec: SweepSpec, *, workers: int = 1, backend: str = "local"):
    """Every check that must pass before any work starts; returns the evaluator module."""
    if backend not in BACKENDS:
        raise BadInput(f"unknown backend {backend!r} (known: {', '.join(BACKENDS)})", field="--backend")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise BadInput(f"must be an integer >= 1, got {workers!r}", field="--workers")
    if backend == "ray":
        import_ray()
    ev = load_evaluator(spec.evaluator, spec.source)
    ev.check(spec)
    cells = expand(spec)
    if not cells:
        raise BadInput("the grid has no cells", source=spec.source)
    return ev, cells


def run_sweep(spec: SweepSpec, out: str | os.PathLike, *, workers: int = 1, backend: str = "local",
              resume: bool = False, cache_dir: str | os.PathLike | None = None, ray_address: str | None = None,
              log: Callable[[str], None] | None = _log, progress: str = "auto", progress_stream=None) -> SweepOutcome:
    """Run (or resume) the sweep ``spec`` into the folder ``out``; see the module docstring.

    ``progress`` (:mod:`.progress`): ``auto`` (a bar on a terminal, a line per 10 cells otherwise),
    ``bar``, ``lines`` or ``off``; ``log=None`` is silent as well. ``progress_stream``: where the bar
    goes (default stderr)."""
    mode = "off" if log is None else resolve_mode(progress, progress_stream)
    log = log or (lambda msg: None)
    ev, cells = validate(spec, workers=workers, backend=backend)
    if cache_dir is None and hasattr(ev, "default_cache_dir"):
        cache_dir = ev.default_cache_dir()
    cache_dir = str(Path(cache_dir).resolve()) if cache_dir is not None else None
    out = Path(out)
    store = ResultStore.open(out, spec, [c.id for c in cells], resume=resume)
    outcome = SweepOutcome(out, spec, cells, store.records)
    try:
        pending = [c for c in cells if c.id not in store.records]
        outcome.skipped = len(cells) - len(pending)
        if outcome.skipped:
            log(f"stress: {outcome.skipped} of {len(cells)} cells already in {out}, running {len(pending)}")
        t_start = time.perf_counter()
        if not pending:
            outcome.timings = {"build_s": 0.0, "cells_s": 0.0, "wall_s": 0.0}
            return outcome
        settings, options = spec.settings(), spec.options
        keys = list(dict.fromkeys(k for c in pending for k in drive_keys(c, spec)))
        backend_obj = _make_backend(backend, workers, ray_address, spec.evaluator)
        try:
            build_tasks = [{"evaluator": spec.evaluator, "scenario": s, "seed": seed, "settings": settings,
                            "options": options, "cache_dir": cache_dir} for s, seed in keys]
            build_s = 0.0
            # piped, the drive phase says one line when done (its count, the cells to come, where)
            bar = Progress(len(build_tasks), what="drives", mode=mode, log=log, stream=progress_stream,
                           every=max(1, len(build_tasks)),
                           note=f"for {len(pending)} cells ({backend}, {workers} worker(s), cache {cache_dir})")
            try:
                for _, res in backend_obj.map(build, build_tasks):
                    build_s += res["seconds"]
                    bar.update(failed=bool(res["error"]))
                    if res["error"]:   # the cells of this drive will fail and say why; one line here
                        log(f"stress: drive {res['scenario']} seed {res['seed']} failed to build: {res['error']}")
            finally:
                bar.close()
            t_cells = time.perf_counter()
            tasks = [{"evaluator": spec.evaluator, "cell": c.to_dict(), "settings": settings, "options": options,
                      "cache_dir": cache_dir} for c in pending]
            cost = getattr(ev, "cost", None)
            if callable(cost):
                tasks.sort(key=lambda t: -cost(t["cell"], settings))   # stable: ties keep the spec order
            n = 0
            bar = Progress(len(tasks), what="cells", mode=mode, log=log, stream=progress_stream,
                           already=outcome.skipped)
            try:
                for task, rec in backend_obj.map(execute, tasks):
                    store.append(rec)
                    n += 1
                    outcome.ran = n
                    bar.update(rec, failed=rec["status"] != "ok")
            finally:
                bar.close()
            t_last = time.perf_counter()
        finally:
            backend_obj.close()
        t_end = time.perf_counter()
        # cells_s: from the first cell submitted to the last result stored; the pool's start-up
        # (in build_s) and shut-down (shutdown_s) are once per sweep, not per cell
        outcome.timings = {"build_s": t_cells - t_start, "build_task_s": build_s, "cells_s": t_last - t_cells,
                           "shutdown_s": t_end - t_last, "wall_s": t_end - t_start}
    finally:
        store.close()
    return outcome
