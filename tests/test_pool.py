"""The campaigns' one pool (accelcal.evaluate.pool, issue 35): workers forked from the fork server with the
caller's environment and one BLAS/torch thread, the caller's environment restored on close, the ladder on it
with the serial numbers, and no arrow from the evaluation layer's top-level modules into its stress room."""
from __future__ import annotations

import ast
import json
import multiprocessing as mp
import os
from pathlib import Path

import pytest
import torch

from accelcal.evaluate import ladder
from accelcal.evaluate import pool as pool_mod
from accelcal.evaluate.pool import THREAD_ENV, WorkerPool
from test_ladder import SMALL

ROOT = Path(__file__).resolve().parents[1]


def test_workers_get_the_callers_environment_and_one_thread(monkeypatch):
    # set after any fork server of this process started: it reaches the workers through worker_init only
    monkeypatch.setenv("ACCELCAL_POOL_PROBE", "set-late")
    monkeypatch.setenv("OMP_NUM_THREADS", "7")
    with WorkerPool(2) as pool:
        assert os.environ["OMP_NUM_THREADS"] == "1"          # the fork server starts with one thread too
        pids = {f.result() for f in [pool.submit(os.getpid) for _ in range(8)]}
        parents = {f.result() for f in [pool.submit(os.getppid) for _ in range(4)]}
        probe = pool.submit(os.getenv, "ACCELCAL_POOL_PROBE").result()
        threads = {k: pool.submit(os.getenv, k).result() for k in THREAD_ENV}
        torch_threads = pool.submit(torch.get_num_threads).result()
        in_order = list(pool.map(abs, [-3, -1, -2]))
    assert os.environ["OMP_NUM_THREADS"] == "7"              # restored on close
    assert os.getpid() not in pids and 1 <= len(pids) <= 2
    if "forkserver" in mp.get_all_start_methods():           # forked from the server, not from this process
        assert len(parents) == 1 and os.getpid() not in parents
    assert probe == "set-late"
    assert threads == THREAD_ENV and torch_threads == 1
    assert in_order == [3, 1, 2]


def test_spawn_where_there_is_no_fork_server(monkeypatch):
    """Without a fork server (Windows) the workers are spawned by this process, with the same start-up."""
    monkeypatch.setattr(pool_mod.mp, "get_all_start_methods", lambda: ["spawn"])
    assert pool_mod.pool_context().get_start_method() == "spawn"
    monkeypatch.setenv("ACCELCAL_POOL_PROBE", "spawned")
    with WorkerPool(1) as pool:
        assert pool.submit(os.getppid).result() == os.getpid()
        assert pool.submit(os.getenv, "ACCELCAL_POOL_PROBE").result() == "spawned"
        assert pool.submit(os.getenv, "OMP_NUM_THREADS").result() == "1"


def test_close_ends_the_workers():
    pool = WorkerPool(2)
    pids = {f.result() for f in [pool.submit(os.getpid) for _ in range(6)]}
    pool.close()
    if Path("/proc").is_dir():
        alive = [p for p in pids if Path(f"/proc/{p}").exists()
                 and Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"]
        assert not alive


def test_bad_worker_count_is_refused():
    for bad in (0, -1, True, 1.5):
        with pytest.raises(ValueError):
            WorkerPool(bad)


def test_no_top_level_evaluate_module_imports_the_stress_room():
    """The pool used to live in evaluate/stress/run.py and demo / paper reached it from above: a two-way
    arrow between accelcal.evaluate and accelcal.evaluate.stress. Only the stress room imports itself."""
    bad = []
    for p in sorted((ROOT / "accelcal" / "evaluate").glob("*.py")):
        for node in ast.walk(ast.parse(p.read_text(), str(p))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            if isinstance(node, ast.ImportFrom) and node.module == "accelcal.evaluate":
                names += [f"accelcal.evaluate.{a.name}" for a in node.names]
            bad += [f"{p.name}:{node.lineno} imports {n}" for n in names
                    if n == "accelcal.evaluate.stress" or n.startswith("accelcal.evaluate.stress.")]
    assert not bad, bad


# the ladder test's small spec, shorter drives (this test runs it twice)
TINY = SMALL.replace('name = "tiny"', 'name = "tiny-pool"').replace("duration = 20.0", "duration = 12.0")
assert TINY != SMALL


def test_the_ladder_on_the_pool_gives_the_serial_numbers(tmp_path):
    """Every cell of a small ladder on two workers, bit for bit those of one process."""
    spec_path = tmp_path / "tiny.toml"
    spec_path.write_text(TINY)
    spec = ladder.load_ladder(str(spec_path))
    cache = str(tmp_path / "cache")
    serial = ladder.run_ladder(spec, workers=1, cache_dir=cache)
    pooled = ladder.run_ladder(spec, workers=2, cache_dir=cache)
    assert len(serial["cells"]) == 4
    assert json.dumps(pooled, sort_keys=True) == json.dumps(serial, sort_keys=True)
