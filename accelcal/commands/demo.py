"""`accelcal demo`: the main job on defaults."""
from pathlib import Path

from accelcal.commands.calibrate import parse_hidden
from accelcal.commands.sensors import describe_overrides, sensor_overrides
from accelcal.core.vocab import REFERENCES, TIMINGS, TRUTH_MODES
from accelcal.evaluate.demo_config import DemoConfig

HELP = "run the main job on defaults: train LM and baselines on a mix of drives, test on another, repeat"
DESCRIPTION = (
    HELP + ". Each repeat r generates the training drives (--train scenarios) and one test drive of another "
    "scenario (--test, by default intersection: it stops at the line, so the online estimator has rest to use), "
    "all of one sensor unit (--seed) with drive seed SEED + 2r (each its own power cycle), trains every trainer on "
    "the mix and scores it on the whole test drive, offline and under --online. It prints per protocol one short "
    "table (per trainer and axis the test RMSE over the protocol's floor, mean +/- 95 % CI over the repeats, and "
    "the +/- 2 sigma coverage) and its verdict lines (LM against each trainer by a sign test over the repeat-axis "
    "pairs; what the online estimate bought), in at most 40 lines; --verbose adds the full tables. Writes "
    "drive.parquet (repeat 0's test drive), results.json (every number), comparison.png, recording.rrd (open "
    "with `rerun FILE`) and lm.model.npz into --out.")


def add_arguments(p):
    d = DemoConfig()
    p.add_argument("--out", default=str(d.out), help=f"output folder (default {d.out})")
    p.add_argument("--train", default=",".join(d.train),
                   help=f"comma list of training scenarios (default {','.join(d.train)}; see `accelcal scenarios`)")
    p.add_argument("--test", default=d.test, help=f"test scenario, none of --train (default {d.test})")
    p.add_argument("--sensor", default=d.sensor, help=f"sensor preset (default {d.sensor}; see `accelcal sensors`)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="sensor spec override of every drive's unit, dotted TOML key (repeatable; see `accelcal "
                        "sensors --schema`), e.g. vibration.profile= (empty: no mount vibration) or "
                        "vibration.profile=chassis-ecu; recorded in results.json (sensor_overrides) and the first "
                        "line. The cached paths and truths are shared with the run without it")
    p.add_argument("--truth", default=d.truth, choices=TRUTH_MODES, help=f"truth mode (default {d.truth})")
    p.add_argument("--duration", type=float, default=d.duration,
                   help="length of every drive in s (default: each scenario's own)")
    p.add_argument("--seed", type=int, default=d.seed,
                   help="the sensor unit; repeat r uses drive and weight seed SEED + 2r (default 0)")
    p.add_argument("--repeats", type=int, default=d.repeats, help=f"train/test repeats (default {d.repeats})")
    p.add_argument("--reference", default=d.reference, choices=REFERENCES,
                   help="training reference (evaluation is always against the matching truth)")
    p.add_argument("--timing", default=d.timing, choices=TIMINGS,
                   help="truth to train on and score against: band-limited (default) or instantaneous "
                        "(see `accelcal calibrate --help`)")
    p.add_argument("--axes", default=d.axes, help=f"calibrated axes, e.g. x or xyz (default {d.axes})")
    p.add_argument("--trainers", default=d.trainers,
                   help="comma list of trainer names (see `accelcal calibrate --help`) or all (default)")
    p.add_argument("--features", default=d.features, help=f"network inputs (default {d.features})")
    p.add_argument("--online", default=d.online, metavar="none|standstill|kalman",
                   help=f"the online protocol shown beside the offline one: the same models, each test output "
                        f"corrected by a causal estimate of the new power-up's offset (default {d.online}; "
                        "none: offline only; see `accelcal calibrate --help`)")
    p.add_argument("--first-order-epochs", metavar="N|none", default=None,
                   help=f"epoch cap of gd and adam (default {d.first_order_epochs}; none: their own, 1000 and 3000); "
                        "the output says in how many repeats it stopped them and whether they were still improving")
    p.add_argument("--verbose", action="store_true",
                   help="print the full tables (floors, raw, truth RMS, envelope, stop reasons, win rates) after the "
                        "short ones; results.json has every number either way")
    p.add_argument("--hidden", default=",".join(str(h) for h in d.hidden),
                   help=f"hidden layer sizes (default {','.join(str(h) for h in d.hidden)})")
    p.add_argument("--workers", type=int, default=None, metavar="K",
                   help="processes that make the drives and fit the repeats side by side; 1 runs everything in "
                        "this process (default: this machine's cores, at most 2, when a drive has to be "
                        "simulated, else 1). The numbers do not depend on it")


def _check_scenarios(args) -> None:
    """Every --train and the --test scenario exist, the flag the user gave named in the message
    (the scenario check itself speaks of `drive --scenario`)."""
    from accelcal.core.errors import BadInput
    from accelcal.sim.path.scenario import check_scenario

    for flag, names in (("--train", args.train.split(",")), ("--test", [args.test])):
        for name in (n.strip() for n in names if n.strip()):
            try:
                check_scenario(name)
            except BadInput as exc:
                if exc.field != "--scenario":
                    raise
                msg = str(exc).removeprefix("--scenario: ")
                raise BadInput(msg, field=flag, source=exc.source) from None


