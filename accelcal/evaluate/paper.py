"""The paper's Table 1 (LM vs Newton vs gradient descent), over seeds, without knowledge of the true parameters.

Protocol (same network, same data, same initial weights for every method of a seed):

* data, per seed ``s`` (:func:`seed_drives`): two independent drives of ONE simulated unit of
  the ``paper`` sensor preset (a low-cost part whose raw longitudinal RMSE is ~0.8 m/s^2, the
  level the paper's 96 % reduction implies), scenario ``stop-and-go`` (:mod:`accelcal.sim.path.manoeuvres`:
  seeded cycles of target speeds 20-110 km/h or stops, accelerating at 0.8-3.5 m/s^2, braking at
  0.8-7 m/s^2, cruise 1-6 s, stand 1-4 s, all drawn per phase), 180 s each. The training drive
  is ``seed=s, unit_seed=s``, cut chronologically 85 / 15 into training and validation blocks;
  the test drive is ``seed=s + TEST_SEED_OFFSET, unit_seed=s``: another path, another power-up
  (turn-on bias), other noise and temperature, scored on all its rows. Longitudinal axis only,
  as in the paper.
* model: the paper's eq. 14, a_e(k) = f(n(k), a_o(k), a_o(k-1)), one hidden layer of 10 tanh
  units, linear output (51 weights); inputs/targets mapped to [-1, 1] on the training block;
  initial weights drawn from ``s`` (Nguyen-Widrow).
* one stopping rule for LM, GN and GD, MATLAB ``trainlm``'s defaults (:data:`STOP_RULE`): ``epochs``
  1000, ``max_fail`` 6 consecutive validation failures with the best-validation weights restored,
  ``min_grad`` 1e-7, and no performance goal: every rule reads only the training and validation
  blocks a real user has. (The earlier protocol stopped at 1.1x the static floor, computed from
  the unit's TRUE parameters; that recorded when a method crossed the oracle's line.)
* Gauss-Newton with the standard rank tolerance of its pseudo-inverse step
  (:mod:`accelcal.calib.gauss_newton`: P eps relative to the largest eigenvalue of J^T J);
  :data:`GN_RTOL_SWEEP` reports it again at the larger cut-offs the earlier measurements used.
* per method: test RMSE (paper eq. 15) against the chosen truth, ``iterations`` (epochs run) and
  ``trial_passes``, the passes over the training set that evaluate a candidate (LM: every damped
  try, GN: every line-search try = halvings + 1, GD: one per epoch; the record's ``tries``).
  ``linear`` (bias + scale + misalignment) and ``fir`` (least squares on the network's inputs)
  beside them are closed-form.
* statistics over seeds (:mod:`accelcal.evaluate.stats`): mean, standard deviation and 95 % CI
  per method; ``lm_wins_gn`` / ``lm_wins_fir``: the fraction of seeds on which LM's test RMSE is
  lower; ``verdict``: the comparison with the paper's claim (LM 0.0318 in 12, Newton 0.0326 in
  28, GD 0.0893 at 1000), whatever it says. Both floors (:mod:`accelcal.evaluate.oracle`, from
  the true parameters) are REPORTED beside the table and read by no stop rule.
"""
from __future__ import annotations

import math
import time
from typing import Callable, Sequence

import numpy as np

from accelcal.core.errors import BadInput
from accelcal.core.progress import log

from accelcal.calib.api import calibrate
from accelcal.calib.gauss_newton import STANDARD_RULE, standard_rtol
from accelcal.calib.plot_style import FLOOR, RAW, TRUTH, legend_beside, log_positive, rolling_rmse, window_samples
from accelcal.calib.plots import _pyplot, _save, rmse_curve
from accelcal.calib.online import rescore
from accelcal.calib.registry import TRAINERS, parse_trainers
from accelcal.evaluate.datasheet import drive_turn_on_sigma
from accelcal.evaluate.oracle import oracle_floor
from accelcal.evaluate.pool import WorkerPool
from accelcal.evaluate.stats import fmt, summarize, win_rate
from accelcal.sim.pipeline import generate_drive

