"""Benchmark of the LM trainer against its floor and against peer LM trainers.

One run, same data (a synthetic drive, >= 20 000 samples), same network and the same
initial weights for every method, for two networks (``--configs``): the paper's 3-10-1
(paper features, x; P = 51, the top-level keys) and a 3-axis 6-10-3 (``taps`` features on
x, y, z; P = 103, 3 residuals per sample) under ``configs``. Prints ONE JSON object
with ``--json``:

* ``ours_ms_per_iter``: wall ms per LM epoch of ``accelcal.calib.lm.train_lm`` with its defaults
  (MATLAB trainlm's mu x0.1 / x10 schedule; normal equations + damped solves + trial
  evaluations, rejected tries included), over ``--iter-epochs`` epochs;
  ``ours_ms_per_iter_nielsen`` the same with ``update="nielsen"``, which on this problem
  needs one trial per epoch where trainlm's schedule needs two (``details.ours_tries_*``).
  These, the floor and torch-lm's step are measured in ``--rounds`` interleaved rounds and
  the fastest of each counts (``details.rounds``; ``ratios.*_median_round`` is the median
  over rounds of each round's own ratio, the steadier number on a shared machine);
* ``jtj_floor_ms``: one J^T J product of the same size (J formed beforehand, m x P
  float64, ``J.T @ J``): the floor of an LM iteration that forms J. Ours does not form
  J for one-hidden-layer networks (Kronecker-structured sums, ``accelcal.calib.network``), so
  with several outputs it goes below this "floor"; ``normal_equations_dense_ms`` in
  ``details`` is our dense path for comparison;
* ``torch_lm_ms_per_step``: ``torch-levenberg-marquardt`` (PyPI, in the ``bench`` extra that
  ``make bench`` installs), full batch, ms per ``training_step``;
* ``ours_s_to_target`` / ``scipy_lm_s_to_target`` / ``adam_s_to_target``: seconds to
  reach the target SSE = (1 + 1e-3) x the larger of the two LM methods' final SSE
  (ours, and ``scipy.optimize.least_squares(method='lm')`` with our analytic Jacobian);
  time is measured from the start of each method, evaluation by evaluation. scipy gets
  50 x ``--epochs`` evaluations on the ``--scipy-configs`` networks and ``--scipy-capped-nfev``
  on the others (``details.scipy_max_nfev``), where it would run for tens of minutes: there
  the target is, in effect, the SSE at which scipy stopped;
* ``adam_s_to_best`` / ``adam_best_over_target_sse``: Adam's time to its own best SSE
  within ``--adam-epochs`` and how far that best is above the target (``adam_s_to_target``
  is null when Adam never reaches the target);
* ``peak_mem_2m_mb``: peak resident memory (``VmHWM``) of a fresh subprocess that
  builds a 2-million-sample problem and runs 2 LM epochs; ``peak_mem_2m_train_mb`` is
  the part added by training (peak minus the RSS just before it).

* ``batched_speedup_b30``: wall time of 30 sequential ``train_lm`` calls over one
  ``accelcal.calib.lm_batched.train_lm_batched`` call of the same 30 networks, the demo's calibration
  (``accelcal demo``: ``taps`` features on x, y, z, 3 hidden units, the residual network with its fixed
  skip part, 13 597 training rows of 3 power-ups with per-drive offsets, 2 400 validation rows, LM's
  defaults: trainlm, max_fail 6), synthetic data of those sizes, weight seeds 0-29;
  ``batched_over_floor``: the batch's wall ms per epoch (wall / mean epochs of its members) over one
  batched J^T J product of the 30 members as the batched LM forms it: the two-layer sums stacked in
  ``bmm`` (``lm_batched_engines.Engines.normal_equations`` at fresh activations; an epoch needs at least
  one, plus its trial forward passes and solves, so this ratio is >= 1 for any correct timing).
  ``batched.dense_jtj_bmm_ms`` is a dense ``torch.bmm(J^T, J)`` of [30, m, P] (J formed beforehand)
  for comparison: the structured sums need fewer operations than the dense product, and the
  epoch came in at 0.32 of it, which is why the dense product is no floor. Interleaved
  ``--batched-rounds``, the fastest counts; ``batched`` holds the details (``--device cuda`` runs it
  on the GPU where there is one, else ``"cuda": "not available"``; ``--batched-only`` runs nothing else).

Ratios (``*_ratio``) are the numbers to compare: timings on a shared machine are noisy.
Torch threads are set explicitly (``--threads``, default 1).
"""
from __future__ import annotations

