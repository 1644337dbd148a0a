"""A killed campaign leaves no workers behind (issue 23): ``kill -9`` and ``kill -TERM`` of `accelcal stress`,
and ``kill -9`` of `accelcal ladder` (on the same pool since issue 35), every process under it found by PID (the
pool's workers, the fork server they are forked from, the resource tracker), gone within 5 s."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _children(pid: int) -> set[int]:
    out = set()
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            fields = stat.rsplit(")", 1)[1].split()
            if int(fields[1]) == pid:
                out.add(int(d.name))
    return out


def _descendants(pid: int) -> set[int]:
    out, todo = set(), [pid]
    while todo:
        kids = _children(todo.pop()) - out
        out |= kids
        todo.extend(kids)
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"     # a zombie has exited (its parent reaps it)


#: a campaign that runs long enough on 2 workers to be killed mid-way: (command, its spec file's text)
CAMPAIGNS = {
    "stress": ("stress", 'name = "long"\nscenarios = ["brake", "slalom"]\nsensors = ["consumer"]\nseeds = 8\n'
                         'trainers = ["lm"]\ntruth = "kinematic"\nduration = 30.0\naxes = ["x"]\n'),
    "ladder": ("ladder", 'kind = "ladder"\nname = "long"\nsensor = "adxl355"\nvary = "scale.quadratic_pct_fs"\n'
                         'rungs = [0.0, 4.0]\ntrain = ["slalom", "accel-brake"]\ntest = "slalom"\nseeds = 6\n'
                         'hidden = 3\naxes = "y"\nduration = 30.0\n'),
}


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="finds the workers through /proc")
@pytest.mark.parametrize("campaign,sig", [("stress", signal.SIGKILL), ("stress", signal.SIGTERM),
                                          ("ladder", signal.SIGKILL)])
def test_workers_die_with_a_killed_sweep(tmp_path, campaign, sig):
    command, text = CAMPAIGNS[campaign]
    spec = tmp_path / "long.toml"
    spec.write_text(text)
    env = {**os.environ, "ACCELCAL_CACHE": str(tmp_path / "cache")}
    proc = subprocess.Popen([sys.executable, "-m", "accelcal.cli", command, str(spec), "--out", str(tmp_path / "o"),
                             "--workers", "2", "--quiet"], cwd=ROOT, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        workers: set[int] = set()
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            # the pool's 2 workers, plus the fork server they come from and the resource tracker
            workers = _descendants(proc.pid)
            if len(workers) >= 4:
                break
            time.sleep(0.2)
        assert proc.poll() is None and len(workers) >= 4, (proc.poll(), workers)
        time.sleep(1.0)
        os.kill(proc.pid, sig)
        proc.wait(timeout=10)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 5.0 and any(_alive(w) for w in workers):
            time.sleep(0.1)
        left = [w for w in workers if _alive(w)]
        assert not left, f"still alive {time.monotonic() - t0:.1f} s after {sig.name}: {left}"
    finally:
        if proc.poll() is None:
            proc.kill()
        for w in _descendants(proc.pid):
            try:
                os.kill(w, signal.SIGKILL)
            except OSError:
                pass
