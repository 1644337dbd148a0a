"""`accelcal calibrate`: train calibrators on drives and report RMSE against the truth."""
from __future__ import annotations

import argparse
import math
import sys
from dataclasses import fields

from accelcal.calib.features import PLAIN_AXES, PLAIN_FEATURES
from accelcal.calib.lm_options import LMOptions
from accelcal.calib.online import METHODS as ONLINE_METHODS
from accelcal.calib.online import check_method
from accelcal.calib.signals import STANDARD_GRAVITY
from accelcal.calib.protocol import parse_axes, truth_columns
from accelcal.calib.registry import TRAINERS, parse_trainers, titles
from accelcal.core.errors import BadInput
from accelcal.core.units import G0
from accelcal.core.vocab import REFERENCES, TIMINGS

#: folds of ``--folds auto`` for one real drive (:data:`accelcal.calib.folds.DEFAULT_FOLDS`, which imports scipy)
DEFAULT_FOLDS = 5

#: trainlm's parameters (MATLAB ``net.trainParam``) as flags, with their help; the defaults shown are
#: :class:`accelcal.calib.lm_options.LMOptions`'s (trainlm's: :func:`_knob_help`).
LM_KNOBS = {   # flag: (type, help, valid, what valid means)
    "--max-fail": (int, "validation failures in a row before stopping, best-validation weights restored; 0: off",
                   lambda v: v >= 0, ">= 0"),
    "--goal": (float, "stop when the training MSE (targets normalized to [-1, 1]) is <= this",
               lambda v: v >= 0, "a finite number >= 0"),
    "--mu": (float, "initial LM damping", lambda v: v > 0, "a finite number > 0"),
    "--mu-dec": (float, "LM damping factor after an accepted step", lambda v: 0 < v < 1, "between 0 and 1"),
    "--mu-inc": (float, "LM damping factor after a rejected step", lambda v: v > 1, "a finite number > 1"),
    "--mu-max": (float, "stop when the LM damping exceeds this", lambda v: v > 0, "a finite number > 0"),
    "--min-grad": (float, "stop when the gradient norm 2 ||J^T e|| / m is below this", lambda v: v >= 0,
                   "a finite number >= 0"),
}


HELP = "train calibrators on drives and report RMSE against the truth"
DESCRIPTION = (
    "Train the neural-network calibrator (Levenberg-Marquardt by default) and/or the baselines on "
    "one or more drives and report, per trainer and axis, the test RMSE (paper eq. 15) against the "
    "truth, the raw RMSE, both floors, RMSE / floor_filtered, the reduction in % and the iterations. "
    "The truth is band-limited by default (--timing band: the true motion through the sensor's own "
    "filters, what a perfect unit would output); the table's header names it. floor_static: the "
    "raw output with every deterministic error undone by the simulated unit's TRUE parameters, "
    "sample by sample (noise, bias drift, vibration and quantization remain). floor_filtered: the "
    "best non-causal linear filter of that output (taps -0.25..+0.25 s on all three axes), fitted "
    "on the test rows themselves: no calibrator should score below it. Both are '-' for a "
    "recording. Drives are cut "
    "chronologically into train/validation/test blocks (70/15/15), or train/validation (85/15) "
    "when --test drives are given. A CSV/Parquet recording without accelcal metadata is imported "
    "with --map (e.g. --map t=time,a_raw_x=ax,a_raw_y=ay,a_raw_z=az,a_enc=ref)."
)


def _trainer_help() -> str:
    """``--trainer``'s help: every trainer's name and title, from the registry's entries (which
    import no trainer, so no torch: cli.py builds this parser for every command, `accelcal --help`
    included). The names are checked when calibrate() runs
    (:func:`accelcal.calib.registry.parse_trainers`: argparse's ``choices`` cannot take a comma list)."""
    names = "; ".join(f"{name}: {title}" for name, title in titles())
    return (f"a trainer, a comma list of them, or all ({names}) (default: lm); a plugin not installed by its "
            "'package.module:attribute' (README \"Plugins\")").replace("%", "%%")


class TrainerHelp(argparse._StoreAction):
    """``--trainer`` whose help is built when it is printed: a plugin's title is read by importing its
    module (:meth:`accelcal.calib.registry.Registry.titles`), which a command that only parses must not pay."""

    @property
    def help(self):
        return _trainer_help()

    @help.setter
    def help(self, value):   # argparse's __init__ sets it; the property is the help
        pass