#: The paper's Table 1: trainer -> (test RMSE in m/s^2, iterations).
PAPER_TABLE = {"lm": (0.0318, 12), "gn": (0.0326, 28), "gd": (0.0893, 1000)}
#: The rows of the table: the paper's three trainers, then the closed-form baselines.
METHODS = ("lm", "gn", "gd", "linear", "fir")
#: the online protocol put beside the offline one: zero-velocity updates at the drive's stops
#: (the stop-and-go drive stops), the same trained models rescored (accelcal.calib.online.rescore)
ONLINE = "standstill"
PAPER_SCENARIO = "stop-and-go"
#: Test drive of seed s: seed s + TEST_SEED_OFFSET of the same unit (unit_seed s); far above any
#: seed list a table uses, so no test drive is another seed's training drive.
TEST_SEED_OFFSET = 1000
DEFAULT_REPEAT = 10
#: MATLAB trainlm's defaults, no goal (module docstring).
STOP_RULE = {"epochs": 1000, "max_fail": 6, "min_grad": 1e-7}
#: GN again at the cut-offs of the earlier measurements (issue 16: 1e-8, the old default, and 1e-6).
GN_RTOL_SWEEP = (1e-8, 1e-6)
#: One colour per method in every panel of the plot.
COLORS = {"lm": "C0", "gn": "C1", "gd": "C2", "linear": "C3", "fir": "C4"}
PER_METHOD = ("rmse", "iterations", "trial_passes", "reduction_pct", "seconds", "out_of_envelope_pct",
              "sigma_mean", "coverage_2sigma")


def seed_drives(seed: int, *, scenario: str = PAPER_SCENARIO, sensor: str = "paper",
                duration: float | None = None, cache=None, sensor_overrides: dict | None = None) -> tuple:
    """(training drive, test drive) of seed ``seed``: one unit, two independent drives (module docstring);
    ``sensor_overrides`` (dotted spec keys, ``paper --set``) change the unit of both, not their paths or truths."""
    kw = {"sensor": sensor, "duration": duration, "cache": cache, "unit_seed": seed,
          "sensor_overrides": sensor_overrides or None}
    return (generate_drive(scenario, seed=seed, **kw),
            generate_drive(scenario, seed=seed + TEST_SEED_OFFSET, **kw))


def parse_seeds(repeat: int | None = DEFAULT_REPEAT, seeds: str | Sequence[int] | None = None,
                first: int = 0) -> list[int]:
    """The seeds of a table: ``seeds`` (a list or ``"0,1,2"``) if given, else ``first .. first + repeat - 1``."""
    if seeds is not None:
        if isinstance(seeds, str):
            items = [s.strip() for s in seeds.split(",") if s.strip()]
            try:
                out = [int(s) for s in items]
            except ValueError:
                raise BadInput(f"seeds {seeds!r} are not comma-separated integers", field="--seeds") from None
        else:
            out = [int(s) for s in seeds]
        if not out:
            raise BadInput("the seed list is empty: give at least one seed (e.g. --seeds 0,1,2)", field="--seeds")
        if any(s < 0 for s in out):
            raise BadInput(f"seeds must be >= 0, got {out}", field="--seeds")
        if len(set(out)) != len(out):
            raise BadInput(f"seeds {out} repeat a seed (the statistics need independent repeats)", field="--seeds")
        return out
    if repeat is None or isinstance(repeat, bool) or int(repeat) < 1:
        raise BadInput(f"--repeat {repeat} must be >= 1 (the number of seeds)", field="--repeat")
    if first < 0:
        raise BadInput(f"--seed {first} must be >= 0", field="--seed")
    return list(range(int(first), int(first) + int(repeat)))


def _check_rtol(gn_rtol: float | None) -> None:
    if gn_rtol is not None and not (math.isfinite(gn_rtol) and 0 < gn_rtol < 1):
        raise BadInput(f"--gn-rtol {gn_rtol} must be in (0, 1)", field="--gn-rtol")


