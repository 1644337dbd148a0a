"""`accelcal export`: a drive file as a ROS 2 bag (this branch's stub: --format rosbag only; the JSON export of
a model, --format json, is the plugin branch's and takes MODEL)."""
from pathlib import Path

from accelcal.core.errors import BadInput

HELP = "write a drive (or `accelcal apply`'s output) as a ROS 2 bag"
DESCRIPTION = (HELP + ". --format rosbag: the drive as sensor_msgs/Imu on /imu (a_raw, w_raw, covariances), its speed as "
               "geometry_msgs/TwistStamped on /vehicle/speed, GNSS fixes as sensor_msgs/NavSatFix on /fix (and their "
               "velocity on /fix_velocity), `accelcal apply`'s calibrated output on /imu/calibrated, every other column "
               "on /accelcal/columns; `accelcal import BAG --format rosbag` gives the drive back.")


def add_arguments(p):
    p.add_argument("source", metavar="DRIVE", help="drive file (.parquet), e.g. `accelcal apply`'s output")
    p.add_argument("--format", required=True, choices=("rosbag",), help="rosbag: a ROS 2 bag folder")
    p.add_argument("--out", required=True, help="the bag folder to write")
    p.add_argument("--storage", default="mcap", choices=("mcap", "sqlite3"),
                   help="rosbag2 storage: mcap (default) or sqlite3")
    p.add_argument("--epoch-ns", type=int, default=None, metavar="NS",
                   help="the stamp of t = 0 in ns (default: the drive's t0_stamp_ns, else t0_boot_s, else 0)")


def run(args):
    from accelcal.core.drive import Drive
    from accelcal.real.rosbag_export import export_bag

    src = Path(args.source)
    if not src.is_file():
        raise BadInput("no such drive file", source=str(src), field="DRIVE")
    out = Path(args.out)
    if out.resolve() == src.resolve():
        raise BadInput("the bag would replace its drive; name another folder", source=str(out), field="--out")
    drive = Drive.load(src)
    return export_bag(drive, out, storage=args.storage, epoch_ns=args.epoch_ns, force=args.force)


def render(r):
    topics = ", ".join(f"{t} ({v['type']}, {v['messages']})" for t, v in r["topics"].items())
    return f"wrote {r['out']} ({r['storage']}): {r['rows']} rows; topics {topics}"