def _knob_help(flag: str, text: str) -> str:
    """A :data:`LM_KNOBS` flag's help with trainlm's default (LMOptions: a module without torch)."""
    return (f"{text} (trainlm default {getattr(LMOptions(), _knob(flag)):g}; for every trainer of the "
            "call that has the option)")


def add_arguments(p):
    p.add_argument("drives", nargs="+", metavar="DRIVE", help="drive files (.parquet) or recordings (.csv)")
    p.add_argument("--trainer", default="lm", metavar="NAME[,NAME...]|all", action=TrainerHelp)
    p.add_argument("--reference", default="truth", choices=REFERENCES,
                   help="training target: true specific force, true kinematic acceleration, the "
                        "encoder-derived longitudinal acceleration, or a real drive's fused pose's specific force "
                        "(pose: f_ref_*, any axes) (default: truth). A real drive (columns f_ref_*, no truth) is "
                        "scored against f_ref in its band (meta references, else 0-2 Hz) whatever the reference")
    p.add_argument("--timing", default="band", choices=TIMINGS,
                   help="truth to train on and score against: band-limited (f_band/a_band, default) or the "
                        "instantaneous truth at the output instant (f_true/a_kin, which the output lags); "
                        "drives without band-limited columns fall back to the instantaneous truth")
    p.add_argument("--features", default=PLAIN_FEATURES,
                   help="xyz|paper|taps|full|full+gyro or a custom 'x:0,1;y:0;z:0;temp;gyro;noise' (default: "
                        f"{PLAIN_FEATURES}: the three raw axes' current samples, the linear calibration's inputs; "
                        "paper: the paper's n(k), a_o(k), a_o(k-1) of each calibrated axis)")
    p.add_argument("--axes", default=None,
                   help=f"calibrated axes: xyz, x (the paper's case), ... (default: {PLAIN_AXES}; x with "
                        "--reference encoder, which gives x alone)")
    p.add_argument("--test", nargs="+", metavar="DRIVE", default=None, help="separate test drives")
    p.add_argument("--save", metavar="MODEL", default=None,
                   help="save the model of the first trainer listed (.npz, no pickle)")
    p.add_argument("--plot", metavar="FILE.png", default=None, help="plot outputs vs truth and RMSE vs iteration")
    p.add_argument("--rerun", metavar="FILE.rrd", default=None,
                   help="also write a Rerun recording: the (first test, else first training) drive, every "
                        "trainer's calibrated output and training progress; open with `rerun FILE.rrd`")
    p.add_argument("--map", default=None, metavar="COL=SRC,...", help="column mapping for imported recordings")
    p.add_argument("--seed", type=int, default=0, help="seed of the initial weights and the noise input")
    p.add_argument("--hidden", default="10", help="hidden layer sizes, comma-separated (default: 10)")
    p.add_argument("--device", default="cpu", help="torch device (cpu, cuda)")
    p.add_argument("--damping", default="identity", choices=("identity", "marquardt"),
                   help="LM damping matrix: mu*I (trainlm) or mu*diag(J^T J) (Marquardt)")
    p.add_argument("--update", default="trainlm", choices=("trainlm", "nielsen"),
                   help="LM damping update rule: MATLAB trainlm's mu x0.1 / x10 (default; about two trial "
                        "steps per epoch near convergence) or Nielsen's gain ratio (about one)")
    p.add_argument("--epochs", type=int, default=None, help="iteration cap for the network trainers")
    for flag, (kind, text, _, _) in LM_KNOBS.items():
        p.add_argument(flag, type=kind, default=None, metavar=kind.__name__.upper(), help=_knob_help(flag, text))
    p.add_argument("--repeat", type=int, default=None, metavar="N",
                   help="repeat the calibration N times with seeds SEED .. SEED+N-1 (initial weights and the "
                        "paper features' noise input) on the same drives; the table gives mean +/- 95 %% CI, "
                        "the JSON per-seed rows under 'repeats' and win rates of LM under 'wins'")
    p.add_argument("--seeds", default=None, metavar="S,S,...", help="the repeats' seeds as a list, e.g. 0,3,7")
    p.add_argument("--allow-other-unit", action="store_true",
                   help="accept --test drives of another sensor unit than the training drives (by default "
                        "that is refused: a calibration is of one unit)")
    p.add_argument("--turn-on-sigma", default="auto", metavar="auto|none|S[,S,S]",
                   help="the part's turn-on bias repeatability, 1 sigma in m/s^2 (one value, or one per "
                        "calibrated axis, at most 1 g), which the predictive band of a new power-up carries: auto "
                        "(default) "
                        "reads the datasheet figure a simulated drive records (its spec's bias.turn_on_mg); "
                        "a recording needs the number; none estimates the spread from the training drives "
                        "alone (leave-one-drive-out: nothing with one drive, which a warning says)")
    p.add_argument("--online", default="none", metavar="|".join(ONLINE_METHODS),
                   help="the online protocol: none (default: the static map alone), standstill (zero-velocity "
                        "updates of the new power-up's offset at rest: z from |f| = g, x/y of a level car) or "
                        "kalman (an encoder-aided Kalman filter with bias, grade and bank states, gyro-aided where "
                        "the part has one); causal, row by row from each test drive's start, subtracted from every "
                        "model's output; needs the turn-on prior (--turn-on-sigma)")
    p.add_argument("--gravity", default="auto", metavar="auto|G",
                   help="local g in m/s^2 for the online estimators' |f| = g and --level gyro (refused without "
                        "either): "
                        "auto (default) reads the simulated "
                        "world's from the drive metadata, else the standard g_n = " f"{G0}")
    p.add_argument("--encoder-ends", type=float, default=None, metavar="S",
                   help="with --reference encoder (refused with another): seconds at each end of every training "
                        "drive left out of "
                        "training (default 1: the encoder's smoothing derivative is off there; 0 keeps them)")
    p.add_argument("--folds", default="auto", metavar="K|auto|off",
                   help="blocked cross-validation over time: the drive cut into K contiguous blocks, each the test "
                        "block of one fit on the others less a guard (the model's taps and the band filter's reach) "
                        "each side; per trainer and axis the K test RMSEs, their mean and a 95 %% Student-t CI. "
                        f"auto (default): {DEFAULT_FOLDS} for ONE real drive (scored against f_ref) without --test, "
                        "else off; off: the single 70/15/15 split")
    p.add_argument("--fit-band", default=None, metavar="LO,HI",
                   help="band-limit the training regressor and target to LO-HI Hz (the same zero-phase filter as the "
                        "scoring) before the fit: a reference good only in a band is fitted where the raw output's "
                        "vibration does not sit in the regressor (errors in variables attenuate a plain fit's gain); "
                        "LO > 0 also takes the constant from the raw output")
    p.add_argument("--score-band", default=None, metavar="LO,HI",
                   help="a drive scored against f_ref: score in LO-HI Hz (within f_ref's band) in place of f_ref's own")
    p.add_argument("--constant", default="reference", choices=("reference", "raw"),
                   help="where a fitted map's constant comes from: the reference (default) or the raw output (the "
                        "gains fitted to the reference; for a reference whose DC is not the sensor's: the wheels do "
                        "not see the mount's pitch or the road's grade)")
    p.add_argument("--level", default="none", choices=("none", "gyro"),
                   help="with --reference encoder: gyro levels the encoder's acceleration by the pitch the part's "
                        "gyro gives (a_enc - g sin(pitch), leaky-integrated y rate), so the fitted scale does not "
                        "absorb the car's pitch; trained on that specific force and scored against f_band_x")
    p.add_argument("--allow-same-drive", action="store_true",
                   help="accept a --test drive that is a training drive (the same file or simulated drive): "
                        "refused by default, since its rows are ones the fit has seen; every row then says same_drive")
    p.add_argument("--no-drive-offsets", action="store_true",
                   help="fit the training drives pooled, without one offset per power-up (by default every "
                        "trainer fits one per training drive beside the map, so that the map learns the unit "
                        "and not the differences between the drives' turn-on biases)")
    p.add_argument("--plot-regression", metavar="FILE.png", default=None,
                   help="plot every trainer's test output vs the truth per axis with the least-squares line "
                        "and R (MATLAB plotregression); the JSON gets the slopes, intercepts and R under "
                        "'regression'")


