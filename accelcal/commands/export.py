"""`accelcal export`: write a model or a drive in a format other tools read.

One function per format in :data:`FORMATS` (``--format NAME`` -> ``fn(args) -> dict``), each checking its
own input (a model .npz, a drive .parquet) and writing ``--out`` atomically; a format is one entry here and
a module of its own beside it (``json``: a model, :mod:`accelcal.calib.export_json`)."""
from __future__ import annotations

import json

from accelcal.core.errors import BadInput, did_you_mean

HELP = "write a model (or a drive) in a format other tools read"
DESCRIPTION = (
    "Write SOURCE in the --format's form to --out. --format json: a model from `accelcal calibrate --save` as one "
    "JSON document: a linear calibration as a_cal = M (a_raw - b) (M, b, C and d of a_cal = C a_raw + d, their "
    "units, the frame and the inputs' order written out) with its covariance where the model has one; a network "
    "as its inputs (taps and delays), normalization, weights and the exact forward formula. A few lines of numpy "
    "reproduce `accelcal apply`'s a_cal from it (README \"Exporting a calibration\"). A map the JSON cannot "
    "express (a plugin without a linear form) is refused naming it (exit 2)."
)


def _json(args) -> dict:
    from accelcal.calib.export_json import to_json
    from accelcal.calib.model import CalibrationModel
    from accelcal.core.atomic import atomic_path
    from accelcal.core.outputs import Output, check_outputs

    check_outputs([Output("--out", args.out, (".json",))], inputs=[args.source], force=args.force)
    model = CalibrationModel.load(args.source)
    doc = to_json(model)
    text = json.dumps(doc, indent=1, allow_nan=False)
    with atomic_path(args.out) as tmp:
        tmp.write_text(text + "\n")
    return {"source": str(args.source), "format": "json", "out": str(args.out), "trainer": model.trainer,
            "kind": model.kind, "linear": doc["linear"] is not None, "network": doc["network"] is not None,
            "covariance": (doc["covariance"] or {}).get("value", True) is not None}


#: --format NAME -> its function (args) -> result; other formats (a drive's) are added beside this one
FORMATS = {"json": _json}


def add_arguments(p):
    p.add_argument("source", metavar="SOURCE", help="what to export: a model .npz (--format json)")
    p.add_argument("--format", required=True, metavar="|".join(FORMATS),
                   help="json: a model's calibration as a JSON document (the description says what it holds)")
    p.add_argument("--out", required=True, metavar="FILE", help="the file to write (.json for --format json)")


def run(args):
    fn = FORMATS.get(args.format)
    if fn is None:
        raise BadInput(f"format {args.format!r}{did_you_mean(args.format, FORMATS)} is not one of "
                       f"{', '.join(FORMATS)}", field="--format")
    return fn(args)


def render(r) -> str:
    what = "linear form" if r.get("linear") else ""
    what += (" and " if what and r.get("network") else "") + ("network" if r.get("network") else "")
    return f"wrote {r['out']} ({r['format']}: the {r['trainer']} model's {what or 'map'})"