import argparse
import importlib.metadata
import json
import subprocess
import sys
import textwrap
import time

import numpy as np
import torch
from scipy.optimize import least_squares
from torch_levenberg_marquardt.loss import MSELoss
from torch_levenberg_marquardt.training import LevenbergMarquardtModule

from accelcal.calib.features import MinMax, resolve
from accelcal.calib.first_order import AdamOptions, train_adam
from accelcal.calib import drive_offsets
from accelcal.calib.lm import LMOptions, train_lm
from accelcal.calib.lm_batched import train_lm_batched
from accelcal.calib.lm_batched_engines import STACK_BYTES, Engines
from accelcal.calib.lsq import Problem
from accelcal.calib.network import MLP, init_output_lsq, init_weights
from accelcal.calib.synthetic import synthetic_drive


def median_ms(fn, repeat: int) -> float:
    fn()
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts) * 1e3)


CONFIGS = {
    # name: (features, axes, hidden): the paper's longitudinal network, and the 3-axis one
    "paper_3_10_1": ("paper", ("x",), 10),
    "xyz_6_10_3": ("taps", ("x", "y", "z"), 10),
}


def data(n: int, seed: int = 0, features: str = "paper", axes=("x",)):
    d = synthetic_drive(n, seed=seed, sigma=0.02)
    spec = resolve(features, tuple(axes), seed)
    X = spec.matrix(d)
    T = np.stack([np.asarray(d[f"f_true_{a}"]) for a in axes], axis=1)
    return MinMax.fit(X).forward(X), MinMax.fit(T).forward(T)


def first_time_below(times, sses, target):
    for t, s in zip(times, sses):
        if s <= target:
            return float(t)
    return None


def torch_lm(net: MLP, p0: torch.Tensor, X: torch.Tensor, T: torch.Tensor, repeat: int):
    model = torch.nn.Sequential(torch.nn.Linear(net.n_in, net.sizes[1]), torch.nn.Tanh(),
                                torch.nn.Linear(net.sizes[1], net.n_out)).double()
    (W1, b1), (W2, b2) = net.unpack(p0)
    with torch.no_grad():
        model[0].weight.copy_(W1)
        model[0].bias.copy_(b1)
        model[2].weight.copy_(W2)
        model[2].bias.copy_(b2)
    lm = LevenbergMarquardtModule(model=model, loss_fn=MSELoss())
    ms = median_ms(lambda: lm.training_step(X, T), repeat)
    return ms, f"torch-levenberg-marquardt {importlib.metadata.version('torch-levenberg-marquardt')}, full batch, defaults"


def scipy_run(net: MLP, p0: torch.Tensor, X: torch.Tensor, T: torch.Tensor, max_nfev: int):
    times, sses = [], []
    t0 = time.perf_counter()

    def fun(q):
        r = (net.forward(torch.as_tensor(q), X) - T).reshape(-1).numpy()
        times.append(time.perf_counter() - t0)
        sses.append(float(r @ r))
        return r

    def jac(q):
        return net.forward_jacobian(torch.as_tensor(q), X)[1].numpy()

    t0 = time.perf_counter()
    res = least_squares(fun, p0.numpy(), jac=jac, method="lm", xtol=1e-12, ftol=1e-12, gtol=1e-12,
                        max_nfev=max_nfev)
    return times, sses, float(2 * res.cost), res.nfev