def parse_hidden(text) -> tuple[int, ...]:
    """``--hidden 10`` or ``3,3`` -> (10,) / (3, 3) (BadInput naming ``--hidden`` otherwise)."""
    try:
        return tuple(int(h) for h in str(text).split(",") if h.strip())
    except ValueError:
        raise BadInput(f"hidden sizes {text!r} are not integers", field="--hidden") from None


def parse_turn_on_sigma(text: str, axes: str) -> float | list[float] | str | None:
    """``--turn-on-sigma``: ``"auto"``, None for ``none``, or finite numbers >= 0 (one, or one per axis)."""
    text = str(text).strip()
    if text in ("auto", "none"):
        return None if text == "none" else "auto"
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise BadInput(f"{text!r} is not auto, none or numbers in m/s^2", field="--turn-on-sigma") from None
    if any(not math.isfinite(v) or v < 0 for v in vals):
        raise BadInput(f"must be finite and >= 0 (m/s^2, 1 sigma), got {text!r}", field="--turn-on-sigma")
    if any(v > G0 for v in vals):
        # a turn-on repeatability is mg (datasheets: 1-100 mg); beyond 1 g it is a unit mistake, and the
        # band it gives covers everything (1e9: sigma 1.4e9 m/s^2)
        raise BadInput(f"{text} m/s^2 is beyond 1 g ({G0:g} m/s^2): give the part's turn-on bias repeatability "
                       "in m/s^2 (e.g. 0.05 for 5 mg)", field="--turn-on-sigma")
    if len(vals) not in (1, len(axes)):
        raise BadInput(f"takes one value or one per calibrated axis ({len(axes)}), got {len(vals)}",
                       field="--turn-on-sigma")
    return vals[0] if len(vals) == 1 else vals


