"""`accelcal apply`: run a saved calibration model on a drive or recording."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from accelcal.core.atomic import atomic_path
from accelcal.core.outputs import Output, check_outputs
from accelcal.core.record import calib_view
from accelcal.core.units import G0

from accelcal.calib.online import METHODS as ONLINE_METHODS
from accelcal.calib.online import check_method
from accelcal.commands.calibrate import parse_gravity

HELP = "run a saved calibration model on a drive or recording"
DESCRIPTION = (
    "Load a model saved by `accelcal calibrate --save` (no pickled code is executed) and run it on a "
    "drive or an imported recording; write t, a_cal_<axis>, a_cal_<axis>_std (the per-sample predictive "
    "standard deviation, for models that carry one) and a_raw_<axis> to --out (.parquet or .csv). "
    "The share of rows with a network input outside the model's training envelope is reported "
    "(out_of_envelope_pct; a warning on stderr when above 0). Data of another sample rate than the "
    "training drives' is refused, and so is data of another sensor unit unless --allow-other-unit (a model "
    "file that does not record its unit is applied with a note). If the data has truth columns, the RMSE before/after and the "
    "coverage of the +/- 2 sigma band are reported."
)


def add_arguments(p):
    p.add_argument("model", metavar="MODEL", help="model file (.npz) from `accelcal calibrate --save`")
    p.add_argument("data", metavar="DATA", help="drive (.parquet) or recording (.csv / .parquet with --map)")
    p.add_argument("--out", required=True, metavar="FILE", help="output file, .parquet or .csv")
    p.add_argument("--map", default=None, metavar="COL=SRC,...", help="column mapping for imported recordings")
    p.add_argument("--features", default=None, help="fail unless the model uses this feature set")
    p.add_argument("--axes", default=None, help="fail unless the model calibrates these axes")
    p.add_argument("--online", default="none", metavar="|".join(ONLINE_METHODS),
                   help="correct the output by a causal online estimate of this power-up's offset (see "
                        "`accelcal calibrate --help`); writes bias_est_<axis> and bias_est_<axis>_std. Needs a "
                        "model calibrated with the turn-on prior (--turn-on-sigma)")
    p.add_argument("--gravity", default="auto", metavar="auto|G",
                   help="local g in m/s^2 for --online (auto: the drive's metadata, else the standard g_n = " f"{G0})")
    p.add_argument("--allow-other-unit", action="store_true",
                   help="apply the model to data of another sensor unit than its training drives (by default that "
                        "is refused, as `calibrate --test` refuses it: a calibration is of one unit)")


def run(args):
    # the calibrator imports torch (1.08 s), which `accelcal --help` must not pay
    from accelcal.calib import metrics
    from accelcal.calib.api import apply, load_drive
    from accelcal.calib.model import CalibrationModel
    from accelcal.calib.protocol import parse_axes, truth_columns, usable_for
    from accelcal.calib.uncertainty import coverage

    check_outputs([Output("--out", args.out, (".parquet", ".csv"))], inputs=[args.model, args.data],
                  force=args.force)
    axes = parse_axes(args.axes) if args.axes else None
    model = CalibrationModel.load(args.model, features=args.features, axes=axes)
    out = Path(args.out)
    check_method(args.online)
    drive = load_drive(args.data, args.map)
    gravity = parse_gravity(args.gravity, [drive])
    # the calibrator sees the drive without its truth (accelcal.core.record.calib_view); the truth is this
    # command's, for the scores below (gyro features on a part without a gyro are refused, never fed w_true_*)
    view = calib_view(drive, keep=tuple(model.spec.required_columns(drive)))
    # checks columns, the sample rate and the online state: nothing is written before
    cols = apply(model, view, online=args.online, gravity=gravity, allow_other_unit=args.allow_other_unit)
    env = model.envelope(view)
    # rows the model cannot calibrate (delayed inputs across a gap in t, a raw axis at its rail) are
    # left out of the written file, with every column of theirs, and counted
    ok = usable_for(view, model.spec, model.axes)
    if ok is not None:
        drive = type(drive)({k: np.asarray(v)[ok] for k, v in drive.columns.items()}, drive.meta, drive.path)
        cols = {k: np.asarray(v)[ok] for k, v in cols.items()}
        print(f"note: {int((~ok).sum())} rows of {args.data} left out: their delayed inputs span a gap in t or a raw "
              "axis sits at its rail (clipped)", file=sys.stderr)
    # every written column is finite: a band the model has not got (NaN: an offset-only axis, whose
    # scale error is unknown) is left out and said so, never written as NaN
    dropped = [c for c, v in cols.items() if not np.isfinite(v).all()]
    for c in dropped:
        del cols[c]
    if dropped:
        print(f"note: {', '.join(dropped)} left out: the model has no finite value there (an offset-only axis "
              "has no band: its scale error is unknown)", file=sys.stderr)
    _write(out, cols, model, drive)
    if model.units is None:
        # a model file saved before issue 40 (or by the API) does not say its unit: applied, with a word
        print(f"note: {args.model} does not record the sensor unit it was trained on (saved before units were "
              f"recorded): that {args.data} is of the same unit is not checked", file=sys.stderr)
    result = {"model": str(args.model), "trainer": model.trainer, "data": str(args.data), "out": str(out),
              "rows": int(len(cols["t"])), "axes": "".join(model.axes), "columns": list(cols),
              "left_out": dropped, "rows_left_out": 0 if ok is None else int((~ok).sum()),
              "out_of_envelope_pct": None if env is None else env["pct"],
              "out_of_envelope_inputs": None if env is None else env["inputs"], "online": args.online,
              "model_units": model.units, "allow_other_unit": bool(args.allow_other_unit)}
    if env is not None and env["pct"] > 0:
        worst = ", ".join(f"{c} {v:.2f} %" for c, v in sorted(env["inputs"].items(), key=lambda kv: -kv[1]))
        print(f"warning: {env['pct']:.2f} % of the rows of {args.data} have a network input outside the model's "
              f"training envelope ({worst}); there the output follows the model's linear part: train on drives "
              "covering that range", file=sys.stderr)
    # scored as calibrate scored it: against the truth of the model's timing, if this drive has it
    columns = truth_columns(model.reference, model.axes, model.timing, [drive])
    if columns.has_truth and all(c in drive for c in columns.truth):
        truth = np.stack([np.asarray(drive[c]) for c in columns.truth], axis=1)
        result["scored_against"] = columns.scored_against
        cal = np.stack([cols[f"a_cal_{a}"] for a in model.axes], axis=1)
        raw = np.stack([np.asarray(drive[f"a_raw_{a}"]) for a in model.axes], axis=1)
        result["rmse"] = dict(zip(model.axes, map(float, metrics.rmse(truth, cal))))
        result["raw_rmse"] = dict(zip(model.axes, map(float, metrics.rmse(truth, raw))))
        banded = [a for a in model.axes if f"a_cal_{a}_std" in cols]
        if banded:
            k = [model.axes.index(a) for a in banded]
            std = np.stack([cols[f"a_cal_{a}_std"] for a in banded], axis=1)
            result["coverage_2sigma"] = dict(zip(banded, map(float, coverage(truth[:, k], cal[:, k], std))))
            result["sigma_mean"] = dict(zip(banded, map(float, std.mean(axis=0))))
    return result


def _write(path, cols, model, drive):
    """The drive's own columns and metadata plus the calibrated ones (``meta["applied"]``: which model),
    so that `view`, `drives` and `calibrate` read the result as the drive it is; CSV: the columns."""
    # pyarrow with its csv writer costs 1.07 s to import, not for `accelcal --help`
    import pyarrow as pa
    import pyarrow.csv as pcsv

    from accelcal.core.drive import Drive

    columns = {**{k: v for k, v in drive.columns.items() if k not in cols}, **cols}
    if path.suffix.lower() == ".csv":
        with atomic_path(path) as tmp:
            pcsv.write_csv(pa.table(columns), tmp)
        return
    meta = {**(drive.meta or {}), "applied": {"model_trainer": model.trainer, "model_axes": list(model.axes),
                                              "feature_spec": model.feature_spec, "reference": model.reference,
                                              "columns": list(cols)}}
    Drive(columns, meta).save(path)


def render(r):
    s = f"wrote {r['rows']} rows ({', '.join(r['columns'])}) to {r['out']} using the {r['trainer']} model"
    if "rmse" in r:
        s += "\n" + "  ".join(f"{a}: rmse {r['rmse'][a]:.4f} (raw {r['raw_rmse'][a]:.4f})" for a in r["rmse"])
    if "coverage_2sigma" in r:
        s += "\n" + "  ".join(f"{a}: sigma {r['sigma_mean'][a]:.4f}, +/-2 sigma covers {r['coverage_2sigma'][a]:.3f}"
                              for a in r["coverage_2sigma"])
    if r.get("out_of_envelope_pct") is not None:
        s += f"\nout of the training envelope: {r['out_of_envelope_pct']:.2f} % of the rows"
    return s
