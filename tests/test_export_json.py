"""``accelcal export MODEL --format json`` (issue 41): the JSON document reproduces ``accelcal apply``'s
``a_cal`` to 1e-9 m/s^2 in a process that imports numpy alone (checked: no torch, accelcal, pyarrow or
scipy in ``sys.modules`` at its end), for linear, fir and lm with the default features and lm on the
paper's features (white-noise input, a delayed tap, the envelope extension); linear's band too. The
reproduction is :data:`NUMPY_ONLY`, the README's few lines, an implementation of its own (it reads the
JSON's formula, never accelcal's code)."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from accelcal.calib.api import apply, calibrate
from accelcal.calib.model import CalibrationModel
from accelcal.cli import main
from accelcal.core.record import calib_view
from accelcal.sim.pipeline import generate_drive

#: the README's numpy lines ("Exporting a calibration"), then the guard and the comparison
NUMPY_ONLY = r'''
import json, sys
import numpy as np

def a_cal(doc, cols):
    """a_cal (n, len(axes)) from the JSON document and the drive's columns (name -> 1-D array)."""
    n = len(cols["a_raw_x"])
    net = doc["network"]
    if net is None:                       # a linear form: a_cal = M (a_raw - b)
        M, b = np.array(doc["linear"]["M"]), np.array(doc["linear"]["b"])
        y = (np.stack([cols[c] for c in doc["linear"]["inputs"]], 1) - b) @ M.T
    else:
        X = []
        for f in net["inputs"]:
            if f["kind"] == "noise":
                X.append(np.random.default_rng(np.random.SeedSequence(f["seed"])).standard_normal(n))
            elif f["kind"] == "tap":      # the sample `delay` rows earlier, the first one before row 0
                c, d = cols[f["column"]], f["delay"]
                X.append(np.concatenate([np.full(min(d, n), c[0]), c[:max(n - d, 0)]]))
            else:
                X.append(cols[f["column"]])
        lo, hi = np.array(net["x_lo"]), np.array(net["x_hi"])
        z = 2 * (np.stack(X, 1) - lo) / (hi - lo) - 1
        h = np.clip(z, -1, 1) if net["clamp"] else z
        for layer in net["layers"][:-1]:
            h = np.tanh(h @ np.array(layer["W"]).T + layer["b"])
        u = h @ np.array(net["layers"][-1]["W"]).T + net["layers"][-1]["b"]
        if net["skip"] is not None:
            u += z @ np.array(net["skip"]).T
        if net["extension"] is not None:
            u += (z - np.clip(z, -1, 1)) @ np.array(net["extension"]).T
        y = (u + 1) / 2 * (np.array(net["y_hi"]) - net["y_lo"]) + net["y_lo"]
    for axis, o in (doc["offset_only"] or {}).items():   # calibrated by their offset alone
        y[:, doc["axes"].index(axis)] = cols["a_raw_" + axis] - o["offset"] - o.get("temp_slope", 0.0) * (
            cols["temp"] - o.get("temp_reference", 0.0) if "temp_slope" in o else 0.0)
    return y

def a_cal_std_linear(doc, cols):
    cov = doc["covariance"]
    A = np.stack([cols[c] for c in doc["linear"]["inputs"]] + [np.ones(len(cols["a_raw_x"]))], 1)
    return np.stack([np.sqrt(s ** 2 + np.einsum("np,pq,nq->n", A, np.array(c), A))
                     for c, s in zip(cov["per_output"], cov["residual_sigma"])], 1)

doc = json.load(open(sys.argv[1]))
z = np.load(sys.argv[2])
cols = {k: z[k] for k in z.files}
out = {"a_cal": float(np.max(np.abs(a_cal(doc, cols) - cols["__a_cal"])))}
if doc["kind"] == "linear":
    k = [doc["axes"].index(a) for a in doc["axes"] if a not in (doc["offset_only"] or {})]
    out["std"] = float(np.max(np.abs(a_cal_std_linear(doc, cols)[:, k] - cols["__a_cal_std"][:, k])))