def parse_gravity(text: str, drives) -> float:
    """``--gravity``: a number (m/s^2, 9.7-9.9: Earth's surface spans 9.78-9.83) or ``auto``: the
    drives' own (``meta["vehicle"]["gravity"]``, the simulated world's), else the standard g."""
    if str(text).strip() == "auto":
        found = {float(g) for d in drives if isinstance(g := ((d.meta or {}).get("vehicle") or {}).get("gravity"),
                                                            (int, float))}
        return found.pop() if len(found) == 1 else STANDARD_GRAVITY
    try:
        g = float(text)
    except ValueError:
        raise BadInput(f"{text!r} is not auto or a number in m/s^2", field="--gravity") from None
    if not 9.7 <= g <= 9.9:
        raise BadInput(f"must be Earth's local gravity, 9.7-9.9 m/s^2, got {text!r}", field="--gravity")
    return g


def knob_options(args, trainers) -> dict:
    """``--epochs`` and :data:`LM_KNOBS` as per-trainer options: each given value goes to every trainer
    whose options have that field (``--mu`` to LM only, ``--max-fail`` to LM, GN, GD and Adam, ...)."""
    given = {"epochs": args.epochs} if args.epochs is not None else {}
    if args.epochs is not None and args.epochs < 0:
        raise BadInput(f"epochs {args.epochs} must be >= 0", field="--epochs")
    for flag, (_, _, valid, need) in LM_KNOBS.items():
        v = getattr(args, _knob(flag))
        if v is None:
            continue
        if not (math.isfinite(v) and valid(v)):
            raise BadInput(f"{flag} {v!r} must be {need}", field=flag)
        given[_knob(flag)] = v
    options = {"lm": {"damping": args.damping, "update": args.update}}
    for t in trainers if given else ():     # a trainer's options load its module (torch): only when needed
        names = {f.name for f in fields(t.options)} if t.options is not None else set()
        for k, v in given.items():
            if k in names:
                options.setdefault(t.name, {})[k] = v
    return options


def _knob(flag: str) -> str:
    return flag.lstrip("-").replace("-", "_")