def trial_passes(model) -> int | None:
    """Passes over the training set that evaluated a candidate (the record's ``tries``); None for a
    closed-form model (no record)."""
    return sum(int(r.get("tries") or 0) for r in model.record) if model.record else None


def _method_row(report, name: str) -> dict:
    r = report.row(name, "x")
    out = {k: r.get(k) for k in ("rmse", "iterations", "reduction_pct", "max_error", "stop_reason", "seconds",
                                 "out_of_envelope_pct", "sigma_mean", "coverage_2sigma", "unexcited")}
    model = report.models[name]
    out["trial_passes"] = trial_passes(model)
    out["best_iteration"] = int(model.best_iteration) if model.record else None
    return out


def run_seed(seed: int, *, reference: str = "truth", timing: str = "instant", gn_rtol: float | None = None,
             drives: tuple | None = None, scenario: str = PAPER_SCENARIO, duration: float | None = None,
             cache=None, sweep: Sequence[float] = GN_RTOL_SWEEP, extra: Sequence[str] = ()) -> tuple[dict, object]:
    """One seed of the table: (its JSON record, the CalibrationReport of the five methods and the ``extra``
    trainers beside them: plugins, :mod:`accelcal.calib.plugin`)."""
    methods = _methods(extra)
    train, test = drives if drives is not None else seed_drives(seed, scenario=scenario, duration=duration,
                                                                 cache=cache)
    # the paper's own network (eq. 14): plain, no linear skip part (calibrate's default is a residual one)
    kw = {"reference": reference, "features": "paper", "axes": ("x",), "seed": seed, "timing": timing,
          "test": [test], "skip": False}
    options = {"lm": STOP_RULE, "gn": {**STOP_RULE, "rtol": gn_rtol}, "gd": STOP_RULE}
    # the datasheet's turn-on repeatability: the band's new-power-up spread and the online prior
    report = calibrate([train], trainers=methods, options=options, floor=oracle_floor,
                       turn_on_sigma=drive_turn_on_sigma([train], "x"), **kw)
    online = rescore(report, [test], ONLINE, gravity=(train.meta.get("vehicle") or {}).get("gravity", 9.81))
    first = report.rows[0]
    rec = {"seed": int(seed), "train_seed": int(train.meta.get("seed", seed)),
           "test_seed": int(test.meta.get("seed", seed + TEST_SEED_OFFSET)),
           "unit_seed": (train.meta.get("seeds") or {}).get("unit_seed", int(seed)),
           "raw_rmse": first["raw_rmse"], "floor_static": first["floor_static"],
           "floor_filtered": first["floor_filtered"], "scored_against": first["scored_against"],
           "methods": {m: _method_row(report, m) for m in methods}, "gn_rtol": {},
           "online": {m: {k: online.row(m, "x")[k] for k in ("rmse", "sigma_mean", "coverage_2sigma")}
                      for m in methods}, "floor_blind": first.get("floor_blind")}
    for rt in sweep:
        rep = calibrate([train], trainers=("gn",), options={"gn": {**STOP_RULE, "rtol": rt}}, **kw)
        rec["gn_rtol"][f"{rt:g}"] = _method_row(rep, "gn")
    return rec, report


def _spread(per_seed: list[dict], key: str) -> dict:
    return summarize([r.get(key) for r in per_seed])


def _method_summary(name: str, rows: list[dict]) -> dict:
    """Mean / CI / std of every per-seed figure of one method, and the per-seed values."""
    out: dict = {"method": name, "name": TRAINERS[name].title}
    for k in PER_METHOD:
        s = _spread(rows, k)
        out[f"{k}_mean"], out[f"{k}_ci95"], out[f"{k}_std"] = s["mean"], s["ci95"], s["std"]
        out[f"{k}_per_seed"] = [r.get(k) for r in rows]
    out["rmse"] = _spread(rows, "rmse")
    out["stop_reasons"] = {s: sum(r.get("stop_reason") == s for r in rows) for s in
                           sorted({str(r.get("stop_reason")) for r in rows})}
    p = PAPER_TABLE.get(name)
    out["paper_rmse"], out["paper_iterations"] = (p if p else (None, None))
    return out


