"""train_lm_batched against B sequential train_lm calls: same weights, stops, iterations and records.

The members mix what the batch has to keep apart: weight seeds on one shared Problem (an expanded
stack), other data of the same size (a stacked copy), another sample count (a stack of its own),
with and without per-drive offsets and validation rows; a two-hidden-layer network goes through
the per-problem fallback. Every LMOptions mode is run.
"""
import numpy as np
import pytest
import torch
from accelcal.calib.lm import LMOptions, prior_weights, train_lm
from accelcal.calib.lm_batched import train_lm_batched
from accelcal.calib.lsq import Problem
from accelcal.calib.network import MLP, init_weights

RTOL = 1e-10
RTOL_REST = 1e-4
#: the runs stop once a step gains less than FTOL of the objective: at the rounding floor an accepted step
#: lowers F by ~1e-16 of itself, and whether it is accepted there is a coin toss of the last bit, which
#: the batch's sums (another summation order) toss differently (seen: a 2nd try in the batch where
#: train_lm accepted the 1st, at identical losses). train_lm itself on the dense and on the structured
#: sums of one problem differs by up to 5e-10 in the weights after 40 wandering epochs.
EPOCHS = 40
FTOL = 1e-9


def _teacher(net: MLP, seed: int) -> torch.Tensor:
    """The weights of a teacher network of the same architecture: the data are realizable, the minimum
    well defined, and the LM runs contract toward it (a run that wanders grows rounding-level
    differences without bound; see EPOCHS)."""
    g = torch.Generator().manual_seed(100 + seed)
    p = init_weights(net, g) * 2
    if net.skip:
        p[net.n_layer_params:] = torch.rand(net.n_params - net.n_layer_params, generator=g, dtype=p.dtype) - 0.5
    return p


def _data(net: MLP, n: int, seed: int):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1.2, 1.2, size=(n, net.n_in))
    T = net.forward(_teacher(net, seed), torch.as_tensor(X)).numpy() + 0.01 * rng.normal(size=(n, net.n_out))
    return X, T


