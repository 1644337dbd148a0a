"""Model kinds are open (issue 35): a trainer whose map is neither a network nor the linear calibration
declares it as one :class:`accelcal.calib.kinds.Kind` and needs no branch anywhere else."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from accelcal.core.errors import BadInput
from accelcal.core.vocab import AXES
from accelcal.calib import kinds
from accelcal.calib.api import apply, calibrate
from accelcal.calib.model import CalibrationModel
from accelcal.calib.registry import TRAINERS, Entry
from accelcal.calib.synthetic import synthetic_drive
from accelcal.calib.trainer import FitContext, Trainer

ROOT = Path(__file__).resolve().parents[1]


class Gain(kinds.Kind):
    """y_k = s_k raw_k + b_k on each calibrated axis alone; ``params`` = [s..., b...]; a band of the
    residual std only."""

    name = "gain"

    def input_names(self, model):
        return [f"a_raw_{a}" for a in model.axes]

    def _sb(self, model):
        n = len(model.axes)
        return model.params[:n], model.params[n:]

    def predict(self, model, X):
        s, b = self._sb(model)
        return X * s + b

    def shift_output(self, model, delta):
        model.params = model.params.copy()
        model.params[len(model.axes):] += delta

    def std(self, model, X):
        return np.broadcast_to(model.unc_sigma, X.shape).copy()

    def band_regressors(self, model, drive, part):
        return model.inputs(drive)[part.rows]

    def fit_band(self, model, ctx, sigma, within):
        model.unc_sigma, model.unc_cov = sigma, np.zeros((len(model.axes), 1, 1))
        return 1

    def offset_map_var(self, model, X, lab, sigma, raw3=None):
        return np.zeros((int(lab.max()) + 1, len(model.axes)))

    def check_loaded(self, model, arrays, where):
        if model.params.shape != (2 * len(model.axes),):
            raise BadInput(f"'params' has shape {model.params.shape}", source=where)
        kinds.load_band(model, arrays, (len(model.axes), 1, 1), where)


def fit_gain(ctx: FitContext, options) -> CalibrationModel:
    raw = ctx.within(ctx.raw3()[:, [AXES.index(a) for a in ctx.axes]])
    t = ctx.within(ctx.targets)
    s = ((raw - raw.mean(0)) * (t - t.mean(0))).sum(0) / ((raw - raw.mean(0)) ** 2).sum(0)
    params = np.concatenate([s, t.mean(0) - s * raw.mean(0)])
    return CalibrationModel(kind="gain", trainer=ctx.trainer, axes=ctx.axes, feature_spec=ctx.feature_spec,
                            reference=ctx.reference, params=params, stop_reason="closed_form")


GAIN = Trainer("gain", "per-axis gain and offset", fit_gain)


@pytest.fixture
def gain(monkeypatch):
    """The kind and its trainer registered for one test (the registry's tables, restored after)."""
    monkeypatch.setitem(kinds.KINDS, "gain", Gain())
    monkeypatch.setitem(TRAINERS._entries, "gain", Entry("gain", GAIN.title, "tests.test_kinds:GAIN"))
    monkeypatch.setitem(TRAINERS._loaded, "gain", GAIN)
    return GAIN


@pytest.fixture(scope="module")
def drives():
    return synthetic_drive(3000, seed=3, sigma=0.02), synthetic_drive(3000, seed=4, sigma=0.02)


def test_a_new_kind_runs_through_calibrate_apply_save_and_load(gain, drives, tmp_path):
    train, test = drives
    rep = calibrate([train], trainers="gain,linear", axes="xy", test=[test], seed=0)
    for a in "xy":
        row = rep.row("gain", a)
        assert row["rmse"] < 0.8 * row["raw_rmse"], row       # it calibrates: scale and offset taken out
        assert row["stop_reason"] == "closed_form" and row["out_of_envelope_pct"] is None
        assert 0.0 < row["sigma_mean"] and row["coverage_2sigma"] is not None   # its band reached the rows
    model = rep.models["gain"]
    assert model.calibrates and not model.is_network and not model.has_envelope
    assert model.envelope(test) is None
    out = apply(model, test)
    np.testing.assert_array_equal(np.stack([out["a_cal_x"], out["a_cal_y"]], axis=1), rep.test["predictions"]["gain"])
    back = CalibrationModel.load(model.save(tmp_path / "gain.npz"))
    assert back.kind == "gain"
    np.testing.assert_array_equal(back.predict(test), model.predict(test))
    np.testing.assert_array_equal(back.predict_with_std(test)[1], model.predict_with_std(test)[1])


def test_a_file_of_an_unknown_kind_is_refused(gain, drives, tmp_path, monkeypatch):
    train, _ = drives
    path = calibrate([train], trainers="gain", axes="x").models["gain"].save(tmp_path / "gain.npz")
    monkeypatch.delitem(kinds.KINDS, "gain")
    from accelcal.calib.kinds import KINDS

    with pytest.raises(BadInput, match=re.escape(f"'kind' is 'gain', expected one of {tuple(KINDS)}")):
        CalibrationModel.load(path)


#: a branch on a model's kind: an attribute ``.kind`` compared, or a kind's name compared
_BRANCH = re.compile(r"""\.kind\s*(==|!=)|kind\s*(==|!=)\s*["'](mlp|linear|none)["']|["'](mlp|linear|none)["']\s*(==|!=)\s*\w*kind""")


def test_no_branch_on_the_model_kind_outside_the_kinds_module():
    bad = []
    for folder in ("calib", "accelcal"):
        for p in sorted((ROOT / folder).rglob("*.py")):
            if p == ROOT / "calib" / "kinds.py":
                continue
            for i, line in enumerate(p.read_text().splitlines(), 1):
                if _BRANCH.search(line):
                    bad.append(f"{p.relative_to(ROOT)}:{i}: {line.strip()}")
    assert not bad, "ask the model's kind (accelcal.calib.kinds) instead:\n" + "\n".join(bad)


def test_the_branch_pattern_sees_a_branch():
    """The rule above on lines of the shape it replaced (it must match them, and not a pool's message kind)."""
    assert _BRANCH.search('if model.kind == "mlp" and not model.skip:')
    assert _BRANCH.search("online if m.kind != 'none' else 'none'")
    assert _BRANCH.search('if kind == "linear":')
    assert not _BRANCH.search('if kind == "fit":')