MEM_SCRIPT = textwrap.dedent("""
    import json, resource, time
    import numpy as np, torch
    torch.set_num_threads({threads})
    from accelcal.calib.lm import LMOptions, train_lm
    from accelcal.calib.lsq import Problem
    from accelcal.calib.network import MLP, init_weights
    n = {n}
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, size=(n, 3))
    T = np.tanh(X @ np.array([[0.7], [-0.3], [0.2]])) + 0.01 * rng.normal(size=(n, 1))
    net = MLP((3, 10, 1))
    prob = Problem(net, X, T)
    del X, T
    def status_mb(key):
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(key + ":"):
                    return int(line.split()[1]) / 1024.0
    before = status_mb("VmRSS")
    p0 = init_weights(net, torch.Generator().manual_seed(0))
    t0 = time.perf_counter()
    res = train_lm(prob, p0, LMOptions(epochs=2, max_fail=0, min_grad=0.0))
    wall = time.perf_counter() - t0
    # VmHWM, not ru_maxrss: Linux carries ru_maxrss across exec, so a child's reads at least the
    # parent's RSS at the fork (this benchmark's own ~750 MB); VmHWM belongs to the new image
    peak = status_mb("VmHWM")
    if peak is None:   # no /proc (not Linux): the rusage figure, an upper bound
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(json.dumps({{"peak_mb": peak, "before_train_mb": before, "ms_per_iter": wall / max(1, res.iterations) * 1e3,
                      "chunk_rows": prob.rows}}))
""")


def peak_memory(n: int, threads: int):
    code = MEM_SCRIPT.format(n=n, threads=threads)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=1200)
    if out.returncode != 0:
        return None, out.stderr.strip().splitlines()[-1:]
    return json.loads(out.stdout.strip().splitlines()[-1]), None


