"""`accelcal paper`: the paper's Table 1 (LM vs Newton vs gradient descent) over seeds, on independent test drives."""
from __future__ import annotations

import os

from accelcal.commands.sensors import describe_overrides, sensor_overrides
from accelcal.core.vocab import REFERENCES, TIMINGS

HELP = "the paper's Table 1 (LM vs Newton vs gradient descent) over seeds, tested on independent drives"
DESCRIPTION = (
    "Per seed, train the paper's model a_e(k) = f(n(k), a_o(k), a_o(k-1)) (10 tanh hidden units) by "
    "Levenberg-Marquardt, Gauss-Newton and gradient descent from the same initial weights, with trainlm's "
    "stopping rule (validation max_fail 6, best weights restored; epochs 1000; min_grad 1e-7; no goal), on a "
    "synthetic stop-and-go drive of a `paper` sensor unit, and test them, with the closed-form linear and fir "
    "calibrations, on another independent drive of the same unit (seed s: train seed s, test seed s+1000, "
    "unit_seed s). Prints mean +/- 95 % CI over the seeds of RMSE, iterations and trial passes beside the "
    "paper's values, how often LM beats GN and fir, and a verdict on the paper's claim (protocol: "
    "accelcal/evaluate/paper.py)."
)


def add_arguments(p):
    p.add_argument("--plot", metavar="FILE.png", default=None,
                   help="RMSE vs iteration (every seed), test RMSE per seed, outputs vs truth (the paper's Fig. 4)")
    p.add_argument("--repeat", type=int, default=10, help="number of seeds, from --seed on (default 10)")
    p.add_argument("--seeds", default=None, metavar="LIST", help="explicit comma-separated seeds (overrides --repeat)")
    p.add_argument("--seed", type=int, default=0, help="first seed with --repeat (default 0)")
    p.add_argument("--reference", default="truth", choices=REFERENCES,
                   help="training reference (default truth; encoder is the paper's practical case)")
    p.add_argument("--scenario", default="stop-and-go", help="scenario or manoeuvre (default stop-and-go)")
    p.add_argument("--duration", type=float, default=None, help="drive length in s (scenario default)")
    p.add_argument("--gn-rtol", type=float, default=None,
                   help="Gauss-Newton's pseudo-inverse cut-off relative to the largest eigenvalue of J^T J "
                        "(default: the standard P*eps of scipy.linalg.pinvh / MATLAB pinv)")
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), metavar="K",
                   help="processes that run the seeds side by side (default: this machine's cores, at most 2); "
                        "1 runs them in this process. The numbers do not depend on it")
    p.add_argument("--with", dest="extra", default=None, metavar="NAME[,NAME...]",
                   help="trainers beside the table's five, each a row of its own after them (e.g. a plugin: its "
                        "name, or 'package.module:attribute'; README \"Plugins\")")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="sensor spec override of every drive's `paper` unit, dotted TOML key (repeatable; see "
                        "`accelcal sensors --schema`), e.g. --set vibration.enabled=true --set "
                        "vibration.profile=windshield-phone (the preset's vibration is off: a key of a section that "
                        "stays off is refused); recorded in the JSON (sensor_overrides) and the first line")
    p.add_argument("--timing", default="instant", choices=TIMINGS,
                   help="truth to train on and score against: instantaneous (default, the protocol of the "
                        "reproduced table) or band-limited (see `accelcal calibrate --help`)")


def run(args):
    from accelcal.core.cache import Cache
    from accelcal.evaluate.paper import parse_seeds, plot_paper, table

    from accelcal.core.outputs import Output, check_outputs

    check_outputs([Output("--plot", args.plot, (".png",))], force=args.force)
    seeds = parse_seeds(args.repeat, args.seeds, args.seed)
    overrides = sensor_overrides(args.set, ["paper"])
    result, reports = table(seeds, reference=args.reference, timing=args.timing, gn_rtol=args.gn_rtol,
                            scenario=args.scenario, duration=args.duration, cache=Cache(),
                            keep_reports=bool(args.plot), workers=args.workers,
                            extra=tuple(args.extra.split(",")) if args.extra else (),
                            sensor_overrides=overrides)
    if args.plot:
        plot_paper(reports, result, args.plot)
        result["plot"] = str(args.plot)
    return result


def render(r):
    from accelcal.evaluate.stats import fmt   # scipy.stats behind it; kept out of `accelcal --help` like run()'s

    p = r["protocol"]
    g = r["gn_rank_tolerance"]
    world = describe_overrides(r.get("sensor_overrides") or {})
    lines = [f"paper Table 1 on synthetic '{p['scenario']}' drives, sensor 'paper'{' ' + world if world else ''}, "
             f"{r['n_seeds']} seed(s) "
             f"{r['seeds']}, reference {r['reference']}; {p['seeds']}",
             f"scored against {r['scored_against']} on the independent test drive; raw RMSE {fmt(r['raw_rmse'])}, "
             f"floors static {fmt(r['floor_static'])} / filtered {fmt(r['floor_filtered'])} / blind "
             f"{fmt(r['floor_blind'])} m/s^2 (true parameters; blind: with the training power-up's turn-on; "
             "no stop rule reads them)",
             f"stop: epochs {r['stop_rule']['epochs']}, validation max_fail {r['stop_rule']['max_fail']} (best weights), "
             f"min_grad {r['stop_rule']['min_grad']}, no goal; GN rank cut-off {g['rtol']:.3g} ({g['rule']})",
             f"{'method':<8} {'RMSE (mean +/- ci95)':>22} {'+ ' + r['online']['method']:>22} {'iters':>7} "
             f"{'passes':>7} {'reduct%':>8}   {'paper RMSE':>10} {'paper iters':>11}"]
    for row in r["rows"]:
        lines.append(f"{row['method']:<8} {fmt(row['rmse']):>22} {fmt(r['online']['rmse'][row['method']]):>22} "
                     f"{_num(row['iterations_mean'], 7)} "
                     f"{_num(row['trial_passes_mean'], 7)} {_num(row['reduction_pct_mean'], 8, 1)}   "
                     f"{_num(row['paper_rmse'], 10, 4)} {_num(row['paper_iterations'], 11)}")
    for key, s in r.get("gn_rtol_sweep", {}).items():
        lines.append(f"  GN at rtol {key}: {fmt(s['rmse'])} in {s['iterations_mean']:.0f} iterations "
                     f"({s['trial_passes_mean']:.0f} trial passes); LM lower on {s['lm_wins_gn']:.0%} of seeds")
    lines.append(f"lm_wins_gn {_rate(r['lm_wins_gn'])}, lm_wins_fir {_rate(r['lm_wins_fir'])}")
    lines.append(f"verdict: {r['verdict']}")
    if r.get("plot"):
        lines.append(f"plot: {r['plot']}")
    return "\n".join(lines)


def _num(v, width: int, digits: int = 0) -> str:
    # '-' where there is no number (None, or NaN: e.g. no band on the axis)
    return f"{'-':>{width}}" if v is None or v != v else f"{v:>{width}.{digits}f}"


def _rate(v) -> str:
    return "-" if v is None else f"{v:.2f}"
