"""The real evaluator (accelcal.sim.pipeline + accelcal.calib.api) inside the sweep: validation against the real
registries, protocols, determinism across backends; the full 2x2x2x2 sweep and a real kill test are slow."""
from __future__ import annotations

import inspect
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from accelcal.cli import main
from accelcal.core.errors import BadInput
from accelcal.evaluate.stress import (comparable, expand, load_spec_file, read_records, run_sweep, spec_from_mapping,
                                      validate)

ROOT = Path(__file__).resolve().parent.parent


def cache_dir(tmp_path):
    return tmp_path / "cache"


def by_cell(out):
    recs = read_records(Path(out) / "results.jsonl")
    assert len({r["cell"] for r in recs}) == len(recs)
    return {r["cell"]: comparable(r) for r in recs}


@pytest.mark.parametrize("flags, needle", [
    (["--scenarios", "brake,atlantis"], "atlantis"),
    (["--sensors", "automotive,potato"], "potato"),
    (["--trainers", "lm,sgd9000"], "sgd9000"),
    (["--vary", "noise.density_xx=50:500:3"], "density_xx"),
    (["--vary", "noise.density_ug=-5,50"], "noise.density_ug"),
    (["--vary", "drive.temp_wobble=1,2"], "drive.temp_wobble"),
    (["--vary", "noise.density_ug=500:50:3"], "min 500.0 > max 50.0"),
])
def test_real_registries_reject_bad_names_before_any_work(tmp_path, capsys, flags, needle):
    base = {"--scenarios": "brake,slalom", "--sensors": "automotive", "--seeds": "1", "--trainers": "lm"}
    args = dict(base)
    extra = []
    for i in range(0, len(flags), 2):
        if flags[i] in args:
            args[flags[i]] = flags[i + 1]
        else:
            extra += flags[i:i + 2]
    argv = ["stress", *[x for kv in args.items() for x in kv], *extra, "--out", str(tmp_path / "o")]
    t0 = time.perf_counter()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists() and time.perf_counter() - t0 < 30


NOISE_ONLY = {"preset": "ideal", "overrides": {"noise.enabled": True, "noise.density_ug": 300.0}}


def test_protocols_on_real_drives(tmp_path):
    """cross-unit differs from same only by the unit: with a unit-independent (noise-only) sensor the
    two agree up to the noise realization (each unit has its own noise streams, accelcal.sim.seeds);
    with a real part (unit-to-unit spread) deploying another unit's calibration costs several times
    the error."""
    spec = spec_from_mapping({"scenarios": ["brake", "slalom"], "sensors": [NOISE_ONLY, "automotive"],
                              "seeds": [0], "trainers": ["linear"], "duration": 20.0,
                              "protocols": ["same", "cross-unit", "cross-scenario"]})
    out = tmp_path / "o"
    oc = run_sweep(spec, out, backend="inline", cache_dir=cache_dir(tmp_path), log=None)
    recs = {(r["scenario"], r["label"], r["protocol"]): r for r in oc.records.values()}
    assert all(r["status"] == "ok" for r in recs.values()), [r["error"] for r in recs.values()]
    assert len(recs) == 2 * 2 * 3
    for scen in ("brake", "slalom"):
        noise = "ideal[noise.density_ug=300,noise.enabled=true]"
        # measured: 1 % (brake) and 4 % (slalom) apart with noise only, 10x apart for the automotive part
        assert recs[(scen, noise, "same")]["rows"][0]["rmse"] == \
            pytest.approx(recs[(scen, noise, "cross-unit")]["rows"][0]["rmse"], rel=0.1)
        assert recs[(scen, "automotive", "cross-unit")]["rows"][0]["rmse"] > \
            3 * recs[(scen, "automotive", "same")]["rows"][0]["rmse"]
        # cross-scenario trains on the other scenario
        assert recs[(scen, "automotive", "cross-scenario")]["train_scenarios"] == \
            [s for s in ("brake", "slalom") if s != scen]
    for r in recs.values():
        row = r["rows"][0]
        assert row["axis"] == "x" and row["rmse"] > 0 and row["raw_rmse"] > 0 and r["sim_s"] > 0
    # one truth entry per (scenario, seed): 12 cells, 2 sensors and 3 protocols share them
    cache = cache_dir(tmp_path)
    assert len(list((cache / "truth").rglob("*.json"))) == 2