def check_combination(args, names) -> None:
    """BadInput naming the flag when a flag given does nothing with the others of the call (issue 40:
    ``--encoder-ends`` beside ``--reference truth`` was accepted and ignored). ``names``: the
    trainers' names (:func:`accelcal.calib.registry.parse_trainers`). A flag at its default is not
    checked (argparse cannot tell ``--damping identity`` from no flag)."""
    encoder = args.reference == "encoder"
    if args.encoder_ends is not None and not (math.isfinite(args.encoder_ends) and args.encoder_ends >= 0):
        raise BadInput(f"must be a number of seconds >= 0, got {args.encoder_ends!r}", field="--encoder-ends")
    if args.encoder_ends is not None and not encoder:
        raise BadInput(f"--encoder-ends {args.encoder_ends:g} leaves the ends of the encoder reference out of "
                       f"training; with --reference {args.reference} it does nothing (add --reference encoder or "
                       "drop it)", field="--encoder-ends")
    if str(args.gravity).strip() != "auto" and (parse_gravity(args.gravity, []) and args.online == "none"
                                                and args.level == "none"):
        raise BadInput(f"--gravity {args.gravity} is read by --online and --level gyro only; neither is given",
                       field="--gravity")
    for flag, given in (("--allow-other-unit", args.allow_other_unit), ("--allow-same-drive", args.allow_same_drive)):
        if given and not args.test:
            raise BadInput(f"{flag} is about --test drives; none is given", field=flag)
    if args.seeds is not None and args.seed != 0:
        raise BadInput(f"--seed {args.seed} is not used with --seeds {args.seeds} (the list names every seed)",
                       field="--seed")
    lm_flags = [f for f, v, d in (("--damping", args.damping, "identity"), ("--update", args.update, "trainlm"))
                if v != d]
    if lm_flags and "lm" not in names:
        raise BadInput(f"{lm_flags[0]} {getattr(args, _knob(lm_flags[0]))} is an option of the lm trainer, which "
                       f"this call does not train ({','.join(names)})", field=lm_flags[0])
    knobs = [f for f in ("--epochs", *LM_KNOBS) if getattr(args, _knob(f)) is not None]
    if knobs or args.hidden != "10":
        chosen = [TRAINERS[n] for n in names]    # imports the trainers' modules (torch): only when asked
        for flag in knobs:
            if not any(t.options is not None and _knob(flag) in {f.name for f in fields(t.options)} for t in chosen):
                raise BadInput(f"{flag} {getattr(args, _knob(flag))} is an option of none of the trainers of this "
                               f"call ({','.join(names)})", field=flag)
        if args.hidden != "10" and not any(t.shared_network for t in chosen):
            raise BadInput(f"--hidden {args.hidden} sizes the network, which none of the trainers of this call "
                           f"trains ({','.join(names)})", field="--hidden")


