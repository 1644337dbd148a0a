"""Plugin trainers (issue 41, README "Plugins"): the example package ``examples/accelcal-plugin-median``
installed by pip into a temporary target folder (the venv is not touched: every run that needs it is a
subprocess with that folder on PYTHONPATH, where ``importlib.metadata`` finds its entry point), listed in
``--help`` and ``--trainer all`` after the built-ins and run through calibrate, apply, export, stress and
paper; ``--trainer module:attr`` without an entry point; every way a plugin fails is exit 2 with one line
naming it and nothing written; and a plugin reads no truth (the poisoning of tests/test_truth_poisoning.py).

Each case is one subprocess running several commands (``accelcal.cli.main`` in a loop): torch is imported
once per case, not per command."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "accelcal-plugin-median"
BAD = Path(__file__).resolve().parent / "data" / "plugins"

#: runs each argv of argv[1] (a JSON list) through accelcal.cli.main; prints rc, stdout, stderr of each
DRIVER = """
import contextlib, io, json, sys
from accelcal.cli import main
out = []
for argv in json.loads(sys.argv[1]):
    o, e = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(o), contextlib.redirect_stderr(e):
        try:
            rc = main(argv)
        except SystemExit as exc:   # --help
            rc = exc.code
    out.append({"rc": rc, "out": o.getvalue(), "err": e.getvalue()})