def _paired(a: list, b: list) -> dict:
    return summarize([x - y for x, y in zip(a, b) if x is not None and y is not None])


def _paired_claim(diff: dict) -> tuple[bool | None, str]:
    """Whether the paired difference LM - other excludes 0 at 95 %: True (LM lower), False (other lower),
    None (a tie, or one seed)."""
    d, ci = diff["mean"], diff["ci95"]
    if d is None or ci is None:
        return None, "one seed: no confidence interval"
    if d + ci < 0:
        return True, "below"
    if d - ci > 0:
        return False, "above"
    return None, "tied with (95 % CI)"


def verdict(rows: dict[str, dict], lm_gn: dict, lm_fir: dict, diff_gn: dict, n: int,
            sweep: dict | None = None) -> tuple[str, dict]:
    """One line comparing the measured table with the paper's claim, and the claims one by one.

    LM's RMSE claim over GN counts as held only when the paired 95 % CI of LM - GN over the seeds
    lies below 0; the iteration claim when LM's mean iterations are below GN's."""
    lm, gn, gd, fir, lin = (rows[m] for m in ("lm", "gn", "gd", "fir", "linear"))
    rmse_claim, says = _paired_claim(diff_gn)
    claims = {"lm_rmse_below_gn": rmse_claim,
              "lm_fewer_iterations_than_gn": _lt(lm["iterations_mean"], gn["iterations_mean"]),
              "lm_fewer_trial_passes_than_gn": _lt(lm["trial_passes_mean"], gn["trial_passes_mean"]),
              "gd_worst_of_three": _lt(max(lm["rmse_mean"] or 0, gn["rmse_mean"] or 0), gd["rmse_mean"]),
              "lm_below_linear": _lt(lm["rmse_mean"], lin["rmse_mean"]),
              "lm_below_fir": _lt(lm["rmse_mean"], fir["rmse_mean"]),
              "lm_rmse_below_gn_at_rtol": {k: _paired_claim(v["lm_minus_gn_rmse"])[0]
                                           for k, v in (sweep or {}).items()}}
    fewer = claims["lm_fewer_iterations_than_gn"]
    holds = {True: "holds" if fewer else "holds for the RMSE, not for the iterations",
             False: "does not hold (GN lower)",
             None: "is not established (no significant difference)"}[rmse_claim]
    parts = [f"paper: LM 0.0318 in 12 < Newton 0.0326 in 28 < GD 0.0893 at 1000. Measured over {n} seed(s): "
             f"LM {fmt(lm['rmse'])} in {_it(lm)}, GN {fmt(gn['rmse'])} in {_it(gn)}, GD {fmt(gd['rmse'])} in "
             f"{_it(gd)}; LM's RMSE is {says} GN's (paired LM - GN {fmt(diff_gn)}, LM lower on "
             f"{lm_gn['wins']}/{lm_gn['n']} seeds): at the standard rank cut-off the paper's claim (LM below Newton "
             f"in fewer iterations) {holds}."]
    for k, v in (sweep or {}).items():
        c, w = _paired_claim(v["lm_minus_gn_rmse"])[1], v["lm_vs_gn"]
        parts.append(f"GN at rtol {k}: {fmt(v['rmse'])} in {v['iterations_mean']:.0f} iterations, LM {c} it "
                     f"(LM lower on {w['wins']}/{w['n']}).")
    parts.append(f"Closed form: linear {fmt(lin['rmse'])}, fir {fmt(fir['rmse'])}; LM lower than fir on "
                 f"{lm_fir['wins']}/{lm_fir['n']} seeds, LM {'below' if claims['lm_below_linear'] else 'not below'} "
                 "linear in the mean.")
    return " ".join(parts), claims