def measure(name: str, args) -> dict:
    """Every timing for one network, same data and initial weights for all methods."""
    features, axes, hidden = CONFIGS[name]
    Xn, Tn = data(args.samples, features=features, axes=axes)
    net = MLP((Xn.shape[1], hidden, Tn.shape[1]))
    p0 = init_weights(net, torch.Generator().manual_seed(0))
    prob = Problem(net, Xn, Tn)
    m = prob.m

    # floor, ours and torch-lm per iteration, interleaved over --rounds rounds; the fastest of each
    # counts (other jobs on a shared machine only ever slow a measurement down, and the three
    # then see the same machine)
    _, JT = net.forward_jacobian_t(p0, prob.X)
    J = JT.T.contiguous()
    del JT
    dense = Problem(net, Xn, Tn, structured=False)
    floor, per_iter, per_iter_n, tlm, normeq, normeq_dense = [], [], [], [], [], []
    for _ in range(args.rounds):
        floor.append(median_ms(lambda: J.T @ J, 10))
        normeq.append(median_ms(lambda: prob.normal_equations(p0), 5))
        normeq_dense.append(median_ms(lambda: dense.normal_equations(p0), 5))
        short = train_lm(prob, p0, LMOptions(epochs=args.iter_epochs, max_fail=0, min_grad=0.0))
        per_iter.append(short.record[-1]["wall_s"] / max(1, short.iterations) * 1e3)
        # the same trainer with Nielsen's damping update (an LMOptions mode): one trial per
        # epoch where trainlm's x0.1 / x10 schedule spends two
        short_n = train_lm(prob, p0, LMOptions(epochs=args.iter_epochs, max_fail=0, min_grad=0.0, update="nielsen"))
        per_iter_n.append(short_n.record[-1]["wall_s"] / max(1, short_n.iterations) * 1e3)
        ms, tl_note = torch_lm(net, p0, prob.X, prob.T, repeat=3)
        tlm.append(ms)
    del J, dense
    jtj_ms, ours_ms, normeq_ms, normeq_dense_ms = min(floor), min(per_iter), min(normeq), min(normeq_dense)
    ours_n_ms = min(per_iter_n)
    tries_n = sum(r["tries"] for r in short_n.record[1:]) / max(1, short_n.iterations)
    tl_ms = min(tlm)

    # the time-to-target trajectory
    res = train_lm(prob, p0, LMOptions(epochs=args.epochs, max_fail=0, min_grad=0.0))
    iters = max(1, res.iterations)
    tries = sum(r["tries"] for r in res.record[1:]) / iters
    ours_final = prob.sse(res.params)

    # MINPACK's unblocked QR of the 60 000 x 103 Jacobian of xyz_6_10_3 costs ~0.35 s an evaluation,
    # and 5 000 evaluations did not finish in 20 min: capped there
    scipy_nfev = 50 * args.epochs if name in args.scipy_configs.split(",") else args.scipy_capped_nfev
    s_times, s_sses, scipy_final, nfev = scipy_run(net, p0, prob.X, prob.T, max_nfev=scipy_nfev)
    target = (1 + 1e-3) * max(ours_final, scipy_final)
    ours_t = first_time_below([r["wall_s"] for r in res.record], [r["loss"] * m for r in res.record], target)
    scipy_t = first_time_below(s_times, s_sses, target)

    ad = train_adam(prob, p0, AdamOptions(lr=1e-2, epochs=args.adam_epochs, max_fail=0, goal=target / m))
    adam_t = ad.record[-1]["wall_s"] if ad.stop_reason == "goal" else None
    adam_best = min(r["loss"] for r in ad.record) * m
    # when Adam never reaches the target within its epoch budget, report honestly how long it
    # took to its own best loss (and what that loss was) instead of a time to the target
    adam_best_t = next(r["wall_s"] for r in ad.record if r["loss"] * m <= adam_best)

    return {
        "ours_ms_per_iter": ours_ms,
        "ours_ms_per_iter_nielsen": ours_n_ms,
        "jtj_floor_ms": jtj_ms,
        "torch_lm_ms_per_step": tl_ms,
        "ours_s_to_target": ours_t,
        "scipy_lm_s_to_target": scipy_t,
        "adam_s_to_target": adam_t,
        "adam_s_to_best": adam_best_t,
        "adam_best_over_target_sse": adam_best / target,
        "ratios": {
            "iter_over_jtj_floor": ours_ms / jtj_ms,
            "iter_over_jtj_floor_nielsen": ours_n_ms / jtj_ms,
            # per round (each round measures both back to back), then the median over rounds
            "iter_over_jtj_floor_median_round": float(np.median(np.array(per_iter) / np.array(floor))),
            "iter_over_jtj_floor_nielsen_median_round": float(np.median(np.array(per_iter_n) / np.array(floor))),
            "torch_lm_over_ours_per_iter": tl_ms / ours_ms,
            "scipy_over_ours_to_target": None if (scipy_t is None or ours_t is None) else scipy_t / ours_t,
            "adam_over_ours_to_target": None if (adam_t is None or ours_t is None) else adam_t / ours_t,
        },
        "details": {
            "samples": args.samples, "features": features, "axes": list(axes), "network": list(net.sizes),
            "n_params": net.n_params, "residuals": m, "threads": args.threads,
            "normal_equations_ms": normeq_ms, "normal_equations_dense_ms": normeq_dense_ms,
            "structured": prob.structured, "ours_tries_per_iter": tries, "ours_tries_per_iter_nielsen": tries_n,
            "rounds": {"jtj_floor_ms": floor, "ours_ms_per_iter": per_iter, "ours_ms_per_iter_nielsen": per_iter_n,
                       "torch_lm_ms_per_step": tlm}, "ours_epochs": res.iterations,
            "ours_final_sse": ours_final, "scipy_final_sse": scipy_final, "scipy_nfev": nfev,
            "scipy_max_nfev": scipy_nfev,
            "target_sse": target, "adam_best_sse": adam_best, "adam_epochs": ad.iterations,
            "adam_stop": ad.stop_reason, "torch_lm": tl_note,
        },
    }


#: the demo's calibration (out/demo/results.json, first_repeat.info: network [6, 3, 3], 51 parameters,
#: n_train 13 597, n_val 2 400; training drives of 6 000, 4 000 and 6 000 rows, 85 % of each trained)
DEMO_ROWS = (5100, 3400, 5097)
DEMO_VAL = (900, 600, 900)