def run(args):
    # the drives and the flags are checked before the calibrator's imports (torch 1.7 s, scipy.signal 1.0 s of CPU),
    # which neither `accelcal --help` nor a bad flag should wait for
    from accelcal.core.drive import load_drives
    from accelcal.core.outputs import Output, check_outputs
    from accelcal.evaluate.seeds import seeds_for

    if args.axes is None:   # the encoder's reference is longitudinal: x is all it can calibrate
        args.axes = "x" if args.reference == "encoder" else PLAIN_AXES
    hidden = parse_hidden(args.hidden)
    seeds = seeds_for(args.repeat, args.seeds, args.seed)
    options = knob_options(args, TRAINERS.values())
    check_combination(args, parse_trainers(args.trainer))
    check_outputs([Output("--save", args.save, (".npz",)), Output("--plot", args.plot, (".png",)),
                   Output("--rerun", args.rerun, (".rrd",)), Output("--plot-regression", args.plot_regression, (".png",))],
                  inputs=[*args.drives, *(args.test or [])], force=args.force)
    check_method(args.online)
    turn_on = parse_turn_on_sigma(args.turn_on_sigma, parse_axes(args.axes))
    train = load_drives(args.drives, args.map)
    if args.no_drive_offsets and len(train) == 1:
        raise BadInput("with one training drive there is one power-up and no per-drive offset to leave out: it does "
                       "nothing (give several drives, or drop it)", field="--no-drive-offsets")
    test = load_drives(args.test, args.map) if args.test else None

    folds = parse_folds(args, train, test)
    if folds:
        return _run_folds(args, train, folds, hidden, options, turn_on)

    from accelcal.calib.api import calibrate
    from accelcal.calib.plots import plot_regression
    from accelcal.evaluate.datasheet import drive_turn_on_sigma
    from accelcal.evaluate.oracle import add_true_turn_on, oracle_floor
    from accelcal.evaluate.repeat import aggregate
    gravity = parse_gravity(args.gravity, [*train, *(test or [])])
    if turn_on == "auto":
        # the datasheet figure the drives name; a recording names none and keeps the estimate
        turn_on = drive_turn_on_sigma([*train, *(test or [])], parse_axes(args.axes))
    # the true turn-on beside the fitted offsets is the evaluation layer's (the calibrator never reads it)
    reports = [add_true_turn_on(calibrate(train, trainers=args.trainer, reference=args.reference, features=args.features,
                         axes=args.axes, test=test, seed=s, device=args.device, hidden=hidden, options=options,
                         floor=oracle_floor, timing=args.timing, allow_other_unit=args.allow_other_unit,
                         turn_on_sigma=turn_on, online=args.online, gravity=gravity,
                         drive_offsets=not args.no_drive_offsets, allow_same_drive=args.allow_same_drive,
                         encoder_ends_s=args.encoder_ends, level=args.level, **_band_options(args)), train)
               for s in seeds]
    report = reports[0]   # the first seed's: its model is saved, plotted and recorded
    summary = aggregate(reports, [{"seed": s} for s in seeds])
    out = {**report.to_dict(), **summary.to_dict()}
    if args.save:
        first = next(iter(report.models))
        report.models[first].save(args.save)
        out["saved"] = {"path": str(args.save), "trainer": first, "seed": seeds[0]}
    if args.plot:
        report.plot(args.plot)
        out["plot"] = str(args.plot)
    if args.plot_regression:
        out["regression"] = plot_regression(report, args.plot_regression)
        out["plot_regression"] = str(args.plot_regression)
    if args.rerun:
        # rerun costs 0.5 s of CPU to import; only --rerun needs it
        from accelcal.viewer import save_drive_recording, split_spans

        shown = (test or train)[0]
        rec = save_drive_recording(shown, args.rerun, models=report.models, show_3d="x" in shown,
                                   split=split_spans(shown, report.info, test_drive=bool(test)))
        out["rerun"] = {"path": rec["path"], "rrd_bytes": rec["rrd_bytes"]}
    if turn_on is None and len(train) == 1 and any(n != "none" for n in report.models):
        # the band's spread of a new power-up's offset is the datasheet's or a leave-one-drive-out estimate
        # (accelcal.calib.uncertainty.residual_sigma); one drive has neither (issue 40: +/- 2 sigma covered 18 %
        # of a new drive; 75 % of a 20 s slalom's next drive, consumer unit 1, linear)
        note = (f"with one training drive (one power-up) no turn-on spread can be estimated (--turn-on-sigma "
                f"{args.turn_on_sigma}): the band leaves out how far a new power-up's offset is off and will not "
                "cover a new drive; give --turn-on-sigma S (the datasheet's turn-on repeatability, m/s^2) or "
                "train on several drives")
        print(f"warning: {note}", file=sys.stderr)
        out["info"]["turn_on_warning"] = note
    out["table"] = report.table() if len(seeds) == 1 else summary.table()
    out["offsets_table"] = offsets_table(report.info.get("offsets"))
    return out


def _band_options(args) -> dict:
    """``--fit-band``, ``--score-band`` and ``--constant`` as calibrate()'s keywords (bands parsed, checked)."""
    from accelcal.calib.inband import parse_band
    return {"fit_band": None if args.fit_band is None else parse_band(args.fit_band, "--fit-band"),
            "score_band": None if args.score_band is None else parse_band(args.score_band, "--score-band"),
            "constant": args.constant}


