"""The built wheel, installed outside the checkout: one package name, presets inside it.

Slow (a wheel build and a venv): ``make test-slow``. The fresh venv borrows the test venv's
third-party packages through a ``.pth`` line (``.pth`` files in a directory added that way are
not processed, so the checkout's editable finder does not come along), and the wheel goes in
with ``--no-deps``; everything of accelcal it runs comes from the wheel.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    work = tmp_path_factory.mktemp("wheel")
    # Build from a copy of the files git would commit: a build/ folder left in the checkout
    # by an earlier build would otherwise hide a file the package configuration leaves out.
    src = work / "src"
    listed = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=REPO, check=True,
                            capture_output=True, text=True).stdout.splitlines()
    for rel in listed:
        if (REPO / rel).is_file():
            (src / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / rel, src / rel)
    dist = work / "dist"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
                    "-w", str(dist), str(src)], check=True, cwd=work)
    wheel = next(dist.glob("accelcal-*.whl"))
    env_dir = work / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    py = env_dir / "bin" / "python"
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               check=True, capture_output=True, text=True).stdout.strip())
    (site / "borrowed.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps", str(wheel)],
                   check=True, cwd=work)
    run_dir = work / "elsewhere"
    run_dir.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH",)}
    env["ACCELCAL_CACHE"] = str(work / "cache")
    return py, env_dir / "bin" / "accelcal", run_dir, env, wheel


def _run(cmd, run_dir, env, **kw):
    return subprocess.run([str(c) for c in cmd], cwd=run_dir, env=env, capture_output=True, text=True, **kw)


def test_wheel_holds_the_presets_and_one_top_level_name(installed):
    import zipfile

    *_, wheel = installed
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names if not n.startswith("accelcal-")}
    assert tops == {"accelcal"}, tops
    for need in ("accelcal/models/car.xml", "accelcal/scenarios/merge.toml", "accelcal/sweeps/example.toml",
                 "accelcal/sim/sensor/presets/consumer.toml", "accelcal/calib/lm.py", "accelcal/core/drive.py"):
        assert need in names, need


def test_bare_folder_names_do_not_import_and_accelcal_comes_from_the_wheel(installed):
    py, _, run_dir, env, _ = installed
    for bare in ("sim", "calib"):
        r = _run([py, "-c", f"import {bare}"], run_dir, env)
        assert r.returncode != 0 and "ModuleNotFoundError" in r.stderr, (bare, r.stderr)
    r = _run([py, "-c", "import accelcal.sim.pipeline, accelcal.calib.lm, accelcal; print(accelcal.__file__)"],
             run_dir, env, check=True)
    assert str(REPO) not in r.stdout and "site-packages" in r.stdout, r.stdout


def test_drive_and_demo_run_from_another_directory(installed):
    _, exe, run_dir, env, _ = installed
    r = _run([exe, "drive", "--scenario", "merge", "--duration", "10", "--seed", "1", "--out", "m.parquet",
              "--json"], run_dir, env)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["rows"] > 0 and (run_dir / "m.parquet").exists()
    r = _run([exe, "demo", "--out", "demo"], run_dir, env)
    assert r.returncode == 0, r.stderr
    assert "lm" in r.stdout and (run_dir / "demo" / "drive.parquet").exists()