def _lt(a, b) -> bool | None:
    return None if a is None or b is None else bool(a < b)


def _it(row: dict) -> str:
    it, tp = row["iterations_mean"], row["trial_passes_mean"]
    return "-" if it is None else f"{it:.0f} iterations ({tp:.0f} trial passes)"


def _seed_task(task) -> tuple[dict, object]:
    """One seed in a pool worker (module-level: the pool pickles it by name)."""
    s, reference, timing, gn_rtol, scenario, duration, cache, sweep, extra, overrides = task
    pair = seed_drives(s, scenario=scenario, duration=duration, cache=cache, sensor_overrides=overrides)
    return run_seed(s, reference=reference, timing=timing, gn_rtol=gn_rtol, drives=pair, sweep=sweep, extra=extra)


def _methods(extra: Sequence[str]) -> tuple[str, ...]:
    """The table's rows: :data:`METHODS`, then the ``extra`` trainers (names of the registry) not among them."""
    return (*METHODS, *(m for m in (parse_trainers(list(extra)) if extra else ()) if m not in METHODS))


def _log_seed(rec: dict, done: int, total: int, t0: float, ts: float | None) -> None:
    m = rec["methods"]
    took = "" if ts is None else f" {time.perf_counter() - ts:.1f} s"
    elapsed = time.perf_counter() - t0
    log(f"paper: seed {rec['seed']} ({done}/{total}){took}: LM {m['lm']['rmse']:.4f} GN {m['gn']['rmse']:.4f} "
        f"GD {m['gd']['rmse']:.4f} fir {m['fir']['rmse']:.4f}; ETA {elapsed / done * (total - done):.0f} s")