def parse_folds(args, train, test) -> int | None:
    """``--folds``: the number of folds, or None for the single chronological split. ``auto``: folds for ONE
    training drive scored against f_ref (a real drive) and no --test. BadInput for a count below 2 (the check
    against the drive's rows is :func:`accelcal.calib.folds.check_folds`'s), a word that is neither, or
    folds beside what needs one model (--save, --plot, --rerun, --plot-regression, repeats)."""
    text = str(args.folds).strip()
    where = str(train[0].path) if train and train[0].path else None
    if text == "off":
        return None
    if text == "auto":
        if len(train) != 1 or test:
            return None
        cols = truth_columns(args.reference, parse_axes(args.axes), args.timing, train, level=args.level)
        if cols.band_hz is None:
            return None
        k = DEFAULT_FOLDS
        given = [f for f, v in _one_model_flags(args) if v]
        if given:
            raise BadInput(f"{given[0]} needs one model, and one real drive is cross-validated by default ({k} folds, "
                           f"{k} models): add --folds off to fit the single 70/15/15 split", source=where, field=given[0])
    else:
        try:
            k = int(text)
        except ValueError:
            raise BadInput(f"{text!r} is not a number of folds, auto or off", source=where, field="--folds") from None
        if k < 2:
            raise BadInput(f"{k} fold(s): a cross-validation needs at least 2 (each block tested by a fit on the "
                           "others); --folds off for the single chronological split", source=where, field="--folds")
        if test:
            raise BadInput("--folds cuts the training drive into test blocks; --test drives are a separate test: "
                           "give one or the other", source=where, field="--folds")
        given = [f for f, v in _one_model_flags(args) if v]
        if given:
            raise BadInput(f"{given[0]} needs one model; --folds {k} fits {k}: drop one of them", source=where,
                           field=given[0])
    if len(train) != 1:
        raise BadInput(f"a blocked cross-validation cuts ONE drive; {len(train)} are given (--folds off)",
                       source=where, field="--folds")
    from accelcal.calib.folds import check_folds
    return check_folds(k, train[0].n, where or "DRIVE")


def _one_model_flags(args):
    return (("--save", args.save), ("--plot", args.plot), ("--rerun", args.rerun),
            ("--plot-regression", args.plot_regression), ("--repeat", args.repeat), ("--seeds", args.seeds))


def _run_folds(args, train, k: int, hidden, options, turn_on) -> dict:
    """The blocked cross-validation (:func:`accelcal.calib.folds.calibrate_folds`): its JSON and table."""
    from accelcal.calib import folds as _folds
    from accelcal.calib.api import calibrate

    gravity = parse_gravity(args.gravity, train)
    report = _folds.calibrate_folds(
        train, k, calibrate, trainers=args.trainer, reference=args.reference, features=args.features,
        axes=args.axes, seed=args.seed, device=args.device, hidden=hidden, options=options, timing=args.timing,
        turn_on_sigma=None if turn_on == "auto" else turn_on, online=args.online, gravity=gravity,
        drive_offsets=not args.no_drive_offsets, encoder_ends_s=args.encoder_ends, level=args.level,
        **_band_options(args))
    out = report.to_dict()
    out["table"] = _folds.table(report)
    out["offsets_table"] = None
    return out


def offsets_table(offsets: dict | None) -> str | None:
    """The first trainer's fitted per-power-up offsets as a turn-on estimate in mg, with its std and,
    for simulated drives, the true turn-on (both less their mean over the power-ups)."""
    if not offsets:
        return None
    name, fit = next(iter(offsets.items()))
    mg = 1e3 / G0
    lines = [f"per-drive offsets ({name}; turn-on less the mean over the {len(fit['rows'])} power-ups, mg):"]
    true = fit.get("turn_on_true")
    for d, drive in enumerate(fit["drives"]):
        cells = []
        for k, a in enumerate(fit["axes"]):
            cell = f"{a} {fit['turn_on_est'][d][k] * mg:+7.2f} +/- {fit['offset_std'][d][k] * mg:.2f}"
            if true is not None:
                cell += f" (true {true[d][k] * mg:+7.2f})"
            cells.append(cell)
        lines.append(f"  {drive}: " + "   ".join(cells))
    return "\n".join(lines)


def render(result):
    lines = [result["table"]]
    if result.get("offsets_table"):
        lines.append(result["offsets_table"])
    if result.get("saved"):
        lines.append(f"saved {result['saved']['trainer']} model to {result['saved']['path']}")
    if result.get("plot"):
        lines.append(f"plot: {result['plot']}")
    if result.get("plot_regression"):
        rs = ", ".join(f"{r['trainer']} {r['axis']} {r['r']:.4f}" for r in result["regression"] if r["r"] is not None)
        lines.append(f"regression plot: {result['plot_regression']} (R: {rs})")
    if result.get("rerun"):
        lines.append(f"Rerun recording: {result['rerun']['path']} (open with `rerun {result['rerun']['path']}`)")
    return "\n".join(lines)
