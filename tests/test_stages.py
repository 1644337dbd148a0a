"""``calibrate`` as a thin function over named stages (issue 35): its keywords are one typed options
record, every stop reason a trainer can give is in one table, and the stages run by hand give what
``calibrate`` gives."""
from __future__ import annotations

import ast
import dataclasses
import inspect
import re
from pathlib import Path

import numpy as np
import pytest

from accelcal.calib.api import calibrate
from accelcal.calib.baselines import fit_linear_calibration
from accelcal.calib.registry import TRAINERS, Entry
from accelcal.calib.stages import band, correct, fit, prepare, score
from accelcal.calib.stages.options import CalibrateOptions
from accelcal.calib.stop_reasons import STOP_REASONS, meaning
from accelcal.calib.synthetic import synthetic_drive
from accelcal.calib.trainer import Trainer

CALIB = Path(__file__).resolve().parents[1] / "calib"


@pytest.fixture(scope="module")
def drive():
    return synthetic_drive(3000, seed=3, sigma=0.02)


def test_the_options_record_is_calibrates_keywords():
    """Same names, same order, same defaults: the record cannot drift from the signature callers use."""
    params = inspect.signature(calibrate).parameters
    kw = {n: p.default for n, p in params.items() if n not in ("train", "test")}
    fields = {f.name: f.default for f in dataclasses.fields(CalibrateOptions)}
    assert list(kw) == list(fields) == list(CalibrateOptions.names())
    assert kw == fields


def test_calibrate_is_at_most_60_lines():
    lines, _ = inspect.getsourcelines(calibrate)
    assert len(lines) <= 60, len(lines)


def _stop_reasons_in_sources() -> dict[str, list[str]]:
    """Every literal a trainer module assigns to a stop reason (``stop = "..."``, ``s.stop = "..."``,
    ``stop_reason="..."`` as a keyword or a default) or returns from a stopping test of lsq.py."""
    found: dict[str, list[str]] = {}
    for p in sorted(CALIB.rglob("*.py")):
        tree = ast.parse(p.read_text())
        for node in ast.walk(tree):
            got = []
            if isinstance(node, ast.Assign):
                names = [t.attr if isinstance(t, ast.Attribute) else getattr(t, "id", "") for t in node.targets]
                if any(n in ("stop", "stop_reason") for n in names):
                    got.append(node.value)
            elif isinstance(node, ast.keyword) and node.arg == "stop_reason":
                got.append(node.value)
            elif isinstance(node, ast.FunctionDef):
                args = node.args.args[-len(node.args.defaults):] if node.args.defaults else []
                got += [d for a, d in zip(args, node.args.defaults) if a.arg == "stop_reason"]
                if node.name in ("stop_test", "epoch_stop"):
                    got += [r.value for r in ast.walk(node) if isinstance(r, ast.Return) and r.value is not None]
            for v in got:
                if isinstance(v, ast.Constant) and isinstance(v.value, str):
                    found.setdefault(v.value, []).append(f"{p.name}:{v.lineno}")
    return found


def test_every_stop_reason_a_trainer_gives_is_in_the_table():
    found = _stop_reasons_in_sources()
    # the scan sees the reasons of the iterative tests, LM, GN, the first-order loop and the closed forms
    assert {"goal", "epochs", "min_grad", "max_fail", "ftol", "mu_max", "line_search", "diverged",
            "closed_form", "identity"} <= set(found), sorted(found)
    missing = {r: w for r, w in found.items() if r not in STOP_REASONS}
    assert not missing, f"add these to accelcal.calib.stop_reasons.STOP_REASONS: {missing}"
    stale = set(STOP_REASONS) - set(found)
    assert not stale, f"no trainer gives {sorted(stale)} any more"
    assert all(isinstance(m, str) and len(m) > 10 for m in STOP_REASONS.values())
    assert "gradient" in meaning("min_grad")
    with pytest.raises(KeyError, match="STOP_REASONS"):
        meaning("tired")


def test_the_fit_stage_refuses_a_stop_reason_not_in_the_table(drive, monkeypatch):
    def tired(ctx, options):
        return dataclasses.replace(fit_linear_calibration(ctx, options), stop_reason="tired")

    t = Trainer("tired", "a linear fit that says it is tired", tired)
    monkeypatch.setitem(TRAINERS._entries, "tired", Entry("tired", t.title, "tests.test_stages:tired"))
    monkeypatch.setitem(TRAINERS._loaded, "tired", t)
    with pytest.raises(RuntimeError, match="'tired'.*STOP_REASONS"):
        calibrate([drive], trainers="tired")


def test_the_stages_by_hand_give_what_calibrate_gives(drive):
    """The stages are the pipeline, not a copy of it: run one by one they give calibrate's rows."""
    kw = dict(trainers="lm,linear,none", axes="xy", features="taps", hidden=(2,), options={"lm": {"epochs": 5}})
    rep = calibrate([drive], **kw)
    opts = CalibrateOptions(**kw).checked()
    prep = prepare.prepare([drive], None, opts)
    rows = []
    for t in opts.chosen:
        model, seconds = fit.fit(t, prep)
        band.band(model, prep)
        pred, std, env = score.test_outputs(model, prep.blocks)
        pred, std = correct.correct(model, pred, std, prep)
        np.testing.assert_array_equal(pred, rep.test["predictions"][t.name])
        rows += score.score(t.name, model, pred, std, env, seconds, prep)
    score.finish(rows, prep)
    strip = [{k: v for k, v in r.items() if k != "seconds"} for r in rows]
    assert strip == [{k: v for k, v in r.items() if k != "seconds"} for r in rep.rows]


def test_options_are_checked_once_in_normal_form():
    opts = CalibrateOptions(trainers="lm, linear", axes="x", hidden=[3.0], skip=None, reference="encoder").checked()
    assert opts.trainers == ("lm", "linear") and opts.axes == ("x",) and opts.hidden == (3,)
    assert opts.skip is True and opts.encoder_ends_s == 1.0 and [t.name for t in opts.chosen] == ["lm", "linear"]
    assert CalibrateOptions(axes="zx").checked().axes == ("x", "z")   # accelcal.calib.protocol.parse_axes
    from accelcal.core.errors import BadInput
    for bad, field in ((dict(hidden=(0,)), "hidden"), (dict(online="kalman"), "--online"),
                       (dict(device="tpu"), "--device"), (dict(encoder_ends_s=-1, reference="encoder"), "--encoder-ends")):
        with pytest.raises(BadInput) as e:
            CalibrateOptions(**bad).checked()
        assert e.value.field == field, (bad, e.value.field)


def test_no_calib_module_of_mine_over_500_lines():
    """The stage modules, the kinds and the stop reasons stay small (issue 35: no file over 500 lines)."""
    mine = [*sorted((CALIB / "stages").glob("*.py")), CALIB / "api.py", CALIB / "kinds.py", CALIB / "model.py",
            CALIB / "uncertainty.py", CALIB / "stop_reasons.py"]
    long = {p.name: n for p in mine if (n := len(p.read_text().splitlines())) > 500}
    assert not long, long
    assert not re.search(r"^def _(cut|context|rows|floors|excitation)\b", (CALIB / "api.py").read_text(), re.M)