def table(seeds: Sequence[int], *, reference: str = "truth", timing: str = "instant", gn_rtol: float | None = None,
          scenario: str = PAPER_SCENARIO, duration: float | None = None, cache=None,
          drives: Callable[[int], tuple] | None = None, sweep: Sequence[float] = GN_RTOL_SWEEP,
          keep_reports: bool = False, workers: int = 1, extra: Sequence[str] = (),
          sensor_overrides: dict | None = None) -> tuple[dict, list]:
    """The table over ``seeds``: (its JSON result, the per-seed CalibrationReports when ``keep_reports``,
    else the first seed's only). ``drives(seed) -> (train, test)`` replaces :func:`seed_drives`.
    ``workers`` > 1: the seeds (their drives and fits) on that many processes, the same numbers.
    ``extra``: trainers beside the five (e.g. a plugin, :mod:`accelcal.calib.plugin`): rows of their own
    after them, in no claim of the verdict. ``sensor_overrides``: dotted sensor spec keys applied to every
    drive's unit (validated by the caller, :func:`accelcal.commands.sensors.sensor_overrides`), recorded in
    the result."""
    overrides = dict(sensor_overrides or {})
    methods = _methods(extra)
    extra = methods[len(METHODS):]
    seeds = parse_seeds(seeds=list(seeds))
    _check_rtol(gn_rtol)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise BadInput(f"workers {workers!r} must be an integer >= 1", field="--workers")
    t0 = time.perf_counter()
    per_seed, reports = [], []
    tasks = [(s, reference, timing, gn_rtol, scenario, duration, cache, tuple(sweep), extra, overrides) for s in seeds]
    if workers > 1 and drives is None and len(seeds) > 1:
        # the seeds on the campaigns' pool (accelcal.evaluate.pool): each fit is single-threaded and
        # seeded, so the numbers are those of the loop below (tests/test_paper.py)
        pool = WorkerPool(min(workers, len(seeds)), preload=(__name__,))
        try:
            futures = [pool.submit(_seed_task, t) for t in tasks]
            results = []
            for i, fut in enumerate(futures):
                results.append(fut.result())
                _log_seed(results[-1][0], i + 1, len(seeds), t0, None)
        finally:
            pool.close()
    else:
        results = []
        for i, s in enumerate(seeds):
            ts = time.perf_counter()
            pair = drives(s) if drives is not None else seed_drives(s, scenario=scenario, duration=duration,
                                                                     cache=cache, sensor_overrides=overrides)
            results.append(run_seed(s, reference=reference, timing=timing, gn_rtol=gn_rtol, drives=pair,
                                    sweep=sweep, extra=extra))
            _log_seed(results[-1][0], i + 1, len(seeds), t0, ts)
    for rec, rep in results:
        per_seed.append(rec)
        if keep_reports or not reports:
            reports.append(rep)
    # an axis whose truth varies less than the noise scores nothing: such seeds stay out of the headline
    counted = [r for r in per_seed if not any(v.get("unexcited") for v in r["methods"].values())]
    rows = {m: _method_summary(m, [r["methods"][m] for r in counted]) for m in methods}
    rm = {m: rows[m]["rmse_per_seed"] for m in METHODS}
    lm_gn, lm_fir = win_rate(rm["lm"], rm["gn"]), win_rate(rm["lm"], rm["fir"])
    diff_gn = _paired(rm["lm"], rm["gn"])
    sweep_rows = {}
    for key in (counted[0]["gn_rtol"] if counted else {}):
        gn_rows = [r["gn_rtol"][key] for r in counted]
        g_rmse = [g["rmse"] for g in gn_rows]
        vs = win_rate(rm["lm"], g_rmse)
        sweep_rows[key] = {**{f"{k}_mean": _spread(gn_rows, k)["mean"] for k in ("rmse", "iterations", "trial_passes")},
                           "rmse": _spread(gn_rows, "rmse"), "rmse_per_seed": g_rmse,
                           "iterations_per_seed": [g["iterations"] for g in gn_rows],
                           "trial_passes_per_seed": [g["trial_passes"] for g in gn_rows],
                           "lm_wins_gn": vs["rate"], "lm_vs_gn": vs, "lm_minus_gn_rmse": _paired(rm["lm"], g_rmse)}
    text, claims = verdict(rows, lm_gn, lm_fir, diff_gn, len(counted), sweep_rows)
    on = {m: summarize([r["online"][m]["rmse"] for r in counted]) for m in methods}
    on_fir = win_rate([r["online"]["lm"]["rmse"] for r in counted], [r["online"]["fir"]["rmse"] for r in counted])
    online = {"method": ONLINE, "rmse": on, "lm_vs_fir": on_fir,
              "coverage_2sigma": {m: summarize([r["online"][m]["coverage_2sigma"] for r in counted]) for m in methods}}
    text += (f" With the {ONLINE} estimate of the new power-up's offset (the same models): LM {fmt(on['lm'])}, "
             f"GN {fmt(on['gn'])}, linear {fmt(on['linear'])}, fir {fmt(on['fir'])} (LM lower than fir on "
             f"{on_fir['wins']}/{on_fir['n']}).")
    first = reports[0]
    result = {
        "rows": [rows[m] for m in methods], "seeds": list(seeds), "n_seeds": len(counted),
        "unexcited_seeds": [r["seed"] for r in per_seed if r not in counted],
        "lm_wins_gn": lm_gn["rate"], "lm_vs_gn": lm_gn, "lm_minus_gn_rmse": diff_gn,
        "lm_wins_fir": lm_fir["rate"], "lm_vs_fir": lm_fir,
        "verdict": text, "claims": claims, "online": online, "floor_blind": _spread(counted, "floor_blind"),
        "raw_rmse": _spread(counted, "raw_rmse"), "floor_static": _spread(counted, "floor_static"),
        "floor_filtered": _spread(counted, "floor_filtered"),
        "floors_note": "from the unit's true parameters (accelcal.evaluate.oracle): reported, read by no stop rule",
        "gn_rank_tolerance": {"rtol": gn_rtol if gn_rtol is not None else standard_rtol(first.info["n_params"]),
                              "rule": STANDARD_RULE if gn_rtol is None else "given (--gn-rtol)"},
        "gn_rtol_sweep": sweep_rows,
        "stop_rule": {**STOP_RULE, "goal": None, "validation": "chronological last 15 % of the training drive, "
                      "best-validation weights restored"},
        "sensor_overrides": overrides,
        "protocol": {"scenario": scenario, "sensor": "paper", "sensor_overrides": overrides, "duration_s": float(first.test["t"][-1] - first.test["t"][0]),
                     "seeds": f"seed s: train drive seed=s, test drive seed=s+{TEST_SEED_OFFSET}, unit_seed=s, "
                              "initial weights seed=s", "test": "all rows of the independent test drive"},
        "scored_against": first.info["scored_against"], "truth_note": first.info["truth_note"],
        "reference": reference, "timing": timing, "network": first.info["network"],
        "n_train": first.info["n_train"], "n_val": first.info["n_val"], "n_test": first.info["n_test"],
        "paper_reduction_pct": 96.0, "per_seed": per_seed, "wall_s": time.perf_counter() - t0}
    return result, reports