def batched(args) -> dict:
    """``batched_speedup_b30`` and ``batched_over_floor`` (module docstring) on ``args.device``."""
    if args.device == "cuda" and not torch.cuda.is_available():
        return {"cuda": "not available"}
    dev, B = args.device, 30
    n, n_val = sum(DEMO_ROWS), sum(DEMO_VAL)
    X, T = data(n + n_val, features="taps", axes=("x", "y", "z"))
    lab = np.repeat(np.arange(3), DEMO_ROWS)
    lab_val = np.repeat(np.arange(3), DEMO_VAL)
    net = MLP((X.shape[1], 3, T.shape[1]), skip=True, clamp=True, fixed_skip=True)
    prob = Problem(net, X[:n], T[:n], device=dev, groups=lab)
    val = Problem(net, X[n:], T[n:], device=dev, groups=lab_val)
    p0s = [init_output_lsq(net, init_weights(net, torch.Generator().manual_seed(s)).to(dev),
                           drive_offsets.within(prob.X, lab), drive_offsets.within(prob.T, lab)) for s in range(B)]
    opts = LMOptions()

    def sync():
        if dev == "cuda":
            torch.cuda.synchronize()

    def sequential():
        sync()
        t0 = time.perf_counter()
        res = [train_lm(prob, p, opts, val=val) for p in p0s]
        sync()
        return time.perf_counter() - t0, res

    def together():
        sync()
        t0 = time.perf_counter()
        res = train_lm_batched([prob] * B, p0s, opts, vals=[val] * B)
        sync()
        return time.perf_counter() - t0, res

    _, JT = net.forward_jacobian_t(p0s[0], prob.X)
    J = JT.T.contiguous().expand(B, -1, -1).contiguous()
    del JT
    engines = Engines(net, [prob] * B, STACK_BYTES)
    ids, Pm = list(range(B)), torch.stack(p0s)

    def dense():
        sync()
        t0 = time.perf_counter()
        torch.bmm(J.transpose(1, 2), J)
        sync()
        return time.perf_counter() - t0

    def trial():
        sync()
        t0 = time.perf_counter()
        engines.sse(ids, Pm)            # one trial forward pass of every member (and the activations it leaves)
        sync()
        return time.perf_counter() - t0

    def floor():
        trial()
        sync()
        t0 = time.perf_counter()
        engines.normal_equations(ids, Pm)
        sync()
        return time.perf_counter() - t0

    seq_s, bat_s, floor_s, dense_s, trial_s = [], [], [], [], []
    for _ in range(args.batched_rounds):
        floor_s.append(min(floor() for _ in range(3)))
        trial_s.append(min(trial() for _ in range(3)))
        dense_s.append(min(dense() for _ in range(3)))
        t, seq = sequential()
        seq_s.append(t)
        t, bat = together()
        bat_s.append(t)
    epochs = [r.iterations for r in bat]
    mean_epochs = float(np.mean(epochs))
    per_epoch_ms = min(bat_s) / mean_epochs * 1e3
    worst = max(float((a.params - b.params).abs().max() / b.params.abs().max()) for a, b in zip(bat, seq))
    return {
        "batched_speedup_b30": min(seq_s) / min(bat_s),
        "batched_over_floor": per_epoch_ms / (min(floor_s) * 1e3),
        "batched": {
            "device": dev, "threads": torch.get_num_threads(), "B": B, "network": list(net.sizes),
            "n_params": net.n_params, "residuals": prob.m, "val_rows": n_val, "power_ups": 3,
            "sequential_s": seq_s, "batched_s": bat_s, "jtj_floor_ms": [f * 1e3 for f in floor_s],
            "dense_jtj_bmm_ms": [f * 1e3 for f in dense_s], "trial_forward_ms": [f * 1e3 for f in trial_s],
            "trials_per_epoch": float(np.mean([sum(r.get("tries") or 0 for r in m.record) / max(m.iterations, 1)
                                               for m in bat])),
            "batched_over_dense_jtj_bmm": per_epoch_ms / (min(dense_s) * 1e3),
            "batched_ms_per_epoch": per_epoch_ms, "sequential_ms_per_epoch": min(seq_s) / sum(epochs) * 1e3,
            "epochs": epochs, "stops": sorted({r.stop_reason for r in bat}),
            "same_stops_and_epochs": all((a.stop_reason, a.iterations) == (b.stop_reason, b.iterations)
                                         for a, b in zip(bat, seq)),
            "max_rel_param_diff": worst,
            "per_epoch": "batched wall / mean epochs of the 30 members (members leave the batch when they stop)",
        },
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--samples", type=int, default=20000)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--epochs", type=int, default=100, help="LM epochs for the time-to-target run")
    ap.add_argument("--adam-epochs", type=int, default=5000)
    ap.add_argument("--mem-samples", type=int, default=2_000_000)
    ap.add_argument("--skip-mem", action="store_true")
    ap.add_argument("--rounds", type=int, default=7, help="interleaved rounds of the per-iteration timings")
    ap.add_argument("--iter-epochs", type=int, default=30, help="LM epochs per round for ours_ms_per_iter")
    ap.add_argument("--scipy-configs", default="paper_3_10_1",
                    help="networks on which scipy's least_squares(method='lm') gets 50 x --epochs evaluations")
    ap.add_argument("--scipy-capped-nfev", type=int, default=100,
                    help="scipy's evaluations on the other networks (slow on large Jacobians)")
    ap.add_argument("--configs", default=",".join(CONFIGS), help=f"networks to measure (of {', '.join(CONFIGS)}); "
                    "the first one gives the top-level keys")
    ap.add_argument("--device", default="cpu", choices=("cpu", "cuda"), help="device of the batched-LM timing")
    ap.add_argument("--batched-rounds", type=int, default=3, help="interleaved rounds of the batched-LM timing")
    ap.add_argument("--batched-only", action="store_true", help="only the batched-LM keys")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    if args.batched_only:
        out = batched(args)
        print(json.dumps(out) if args.json else json.dumps(out, indent=2))
        return
    names = [c for c in args.configs.split(",") if c]
    unknown = [c for c in names if c not in CONFIGS]
    if unknown or not names:
        ap.error(f"--configs: unknown {unknown} (known: {', '.join(CONFIGS)})")
    configs = {name: measure(name, args) for name in names}
    mem, mem_err = (None, "skipped") if args.skip_mem else peak_memory(args.mem_samples, args.threads)
    goals = {"iter_over_jtj_floor_max": 2.0, "torch_lm_over_ours_min": 3.0, "scipy_over_ours_min": 3.0,
             "peak_mem_2m_mb_max": 1024.0}
    for c in configs.values():
        r = c["ratios"]
        c["goals_met"] = {
            "iter_over_jtj_floor": r["iter_over_jtj_floor"] <= goals["iter_over_jtj_floor_max"],
            "iter_over_jtj_floor_nielsen": r["iter_over_jtj_floor_nielsen"] <= goals["iter_over_jtj_floor_max"],
            "torch_lm_over_ours": r["torch_lm_over_ours_per_iter"] >= goals["torch_lm_over_ours_min"],
            "scipy_over_ours": None if r["scipy_over_ours_to_target"] is None
            else r["scipy_over_ours_to_target"] >= goals["scipy_over_ours_min"]}
    first = configs[names[0]]
    out = {k: v for k, v in first.items()}
    out.update(batched(args))
    out["config"] = names[0]
    out["peak_mem_2m_mb"] = None if mem is None else mem["peak_mb"]
    out["goals"] = goals
    out["configs"] = configs
    out["details"] = dict(first["details"], peak_mem=mem if mem is not None else mem_err,
                          peak_mem_2m_train_mb=None if mem is None else mem["peak_mb"] - mem["before_train_mb"],
                          peak_mem_method="VmHWM of a fresh subprocess (python + torch + 2M-sample problem + "
                                          "2 LM epochs); train part = peak - VmRSS just before training")
    if args.json:
        print(json.dumps(out))
    else:
        print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