def _labels(n, k=3):
    return np.repeat(np.arange(k), [n // k] * (k - 1) + [n - (k - 1) * (n // k)])


def _members(net: MLP):
    """(problems, p0s, vals) of 6 members over 3 data sets; the starts are the teacher's weights
    plus a member's own draw (its weight seed), a fixed skip part left at the teacher's."""
    data = {}
    for key, (n, seed, groups) in {"a": (240, 1, True), "b": (240, 2, True), "c": (180, 3, False)}.items():
        X, T = _data(net, n + 60, seed)
        prob = Problem(net, X[:n], T[:n], groups=_labels(n) if groups else None)
        val = Problem(net, X[n:], T[n:], groups=_labels(60) if groups else None)
        data[key] = (prob, val, seed)
    plan = [("a", 0, True), ("a", 1, True), ("a", 2, False), ("b", 3, True), ("c", 4, True), ("c", 5, False)]
    problems, p0s, vals = [], [], []
    k = net.n_layer_params if net.fixed_skip else net.n_params
    for key, seed, with_val in plan:
        prob, val, data_seed = data[key]
        p0 = _teacher(net, data_seed)
        p0[:k] += 0.3 * torch.randn(k, generator=torch.Generator().manual_seed(seed), dtype=p0.dtype)
        problems.append(prob)
        p0s.append(p0)
        vals.append(val if with_val else None)
    return problems, p0s, vals


#: network -> the tolerance on the weights and losses. The demo's residual network (fixed skip part)
#: and the deep one (per-problem fallback: bit for bit) are held to 1e-10. A plain network and one with
#: a trained skip part on these small realizable problems have a near-singular J^T J along the tanh
#: units' linear range (network.py: the split with S is not identifiable), so a last-bit difference
#: in the sums moves the damped step by cond(A) eps: measured 2.7e-8 (plain, trainlm + marquardt) and
#: 6.8e-10 (trained skip, trainlm), at identical stops, iterations and tries.
NETS = {
    "residual_3_4_2": (MLP((3, 4, 2), skip=True, clamp=True, fixed_skip=True), 1e-10),
    "deep_3_3_3_1": (MLP((3, 3, 3, 1)), 1e-10),                   # not structured: the per-problem fallback
    "plain_3_5_1": (MLP((3, 5, 1)), 1e-7),
    "skip_3_3_1": (MLP((3, 3, 1), skip=True), 1e-7),             # a trained skip part
}
VARIANTS = {
    "trainlm": {},
    "nielsen_marquardt": {"update": "nielsen", "damping": "marquardt"},
    "trainlm_marquardt": {"damping": "marquardt"},
    "nielsen": {"update": "nielsen"},
    "bayes": {"regularization": "bayes"},
}


def _rel(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((a - b).abs().max() / b.abs().max().clamp_min(1e-300))


def _num(a, b) -> float:
    if a is None or b is None:
        assert a is None and b is None
        return 0.0
    return abs(a - b) / max(abs(b), 1e-300)


def _compare(bat, seq) -> tuple[float, float]:
    """Asserts the stops, iterations, best iterations, accept flags and tries are equal; returns the
    largest relative difference of the weights and the record's losses, and that of the rest of the
    record (mu, grad_norm, alpha, beta, gamma)."""
    worst, rest = 0.0, 0.0
    for i, (x, y) in enumerate(zip(bat, seq)):
        assert (x.stop_reason, x.iterations, x.best_iteration) == (y.stop_reason, y.iterations, y.best_iteration), i
        assert len(x.record) == len(y.record), i
        worst = max(worst, _rel(x.params, y.params))
        for rx, ry in zip(x.record, y.record):
            assert (rx["iteration"], rx["accepted"], rx["tries"]) == (ry["iteration"], ry["accepted"], ry["tries"]), i
            worst = max(worst, _num(rx["loss"], ry["loss"]), _num(rx["val_loss"], ry["val_loss"]))
            for k in ("mu", "grad_norm", "alpha", "beta", "gamma"):
                rest = max(rest, _num(rx.get(k), ry.get(k)))
        assert x.info["solve_fallbacks"] == y.info["solve_fallbacks"], i
    return worst, rest


@pytest.mark.parametrize("variant", list(VARIANTS))
@pytest.mark.parametrize("name", list(NETS))
def test_batched_equals_sequential(name, variant):
    net, tol = NETS[name]
    problems, p0s, vals = _members(net)
    opts = LMOptions(epochs=EPOCHS, ftol=FTOL, **VARIANTS[variant])
    refs = [prior_weights(net, p) for p in p0s] if opts.regularization == "bayes" else [None] * len(p0s)
    seq = [train_lm(p, q, opts, val=v, p_ref=r) for p, q, v, r in zip(problems, p0s, vals, refs)]
    p0_copy = [q.clone() for q in p0s]
    bat = train_lm_batched(problems, torch.stack(p0s), opts, vals=vals, p_refs=refs)
    assert all(torch.equal(a, b) for a, b in zip(p0s, p0_copy))      # the starts are not modified
    worst, rest = _compare(bat, seq)
    print(name, variant, f"max relative difference {worst:.2e} (weights, losses), {rest:.2e} (the rest)")
    assert worst <= tol, worst
    assert rest <= RTOL_REST, rest
    # the runs differ: different stops and lengths are in the batch
    assert len({r.iterations for r in seq}) > 1


def test_per_member_options_and_stops():
    """One LMOptions per member; members stopping by goal, epochs, min_grad and mu_max at epoch 0 or later."""
    net = MLP((3, 4, 2), skip=True, clamp=True, fixed_skip=True)
    problems, p0s, vals = _members(net)
    opts = [LMOptions(epochs=5), LMOptions(goal=1e9), LMOptions(min_grad=1e9), LMOptions(mu=1e11),
            LMOptions(epochs=30, update="nielsen", ftol=1e-3), LMOptions(epochs=0)]
    seq = [train_lm(p, q, o, val=v) for p, q, o, v in zip(problems, p0s, opts, vals)]
    bat = train_lm_batched(problems, p0s, opts, vals=vals)
    assert [r.stop_reason for r in seq][:4] == ["epochs", "goal", "min_grad", "mu_max"]
    assert _compare(bat, seq)[0] <= RTOL
    assert train_lm_batched([], []) == []
    with pytest.raises(ValueError):
        train_lm_batched(problems, p0s[:2])
    with pytest.raises(ValueError):       # one network shape per batch
        other = Problem(MLP((3, 5, 2)), *_data(MLP((3, 5, 2)), 50, 0))
        train_lm_batched([problems[0], other], [p0s[0], init_weights(other.net, torch.Generator().manual_seed(0))])