def reproduce(seed: int = 0, **kw) -> tuple[dict, object]:
    """One seed of :func:`table`: (its JSON result, its CalibrationReport)."""
    result, reports = table([seed], **kw)
    return result, reports[0]


def plot_paper(reports: Sequence, result: dict, path, *, max_points: int = 3000) -> None:
    """:func:`paper_figure` written to ``path`` (atomic)."""
    plt = _pyplot()
    fig = paper_figure(reports, result, max_points=max_points)
    _save(fig, path)
    plt.close(fig)


def paper_figure(reports: Sequence, result: dict, *, max_points: int = 3000):
    """Four panels, one colour per method throughout, every legend beside its panel: validation
    RMSE vs iteration of LM, GN and GD on every seed (first seed bold); the test RMSE of every
    method on every seed (points) with its mean and 95 % CI (square and bar) and the paper's value
    (x), each marker in the legend; the outputs vs truth on the first seed's test drive (paper
    Fig. 4); under it each method's rolling RMSE against the truth, where the outputs that overlap
    in Fig. 4 come apart. Returns the Figure (unsaved)."""
    from matplotlib.lines import Line2D

    plt = _pyplot()
    fig, ax = plt.subplots(4, 1, figsize=(11, 13), layout="constrained",
                           gridspec_kw={"height_ratios": [1.0, 0.9, 1.0, 0.8]})
    for k, rep in enumerate(reports):
        for name in PAPER_TABLE:
            it, tr, va = rmse_curve(rep.models[name])
            ax[0].plot(np.maximum(it, 0.5), va if va is not None else tr, color=COLORS[name],
                       lw=1.4 if k == 0 else 0.6, alpha=1.0 if k == 0 else 0.35,
                       label=TRAINERS[name].title if k == 0 else None)
    fl = result.get("floor_static", {}).get("mean")
    if fl:
        ax[0].axhline(fl, color=FLOOR, ls="-.", lw=1, label="floor, static (test, mean; not a stop rule)")
    ax[0].set_xscale("log")
    ax[0].set_yscale("log")
    ax[0].set_xlabel("iteration (0 drawn at 0.5)")
    ax[0].set_ylabel("validation RMSE [m/s^2]")
    legend_beside(ax[0])
    ax[0].set_title(f"RMSE vs iteration, {len(reports)} seed(s) (first bold; same network, data and initial weights)",
                    fontsize=10, loc="left")
    for j, row in enumerate(result["rows"]):
        c = COLORS[row["method"]]
        vals = [v for v in row["rmse_per_seed"] if v is not None]
        jitter = np.linspace(-0.15, 0.15, len(vals)) if len(vals) > 1 else np.zeros(len(vals))
        ax[1].scatter(j + jitter, vals, color=c, s=14, alpha=0.7)
        if row["rmse_mean"] is not None:
            ax[1].errorbar(j + 0.3, row["rmse_mean"], yerr=row["rmse_ci95"] or 0.0, color=c, fmt="s", capsize=4)
        if row["paper_rmse"] is not None:
            # left of the seeds: at the mean's place it hid the square when the two agree
            ax[1].scatter(j - 0.3, row["paper_rmse"], color=c, marker="x", s=40)
    ax[1].set_xticks(range(len(result["rows"])), [r["method"] for r in result["rows"]])
    for lab, row in zip(ax[1].get_xticklabels(), result["rows"]):
        lab.set_color(COLORS[row["method"]])        # the method's colour, as in the other panels
    ax[1].set_xlim(-0.5, len(result["rows"]) - 0.5)
    ax[1].set_yscale("log")
    ax[1].set_ylabel("test RMSE [m/s^2]")
    ax[1].set_title("test RMSE on the independent test drive, per method (colour)", fontsize=10, loc="left")
    # the markers mean the same for every method: explain them once, in black
    marks = [Line2D([], [], ls="none", marker="o", ms=4, color="0.2", alpha=0.7),
             Line2D([], [], ls="-", marker="s", ms=5, color="0.2"),
             Line2D([], [], ls="none", marker="x", ms=6, color="0.2")]
    legend_beside(ax[1], marks, ["one seed (point)", f"mean over {len(reports)} seed(s), bar 95 % CI\n"
                                 "(no bar: one seed)", "the paper's Table 1 value"])
    rep = reports[0]
    t = rep.test["t"]
    step = max(1, len(t) // max_points)
    truth = rep.test["truth"][:, 0]
    ax[2].plot(t[::step], rep.test["raw"][::step, 0], color=RAW, lw=0.8, label="raw accelerometer")
    ax[2].plot(t[::step], truth[::step], color=TRUTH, lw=1.2, label=f"truth ({result.get('scored_against')})")
    win = window_samples(t, 1.0)
    first = {r["method"]: (r["rmse_per_seed"] or [None])[0] for r in result["rows"]}
    for name in reversed(METHODS):   # LM drawn last, on top
        pred = rep.test["predictions"][name][:, 0]
        ax[2].plot(t[::step], pred[::step], color=COLORS[name], lw=0.9, label=TRAINERS[name].title)
        rm = first.get(name)
        ax[3].plot(t[::step], rolling_rmse(pred - truth, win)[::step], color=COLORS[name], lw=0.9,
                   label=f"{name}: test RMSE {rm:.3g}" if rm is not None else name)
    ax[2].set_ylabel("longitudinal acceleration [m/s^2]")
    ax[2].tick_params(labelbottom=False)
    h, lab = ax[2].get_legend_handles_labels()
    legend_beside(ax[2], h[:2] + h[2:][::-1], lab[:2] + lab[2:][::-1])     # LM first, as in the table
    ax[2].set_title("outputs vs truth on the independent test drive (paper Fig. 4)", fontsize=10, loc="left")
    ax[3].sharex(ax[2])
    # the floor of the drive drawn here (the first seed's), else the mean over the seeds
    fl_line = (result.get("per_seed") or [{}])[0].get("floor_static") or fl
    if fl_line:
        ax[3].axhline(fl_line, color=FLOOR, ls="-.", lw=1, label=f"floor, static {fl_line:.3g}")
    log_positive(ax[3], [ln.get_ydata() for ln in ax[3].lines])
    ax[3].set_ylabel("RMSE [m/s^2]")
    ax[3].set_xlabel(f"t [s] (test drive of seed {result['seeds'][0]})")
    ax[3].set_title(f"each output minus truth, RMS over {win * float(np.median(np.diff(t))):.2g} s (log scale; "
                    "lower is better)", fontsize=10, loc="left")
    h, lab = ax[3].get_legend_handles_labels()
    n = len(METHODS)
    legend_beside(ax[3], h[:n][::-1] + h[n:], lab[:n][::-1] + lab[n:])
    return fig