print(json.dumps(out))
"""


def _env(*paths, **extra) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("ACCELCAL_TRAINERS", "PYTHONPATH")}
    env.update(PYTHONPATH=os.pathsep.join(str(p) for p in paths), OMP_NUM_THREADS="1", **extra)
    return env


def _run(cwd, argvs, *paths, **extra) -> list[dict]:
    p = subprocess.run([sys.executable, "-c", DRIVER, json.dumps(argvs)], cwd=cwd, env=_env(*paths, **extra),
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


def _one_line(r: dict) -> str:
    lines = [ln for ln in r["err"].strip().splitlines() if ln.strip()]
    assert r["rc"] == 2, r
    assert len(lines) == 1 and "Traceback" not in r["err"], r["err"]
    return lines[0]


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    """(folder with two short drives, the site folder the example is installed in, a folder holding its
    module alone: no metadata, no entry point)."""
    tmp = tmp_path_factory.mktemp("plugins")
    src = tmp / "src"
    shutil.copytree(EXAMPLE, src, ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    # from a copy: pip's build leaves build/ and egg-info beside the sources, never in the checkout
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation", "--no-index",
                    "--target", str(tmp / "site"), str(src)], check=True, capture_output=True, timeout=300)
    shutil.copytree(EXAMPLE / "accelcal_median", tmp / "bare" / "accelcal_median",
                    ignore=shutil.ignore_patterns("__pycache__"))
    from accelcal.sim.pipeline import generate_drive

    for s in (1, 2):
        generate_drive("stop-and-go", seed=s, unit_seed=3, sensor="consumer", duration=20.0).save(tmp / f"d{s}.parquet")
    return tmp, tmp / "site", tmp / "bare"


def test_the_example_plugin_is_listed_and_runs_through_calibrate_apply_export_stress_and_paper(work):
    tmp, site, _ = work
    r = _run(tmp, [["calibrate", "--help"],
                   ["calibrate", "d1.parquet", "--test", "d2.parquet", "--trainer", "all", "--epochs", "3", "--json"],
                   ["calibrate", "d1.parquet", "--trainer", "huber", "--save", "h.npz", "--json"],
                   ["apply", "h.npz", "d2.parquet", "--out", "a.parquet", "--json"],
                   ["export", "h.npz", "--format", "json", "--out", "h.json", "--json"],
                   ["stress", "--scenarios", "stop-and-go", "--sensors", "consumer", "--seeds", "1", "--trainers",
                    "fir,huber", "--duration", "15", "--out", "st", "--workers", "1", "--json", "--quiet"],
                   ["paper", "--repeat", "1", "--duration", "20", "--with", "huber", "--workers", "1", "--json",
                    "--quiet"]], site)
    assert all(x["rc"] == 0 for x in r), [x["err"][-500:] for x in r if x["rc"]]
    helptext = " ".join(r[0]["out"].split())
    assert "huber: robust affine (Huber IRLS, example plugin) [plugin accelcal_median.trainer:TRAINER]" in helptext
    rows = json.loads(r[1]["out"])["results"]
    order = list(dict.fromkeys(row["trainer"] for row in rows))
    assert order == ["lm", "gn", "gd", "adam", "linear", "fir", "none", "huber"]   # after the built-ins
    huber = [row for row in rows if row["trainer"] == "huber"]
    assert all(row["stop_reason"] == "plugin" and row["sigma_mean"] is not None for row in huber[:1])
    assert huber[0]["rmse"] < 0.5 * huber[0]["raw_rmse"]        # it calibrates (x: 0.011 against raw 0.109)
    applied = json.loads(r[3]["out"])
    assert applied["trainer"] == "huber" and applied["rmse"]["x"] < 0.5 * applied["raw_rmse"]["x"]
    doc = json.loads((tmp / "h.json").read_text())
    assert doc["kind"] == "plugin" and doc["linear"] is not None and doc["covariance"]["value"] is None
    cells = [json.loads(ln) for ln in (tmp / "st" / "results.jsonl").read_text().splitlines()]
    assert {c["trainer"] for c in cells} >= {"fir", "huber"} and all(c.get("status", "ok") == "ok" for c in cells)
    paper = json.loads(r[6]["out"])
    assert [row["method"] for row in paper["rows"]][-1] == "huber" and paper["rows"][-1]["rmse"]["mean"] > 0


def test_the_plugin_module_imports_no_torch(work):
    _, site, _ = work
    code = ("import sys, accelcal_median.trainer as t; assert t.TRAINER.name == 'huber'; "
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('torch', 'accelcal')); print(bad)")
    p = subprocess.run([sys.executable, "-c", code], env=_env(site), capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and p.stdout.strip() == "[]", p.stdout + p.stderr


def test_a_plugin_by_its_target_without_an_entry_point(work):
    tmp, _, src = work
    target = "accelcal_median.trainer:TRAINER"
    r = _run(tmp, [["calibrate", "d1.parquet", "--trainer", f"{target},fir", "--save", "t.npz", "--json"]], src)
    assert r[0]["rc"] == 0, r
    assert list(dict.fromkeys(row["trainer"] for row in json.loads(r[0]["out"])["results"])) == ["huber", "fir"]
    # a model file never makes accelcal import a module on its own: the plugin must be known here
    r = _run(tmp, [["apply", "t.npz", "d2.parquet", "--out", "t.parquet"]], src)
    line = _one_line(r[0])
    assert "plugin trainer 'huber'" in line and "ACCELCAL_TRAINERS=" + target in line
    assert not (tmp / "t.parquet").exists()
    r = _run(tmp, [["apply", "t.npz", "d2.parquet", "--out", "t.parquet", "--json"]], src, ACCELCAL_TRAINERS=target)
    assert r[0]["rc"] == 0 and json.loads(r[0]["out"])["trainer"] == "huber"


FAILURES = [  # (target, what the one line says)
    ("badplug:RAISES", "fit raised ZeroDivisionError: the plugin divided by zero"),
    ("badplug:NAN", "fit returned 12 non-finite parameter(s)"),
    ("badplug:SHAPE", "predict returned shape (1400, 7), expected (1400, 3)"),
    ("badplug:PREDICT_NAN", "predict returned 4200 non-finite value(s)"),
    ("badplug:NO_PREDICT", "its object has no method 'predict'"),
    ("badplug:MISSING", "module 'badplug' has no attribute 'MISSING'"),
    ("badimport:GOOD", "module 'badimport' does not import (ImportError: this plugin needs a package"),
    ("nosuchplugin.mod:X", "module 'nosuchplugin.mod' does not import (ModuleNotFoundError"),
]


def test_a_failing_plugin_is_one_line_naming_it_and_nothing_written(work):
    tmp, _, _ = work
    argvs = [["calibrate", "d1.parquet", "--trainer", t, "--save", f"f{i}.npz", "--plot", f"f{i}.png"]
             for i, (t, _) in enumerate(FAILURES)]
    argvs.append(["calibrate", "d1.parquet", "--trainer", "badplug:NO_AFFINE", "--save", "na.npz"])
    argvs.append(["export", "na.npz", "--format", "json", "--out", "na.json"])
    r = _run(tmp, argvs, BAD)
    for i, ((target, says), res) in enumerate(zip(FAILURES, r)):
        line = _one_line(res)
        assert "plugin trainer" in line and target in line and says in line, (target, line)
        assert not (tmp / f"f{i}.npz").exists() and not (tmp / f"f{i}.png").exists()
    assert r[-2]["rc"] == 0
    line = _one_line(r[-1])
    assert "plugin trainer 'no-affine'" in line and "no linear form" in line and not (tmp / "na.json").exists()


POISON = """
import sys, json
sys.path.insert(0, sys.argv[1])
import numpy as np
import poisoncase
from accelcal.calib.api import apply, calibrate
from accelcal.sim.pipeline import generate_drive
kw = dict(truth="kinematic", duration=20.0, unit_seed=3)
first, test = [generate_drive("stop-and-go", seed=s, sensor="consumer", **kw) for s in (1, 2)]
rng = np.random.default_rng(7)
bad = [poisoncase.poisoned(d, ("a_band_x",), rng) for d in (first, test)]
hit, found = poisoncase.poisoned.last
assert {"f_true_x", "a_kin_x", "w_true_x", "temp_true", "a_band_x"} <= set(hit) and len(found) >= 10
run = lambda tr, te: calibrate(tr, test=te, trainers=("accelcal_median.trainer:TRAINER", "linear"), reference="encoder",
                               axes="x", seed=0, turn_on_sigma=0.01, online="kalman")
clean, dirty = run([first, test], None), run(bad, None)
assert clean.rows[0]["rmse"] != dirty.rows[0]["rmse"]      # the poison reached what is scored
diff = poisoncase.same(poisoncase.model_state(clean.models["huber"]), poisoncase.model_state(dirty.models["huber"]), "m")
diff += poisoncase.same(clean.test["predictions"]["huber"], dirty.test["predictions"]["huber"], "pred")
for how in ("none", "standstill", "kalman"):
    diff += poisoncase.same(apply(clean.models["huber"], test, online=how), apply(dirty.models["huber"], bad[1], online=how),
                            "apply/" + how)
print(json.dumps({"diff": diff, "power_ups": clean.info["power_ups"],
                  "offsets": "drive_offsets" in clean.models["huber"].info}))
"""


def test_a_plugin_reads_no_truth(work):
    """Every truth column NaN (the scoring truth other finite values) and every realized parameter NaN:
    the plugin's model, test predictions and every apply output stay bit for bit (tests/poisoncase.py)."""
    _, _, src = work
    p = subprocess.run([sys.executable, "-c", POISON, str(Path(__file__).resolve().parent)], env=_env(src),
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out["power_ups"] == 2 and out["offsets"]       # two drives: the per-drive offsets were fitted too
    assert out["diff"] == [], out["diff"][:20]