bad = sorted(m for m in sys.modules if m.split(".")[0] in ("torch", "accelcal", "pyarrow", "scipy", "pandas"))
out["imported"] = bad
print(json.dumps(out))
'''

CASES = {"linear": ("linear", "xyz", "xyz"), "fir": ("fir", "xyz", "xyz"), "lm": ("lm", "xyz", "xyz"),
         "lm-paper": ("lm", "paper", "x")}


@pytest.fixture(scope="module")
def drives():
    kw = dict(duration=20.0, unit_seed=3, sensor="consumer")
    return [generate_drive("stop-and-go", seed=s, **kw) for s in (1, 2)]


@pytest.fixture(scope="module")
def models(drives, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("export")
    out = {}
    for features, axes in {(f, a) for _, f, a in CASES.values()}:
        names = sorted({t for t, f, a in CASES.values() if (f, a) == (features, axes)})
        # the paper's own network (no skip part, so the envelope extension) on its features, as `paper` runs it
        rep = calibrate([drives[0]], trainers=names, features=features, axes=axes, seed=0,
                        options={"lm": {"epochs": 8}} if "lm" in names else None,
                        skip=False if features == "paper" else None)
        for case, (t, f, a) in CASES.items():
            if (f, a) == (features, axes):
                path = tmp / f"{case}.npz"
                rep.models[t].save(path)
                out[case] = path
    return tmp, out


@pytest.mark.parametrize("case", list(CASES))
def test_the_json_reproduces_apply_to_1e9_with_numpy_alone(drives, models, case):
    tmp, paths = models
    js = tmp / f"{case}.json"
    assert main(["export", str(paths[case]), "--format", "json", "--out", str(js), "--quiet"]) == 0
    model = CalibrationModel.load(paths[case])
    test = drives[1]
    got = apply(model, calib_view(test, keep=tuple(model.spec.required_columns(test))))
    cols = {c: np.asarray(test[c], dtype=np.float64) for c in ("a_raw_x", "a_raw_y", "a_raw_z", "temp") if c in test}
    cols["__a_cal"] = np.stack([got[f"a_cal_{a}"] for a in model.axes], 1)
    if model.kind == "linear":
        cols["__a_cal_std"] = np.stack([got[f"a_cal_{a}_std"] for a in model.axes], 1)
    np.savez(tmp / f"{case}_cols.npz", **cols)
    p = subprocess.run([sys.executable, "-c", NUMPY_ONLY, str(js), str(tmp / f"{case}_cols.npz")],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr[-2000:]
    res = json.loads(p.stdout)
    print(f"\n{case}: max |a_cal(json) - apply| = {res['a_cal']:.3g} m/s^2, std {res.get('std')}")
    assert res["imported"] == []
    assert res["a_cal"] <= 1e-9, res
    assert res.get("std", 0.0) <= 1e-9, res
    doc = json.loads(js.read_text())
    if case in ("linear", "fir"):     # a linear form, whatever the kind: M (a_raw - b)
        assert doc["linear"] is not None and len(doc["linear"]["M"]) == 3
    if case == "lm-paper":
        assert {f["kind"] for f in doc["network"]["inputs"]} == {"noise", "tap"} and doc["network"]["extension"]


def test_a_bad_format_or_an_existing_output_is_one_line(models, capsys):
    tmp, paths = models
    assert main(["export", str(paths["linear"]), "--format", "jsn", "--out", str(tmp / "x.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'jsn'" in err[0] and "did you mean 'json'" in err[0]
    (tmp / "exists.json").write_text("{}")
    assert main(["export", str(paths["linear"]), "--format", "json", "--out", str(tmp / "exists.json")]) == 2
    assert (tmp / "exists.json").read_text() == "{}"
    assert main(["export", str(tmp / "none.npz"), "--format", "json", "--out", str(tmp / "y.json")]) == 2
    assert not (tmp / "y.json").exists()