def test_real_cells_are_identical_inline_and_in_two_workers(tmp_path):
    spec = spec_from_mapping({"scenarios": ["brake"], "sensors": ["automotive"], "seeds": [0, 1],
                              "trainers": ["lm"], "duration": 20.0})
    run_sweep(spec, tmp_path / "a", backend="inline", cache_dir=cache_dir(tmp_path), log=None)
    run_sweep(spec, tmp_path / "b", backend="local", workers=2, cache_dir=cache_dir(tmp_path), log=None)
    a, b = by_cell(tmp_path / "a"), by_cell(tmp_path / "b")
    # floor_filtered (a least-squares fit on the whole test drive, cross-drive, issue 16) and
    # sigma_mean (the pseudo-inverse of J^T J, calib/uncertainty.py): in this process numpy may have
    # loaded before conftest set one BLAS thread, and a threaded reduction moves their last bits
    # (measured 5e-15 relative on floor_filtered, 2e-15 on sigma_mean on an AMD EPYC); every trained
    # number stays bit-identical
    loose = ("floor_filtered", "sigma_mean")
    fa, fb = ({c: [r.pop(k) for r in rec["rows"] for k in loose] for c, rec in d.items()} for d in (a, b))
    assert len(a) == 2 and a == b
    assert fa.keys() == fb.keys() and all(fa[c] == pytest.approx(fb[c], rel=1e-9) for c in fa)
    assert all(r["status"] == "ok" and r["rows"][0]["iterations"] > 0 for r in a.values())


SMALL = {"scenarios": ["brake", "slalom"], "sensors": ["automotive", "consumer"], "seeds": 2,
         "trainers": ["lm", "linear"], "duration": 30.0}


@pytest.mark.slow
def test_full_small_sweep_serial_equals_parallel(tmp_path):
    spec = spec_from_mapping(SMALL)
    run_sweep(spec, tmp_path / "serial", workers=1, cache_dir=cache_dir(tmp_path), log=None)
    run_sweep(spec, tmp_path / "par", workers=2, cache_dir=cache_dir(tmp_path), log=None)
    a, b = by_cell(tmp_path / "serial"), by_cell(tmp_path / "par")
    assert len(a) == 16 and a == b and all(r["status"] == "ok" for r in a.values())


@pytest.mark.slow
def test_real_sweep_sigkill_and_resume(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('scenarios = ["brake", "slalom"]\nsensors = ["automotive", "consumer"]\nseeds = 2\n'
                 'trainers = ["lm", "linear"]\nduration = 30.0\n')
    out, ref = tmp_path / "killed", tmp_path / "ref"
    cache = ["--cache", str(cache_dir(tmp_path))]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "accelcal.cli", "stress", str(p), "--out", str(out),
                             "--workers", "2", *cache], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env=env, start_new_session=True)
    try:
        deadline = time.monotonic() + 300
        res = out / "results.jsonl"
        while time.monotonic() < deadline and proc.poll() is None:
            if res.exists() and res.read_bytes().count(b"\n") >= 3:
                break
            time.sleep(0.01)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    n_before = len(read_records(out / "results.jsonl"))
    assert 3 <= n_before < 16
    assert main(["stress", "--out", str(out), "--resume", "--workers", "2", *cache]) == 0
    assert main(["stress", str(p), "--out", str(ref), "--workers", "2", *cache]) == 0
    ids = {c.id for c in expand(spec_from_mapping(SMALL))}
    got = by_cell(out)
    assert set(got) == ids and got == by_cell(ref)


def test_roads_drivers_spec_is_valid():
    """sweeps/roads-drivers.toml: the driver styles and the roads of issue 17, one scenario per cell."""
    spec = load_spec_file(ROOT / "sweeps" / "roads-drivers.toml")
    _, cells = validate(spec)
    assert len(cells) == 45 and {c.scenario for c in cells} >= {"highway-calm", "highway-aggressive", "rough"}


def test_example_spec_and_its_commented_terms_are_valid(tmp_path):
    path = ROOT / "sweeps" / "example.toml"
    spec = load_spec_file(path)
    _, cells = validate(spec)
    assert len(cells) == 80
    # the commented-out [[vary]] blocks document keys a user may sweep: they must validate too
    text = "\n".join(line[2:] if line == "# [[vary]]" or line.startswith(("# key = ", "# values = "))
                     else line for line in path.read_text().splitlines())
    full = tmp_path / "example_full.toml"
    full.write_text(text)
    spec = load_spec_file(full)
    assert [v.key for v in spec.vary] == ["noise.density_ug", "flicker.b_ug",
                                          "misalignment.cross_axis_3sigma_pct", "drive.temp_swing_c"]
    validate(spec)


