"""The validation choice between a residual network and its own linear part (calib/linear_part.py, issue 37),
and the plain command's defaults."""
import numpy as np
import pytest
import torch

from accelcal.calib.api import calibrate
from accelcal.calib.features import PLAIN_AXES, PLAIN_FEATURES
from accelcal.calib.linear_part import MARGIN, choose, fir_params
from accelcal.calib.lsq import Problem
from accelcal.calib.network import MLP
from accelcal.calib.synthetic import K2, synthetic_drive
from accelcal.cli import build_parser
from accelcal.core.drive import Drive


def _problem(n=400):
    # closed form: T = 0.5 x + 0.3 tanh(2 x), which one tanh unit on the skip's residual represents exactly
    x = torch.linspace(-1.0, 1.0, n, dtype=torch.float64)[:, None]
    t = 0.5 * x + 0.3 * torch.tanh(2.0 * x)
    return x, t


def test_a_network_that_is_its_linear_part_is_replaced_and_one_that_learned_the_curve_is_kept():
    x, t = _problem()
    net = MLP((1, 1, 1), skip=True, clamp=True, fixed_skip=True)
    val = Problem(net, x, t)
    lin = fir_params(x, t).numpy()                   # [S, b] of MLP((1, 1))
    S, b = float(lin[0]), float(lin[1])
    # p = [W1, b1, W_L, b_L, S]: the hidden unit's output weight zero -> exactly the linear part: not better
    same = np.array([2.0, 0.0, 0.0, b, S])
    use_linear, info = choose(net, same, lin, val)
    assert use_linear and info["chosen"] == "linear part"
    assert info["val_rmse_network"] == info["val_rmse_linear_part"]
    # the exact curve: RMSE 0 against the linear part's > 0: kept
    exact = np.array([2.0, 0.0, 0.3, 0.0, 0.5])
    use_linear, info = choose(net, exact, lin, val)
    assert not use_linear and info["val_rmse_network"] < 1e-12 < info["val_rmse_linear_part"]
    # within the margin: a network only 1 % better than its linear part is not kept
    assert choose(net, same, lin, val, margin=0.0)[0]          # equal is never "better"
    assert MARGIN > 0.01


def _linear_drive(seed):
    """The synthetic drive with its quadratic term taken out: a linear part with nothing nonlinear to learn."""
    d = synthetic_drive(3000, seed=seed)
    cols = dict(d.columns)
    for k, a in enumerate("xyz"):
        cols[f"a_raw_{a}"] = cols[f"a_raw_{a}"] - K2[k] * cols[f"f_true_{a}"] ** 2
    return Drive(cols, d.meta).validate("linear synthetic")


def test_lm_is_its_linear_part_where_nothing_is_nonlinear_and_the_network_where_something_is():
    kw = dict(trainers=("lm", "fir"), features="xyz", axes="xyz", with_uncertainty=False)
    flat = calibrate([_linear_drive(1)], test=[_linear_drive(2)], **kw)
    lm, fir = flat.models["lm"], flat.models["fir"]
    assert lm.info["linear_part"]["chosen"] == "linear part" and tuple(lm.sizes) == (3, 3)
    np.testing.assert_array_equal(lm.params, fir.params)
    for a in "xyz":
        assert flat.row("lm", a)["rmse"] == flat.row("fir", a)["rmse"]
        assert flat.row("lm", a)["model_kept"] == "linear part" and flat.row("fir", a)["model_kept"] is None
    # the table says the LM row is fir's closed form, in the row and in the note under it
    table = flat.table().splitlines()
    assert all("LINEAR-PART" in ln for ln in table if ln.startswith("lm "))
    assert not any("LINEAR-PART" in ln for ln in table if ln.startswith("fir "))
    assert any(ln.startswith("LINEAR-PART (lm)") for ln in table)
    curved = calibrate([synthetic_drive(3000, seed=1)], test=[synthetic_drive(3000, seed=2)], **kw)
    lm = curved.models["lm"]
    assert lm.info["linear_part"]["chosen"] == "network" and len(lm.sizes) == 3
    assert curved.row("lm", "x")["rmse"] < curved.row("fir", "x")["rmse"]
    assert curved.row("lm", "x")["model_kept"] == "network" and "LINEAR-PART" not in curved.table()


def test_the_plain_command_calibrates_every_axis_from_the_three_raw_axes():
    args = build_parser().parse_args(["calibrate", "a.parquet"])
    assert args.features == PLAIN_FEATURES == "xyz" and args.axes is None      # resolved in run()
    assert PLAIN_AXES == "xyz"


def test_the_error_inside_and_outside_the_envelope_recombine_to_the_rmse():
    """The rows' split (calib/stages/score.py envelope_split): n_in e_in^2 + n_out e_out^2 = n e^2."""
    train, test = synthetic_drive(2000, seed=3), synthetic_drive(3000, seed=4)
    rep = calibrate([train], test=[test], trainers=("lm", "linear"), features="xyz", axes="xyz",
                    with_uncertainty=False)
    for a in "xyz":
        r = rep.row("lm", a)
        frac = r["out_of_envelope_pct"] / 100.0
        assert 0.0 < frac < 1.0
        both = (1 - frac) * r["rmse_in_envelope"] ** 2 + frac * r["rmse_out_of_envelope"] ** 2
        assert both == pytest.approx(r["rmse"] ** 2, rel=1e-9)
        lin = rep.row("linear", a)           # an affine map has no envelope: no split
        assert lin["rmse_in_envelope"] is None and lin["rmse_out_of_envelope"] is None


def test_the_demo_says_in_how_many_repeats_a_network_was_its_linear_part():
    from accelcal.evaluate.demo_summary import _stop

    row = {"stop_reasons": {"min_grad": 5}, "iterations": 1.0, "n": 5, "linear_part_n": 4}
    assert _stop(row) == "min_grad 5x, mean 1 epoch; linear part 4/5"
    assert _stop({**row, "linear_part_n": 0}) == "min_grad 5x, mean 1 epoch"
    from accelcal.evaluate.repeat import _summary_row

    base = {"trainer": "lm", "axis": "x", "rmse": 0.1, "stop_reason": "min_grad"}
    kept = ["linear part", "network", "linear part", None]
    row = _summary_row([{**base, "model_kept": k} for k in kept])
    assert row["linear_part_n"] == 2 and _stop(row).endswith("; linear part 2/4")
