"""`accelcal export`: write a model or a drive in a format other tools read.

One function per format in :data:`FORMATS` (``--format NAME`` -> ``fn(args) -> dict``), each checking its
own input (a model .npz, a drive .parquet) and writing ``--out`` atomically; a format is one entry here and
a module of its own beside it (``json``: a model, :mod:`accelcal.calib.export_json`; ``rosbag``: a drive,
:mod:`accelcal.real.rosbag_export`)."""
from __future__ import annotations

import json
from pathlib import Path

from accelcal.core.errors import BadInput, did_you_mean

HELP = "write a model (JSON) or a drive (ROS 2 bag) in a format other tools read"
DESCRIPTION = (
    "Write SOURCE in the --format's form to --out. --format json: a model from `accelcal calibrate --save` as one "
    "JSON document: a linear calibration as a_cal = M (a_raw - b) (M, b, C and d of a_cal = C a_raw + d, their "
    "units, the frame and the inputs' order written out) with its covariance where the model has one; a network "
    "as its inputs (taps and delays), normalization, weights and the exact forward formula. A few lines of numpy "
    "reproduce `accelcal apply`'s a_cal from it (README \"Exporting a calibration\"). A map the JSON cannot "
    "express (a plugin without a linear form) is refused naming it (exit 2). --format rosbag: a drive (or "
    "`accelcal apply`'s output) as a ROS 2 bag folder: sensor_msgs/Imu on /imu (a_raw, w_raw, covariances), its "
    "speed as geometry_msgs/TwistStamped on /vehicle/speed, GNSS fixes as sensor_msgs/NavSatFix on /fix (and "
    "their velocity on /fix_velocity), the calibrated output on /imu/calibrated, every other column on "
    "/accelcal/columns; `accelcal import BAG --format rosbag` gives the drive back."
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


def _rosbag(args) -> dict:
    from accelcal.core.drive import Drive
    from accelcal.real.rosbag_export import export_bag

    src = Path(args.source)
    if not src.is_file():
        raise BadInput("no such drive file", source=str(src), field="SOURCE")
    out = Path(args.out)
    if out.resolve() == src.resolve():
        raise BadInput("the bag would replace its drive; name another folder", source=str(out), field="--out")
    return {"format": "rosbag", **export_bag(Drive.load(src), out, storage=args.storage, epoch_ns=args.epoch_ns,
                                             force=args.force)}


#: --format NAME -> its function (args) -> result
FORMATS = {"json": _json, "rosbag": _rosbag}


def add_arguments(p):
    p.add_argument("source", metavar="SOURCE", help="what to export: a model .npz (--format json) or a drive "
                                                   ".parquet (--format rosbag)")
    p.add_argument("--format", required=True, metavar="|".join(FORMATS),
                   help="json: a model's calibration as a JSON document; rosbag: a drive as a ROS 2 bag folder "
                        "(the description says what each holds)")
    p.add_argument("--out", required=True, metavar="PATH", help="the file (.json) or bag folder (rosbag) to write")
    p.add_argument("--storage", default="mcap", choices=("mcap", "sqlite3"),
                   help="--format rosbag: rosbag2 storage, mcap (default) or sqlite3")
    p.add_argument("--epoch-ns", type=int, default=None, metavar="NS",
                   help="--format rosbag: the stamp of t = 0 in ns (default: the drive's t0_stamp_ns, else "
                        "t0_boot_s, else 0)")


def run(args):
    fn = FORMATS.get(args.format)
    if fn is None:
        raise BadInput(f"format {args.format!r}{did_you_mean(args.format, FORMATS)} is not one of "
                       f"{', '.join(FORMATS)}", field="--format")
    if args.format != "rosbag" and (args.storage != "mcap" or args.epoch_ns is not None):
        raise BadInput("--storage and --epoch-ns are for --format rosbag", field="--format")
    return fn(args)


def render(r) -> str:
    if r.get("format") == "rosbag":
        topics = ", ".join(f"{t} ({v['type']}, {v['messages']})" for t, v in r["topics"].items())
        return f"wrote {r['out']} ({r['storage']}): {r['rows']} rows; topics {topics}"
    what = "linear form" if r.get("linear") else ""
    what += (" and " if what and r.get("network") else "") + ("network" if r.get("network") else "")
    return f"wrote {r['out']} ({r['format']}: the {r['trainer']} model's {what or 'map'})"