@pytest.mark.slow
@pytest.mark.ray
def test_real_sweep_on_ray_matches_local(tmp_path):
    ray = pytest.importorskip("ray")
    spec = spec_from_mapping(SMALL)
    run_sweep(spec, tmp_path / "local", workers=2, cache_dir=cache_dir(tmp_path), log=None)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        run_sweep(spec, tmp_path / "ray", workers=2, backend="ray", cache_dir=cache_dir(tmp_path), log=None)
    finally:
        ray.shutdown()
    a, b = by_cell(tmp_path / "local"), by_cell(tmp_path / "ray")
    assert len(a) == 16 and a == b and all(r["status"] == "ok" for r in a.values())


@pytest.mark.parametrize("protocol", ["cross-drive", "cross-unit", "same"])
def test_cross_drive_tests_on_an_independent_drive_of_the_unit(tmp_path, monkeypatch, protocol):
    """Issue 16: cross-drive trains on one drive and tests on another drive of the SAME unit (another
    seed and power-up: independent noise); cross-unit tells calibrate the other unit is on purpose."""
    from accelcal.evaluate.stress import calib_eval

    seen = {}

    class Report:
        rows = [{"trainer": "linear", "axis": "x", "rmse": 1.0}]

    def fake_calibrate(train, *, test, **kw):
        seen.update(train=[d.meta["seeds"] for d in train], test=[d.meta["seeds"] for d in test], kw=kw,
                    n=(sum(d.n for d in train), sum(d.n for d in test)))
        return Report()

    monkeypatch.setattr(calib_eval, "calibrate", fake_calibrate)
    spec = spec_from_mapping({"scenarios": ["brake"], "sensors": ["automotive"], "seeds": [4], "trainers": ["linear"],
                              "duration": 10.0, **({} if protocol == "cross-drive" else {"protocols": [protocol]})})
    cell = expand(spec)[0]
    assert cell.protocol == protocol
    calib_eval.evaluate({"cell": cell.to_dict(), "settings": spec.settings(), "options": {}, "cache_dir": None})
    (tr,), (te,) = seen["train"], seen["test"]
    if protocol == "cross-drive":
        assert (tr["seed"], te["seed"]) == (4, 1004) and tr["unit_seed"] == te["unit_seed"] == 4
        assert tr["power_up"] != te["power_up"] and seen["n"] == (1000, 1000)   # whole drives
        assert "allow_other_unit" not in seen["kw"]
    elif protocol == "cross-unit":
        assert tr["seed"] == te["seed"] == 4 and (tr["unit_seed"], te["unit_seed"]) == (4, 1004)
        from accelcal.calib.api import calibrate as real   # the flag is passed where calibrate has it
        assert seen["kw"].get("allow_other_unit") is ("allow_other_unit" in inspect.signature(real).parameters or None)
    else:
        assert tr == te and seen["n"] == (850, 150)   # one drive, 85 / 15


def test_a_sweep_runs_the_online_protocol_and_hashes_offline_as_before(tmp_path):
    """``online = "standstill"`` in a spec: every cell's test output corrected at the test drive's stops
    (issue 26); ``online = "none"`` hashes as a spec without the key (old sweep folders resume)."""
    base = {"scenarios": ["stop-and-go"], "sensors": ["automotive"], "seeds": [0], "trainers": ["linear"],
            "protocols": ["cross-drive"], "duration": 60.0}
    assert spec_from_mapping({**base, "online": "none"}).hash == spec_from_mapping(base).hash
    assert spec_from_mapping({**base, "online": "standstill"}).hash != spec_from_mapping(base).hash
    with pytest.raises(BadInput) as e:
        spec_from_mapping({**base, "online": "zupt"})
    assert e.value.field == "online" or "online" in str(e.value)
    got = {}
    for online in ("none", "standstill"):
        out = tmp_path / online
        run_sweep(spec_from_mapping({**base, "online": online}), out, backend="inline", cache_dir=cache_dir(tmp_path),
                  log=None)
        (rec,) = by_cell(out).values()
        got[online] = rec["rows"][0]
    assert got["standstill"]["online"] == "standstill" and got["none"]["online"] == "none"
    assert got["standstill"]["rmse"] < 0.8 * got["none"]["rmse"], (got["standstill"]["rmse"], got["none"]["rmse"])