def parse_epochs(text: str) -> int | None:
    """``--first-order-epochs``: an integer >= 0, or ``none``."""
    from accelcal.core.errors import BadInput

    t = str(text).strip().lower()
    if t == "none":
        return None
    try:
        n = int(t)
    except ValueError:
        n = -1
    if n < 0:
        raise BadInput(f"{text!r} is not an integer >= 0 or none", field="--first-order-epochs")
    return n


def first_order_epochs(args, default):
    """``--first-order-epochs`` as given (refused, naming the flag, where no chosen trainer has epochs to
    cap: the README's rule for flags that would do nothing), else the demo's default."""
    from accelcal.calib.registry import parse_trainers
    from accelcal.core.errors import BadInput

    if args.first_order_epochs is None:
        return default
    n = parse_epochs(args.first_order_epochs)
    if not {"gd", "adam"} & set(parse_trainers(args.trainers)):
        raise BadInput(f"{args.first_order_epochs!r} would do nothing: neither gd nor adam is in --trainers "
                       f"{args.trainers!r}", field="--first-order-epochs")
    return n


def run(args):
    # torch, the simulator and rerun (seconds): imported here, not for `accelcal --help`
    from accelcal.evaluate.demo import finish_demo, run_demo
    from accelcal.viewer import save_drive_recording, split_spans

    from accelcal.core.outputs import Output, check_outputs

    # the demo's own folder (its documented contract: made if missing, its files rewritten each run)
    check_outputs([Output("--out", args.out, folder=True, parents=True)], force=args.force)
    _check_scenarios(args)
    overrides = sensor_overrides(args.set, [args.sensor])
    cfg = DemoConfig(out=Path(args.out), train=tuple(s.strip() for s in args.train.split(",") if s.strip()),
                     test=args.test, sensor=args.sensor, truth=args.truth, duration=args.duration,
                     seed=args.seed, repeats=args.repeats, reference=args.reference, timing=args.timing,
                     axes=args.axes, trainers=args.trainers, features=args.features,
                     hidden=parse_hidden(args.hidden), online=args.online, workers=args.workers,
                     first_order_epochs=first_order_epochs(args, DemoConfig().first_order_epochs),
                     sensor_overrides=overrides)
    demo = run_demo(cfg)
    # the demo's recording shows its test drive, which no model trained on: all of it is test
    save_drive_recording(demo.drive, demo.recording, models=demo.report.models,
                         split=split_spans(demo.drive, demo.report.info, test_drive=True))
    return {**finish_demo(demo), "verbose": bool(args.verbose)}


def render(r):
    """Per protocol its short table and verdict lines (accelcal.evaluate.demo_summary); the full tables
    with ``--verbose``. The non-verbose output, progress lines on stderr included, stays within 40
    lines (tests/test_demo.py)."""
    t = r["timings"]
    seeds = ", ".join(str(x["drive_seed"]) for x in r["repeats"])
    n_pairs = max((w["n"] for w in r["wins"].values()), default=0)
    lines = [f"demo: trained on {', '.join(r['train_scenarios'])}; tested on {r['test_scenario']} (unseen); "
             f"{r['n_repeats']} repeats (seeds {seeds}), '{r['sensor']}' unit {r['seed']}"
             f"{' ' + describe_overrides(r['sensor_overrides']) if r.get('sensor_overrides') else ''}, "
             f"vs {r['results'][0].get('scored_against') if r['results'] else '-'}",
             "rmse/fp: test RMSE / the protocol's floor (1: all it allows), mean +/- 95 % CI over the repeats; "
             "cov: +/- 2 sigma coverage ('-': no band)",
             f"lm vs X w/t/l: wins/ties/losses over {n_pairs} repeat-axis pairs, claims by a sign test at 5 %, "
             "(r x): mean RMSE ratio; !: unexcited"]
    for p in r["summary"]["protocols"]:
        lines += ["", p["title"] + ":", p["table"], *p["verdict"]]
    if r["summary"].get("budget_line"):
        lines += ["", r["summary"]["budget_line"]]
    if r.get("verbose"):
        lines += ["", "offline, in full:", r["table"]]
        if r.get("online"):
            lines += ["", f"online ({r['online']['method']}), in full:", r["online"]["table"]]
        lines.append("")
    lines += [f"wrote {r['drive']}, {r['plot']}, {r['recording']}" + (f", {r['model']}" if r["model"] else "")
              + f" (repeat 0) in {t['total_s']:.1f} s (drives {t['drive_s']:.1f}, calibration {t['calibrate_s']:.1f}, "
              f"outputs {t['outputs_s']:.1f})",
              f"next: `rerun {r['recording']}` to look at it, `accelcal apply {r['model']} YOUR.parquet --out X` "
              "to calibrate another drive" + ("" if r.get("verbose") else "; --verbose for the full tables")]
    return "\n".join(lines)
