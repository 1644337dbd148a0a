"""`accelcal twin`: the simulator's twin of a real drive (its pose replayed through the simulated car and sensor)"""
from __future__ import annotations

from accelcal.commands.sensors import parse_overrides

HELP = "replay a real drive's motion (its fused pose) through the simulated car and a sensor preset"
DESCRIPTION = (
    "Make the simulator's twin of a real drive: the fused pose's track (pose_e, pose_n, pose_u; pose_yaw "
    "where present) becomes a reference path (a C2 smoothing spline of the plan, "
    "its speed and tangent heading, the road's grade from the height along the path) that the dynamic MuJoCo "
    "car follows, with the chosen sensor preset and mount. The output is an ordinary simulated drive file "
    "(every column a simulated drive has, f_band_* included) over the same span as the real drive, whose "
    "metadata 'twin' names the real drive, how the path was built and the sensor, mount and vibration. "
    "Example: accelcal twin real.parquet --sensor consumer --out twin.parquet")


def add_arguments(p):
    p.add_argument("real", metavar="REAL.parquet", help="a real drive file with the fused pose's columns")
    p.add_argument("--sensor", default="consumer",
                   help="sensor preset name or TOML path (default consumer: a phone-grade part)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="sensor spec override, dotted TOML key (repeatable), e.g. vibration.enabled=true")
    p.add_argument("--mount", default="windshield", metavar="NAME|X,Y,Z",
                   help="where the sensor sits: windshield (0.50,0,0.60; default), console (0.40,0.20,0.15), or "
                        "the imu position from the centre of mass, chassis frame (x forward, y left, z up), m")
    p.add_argument("--seed", type=int, default=0, help="drive seed (the sensor's noise streams); default 0")
    p.add_argument("--unit-seed", type=int, default=0, help="sensor unit (manufacturing draw); default 0")
    p.add_argument("--truth", default="dynamic", choices=("dynamic", "kinematic"),
                   help="dynamic (default): the MuJoCo car follows the path; kinematic: the rigid path replayed")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="twin only the real drive's first S seconds (default: all of it)")
    p.add_argument("--level", action="store_true", help="a level road (no grade from pose_u)")
    p.add_argument("--physics-hz", type=float, default=1000.0, help="physics rate (default 1000)")
    p.add_argument("--out", required=True, help="output .parquet file (written atomically)")


def parse_mount(text: str):
    """A named mount or ``X,Y,Z`` (m) -> what :class:`accelcal.real.twin.TwinConfig` takes."""
    import math

    from accelcal.core.errors import BadInput

    if "," not in text:
        return text
    try:
        vals = tuple(float(s) for s in text.split(","))
    except ValueError:
        raise BadInput(f"--mount {text!r} is not a mount name or X,Y,Z in metres", field="--mount") from None
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
        raise BadInput(f"--mount {text!r} needs three finite comma-separated numbers (m)", field="--mount")
    return vals


def run(args):
    from pathlib import Path

    from accelcal.core.errors import BadInput
    from accelcal.core.outputs import Output, check_outputs
    from accelcal.core.progress import log
    from accelcal.real import twin
    from accelcal.sim.sensor.spec_file import load_spec

    out = Path(args.out)
    check_outputs([Output("--out", out, (".parquet",))], inputs=[args.real], force=args.force)
    if not Path(args.real).is_file():
        raise BadInput("does not exist or is not a file", source=args.real)
    overrides = parse_overrides(args.set)
    load_spec(args.sensor, overrides)      # an unknown preset or key: the preset lookup's own message
    import math
    if not (math.isfinite(args.physics_hz) and 50 <= args.physics_hz <= 20000):
        raise BadInput(f"physics rate {args.physics_hz!r} Hz must be within 50..20000", field="--physics-hz")
    cfg = twin.TwinConfig(sensor=args.sensor, sensor_overrides=overrides, mount=parse_mount(args.mount),
                          seed=args.seed, unit_seed=args.unit_seed, truth=args.truth, duration=args.duration,
                          physics_hz=args.physics_hz, grade=not args.level)
    from accelcal.core.drive import Drive

    real = Drive.load(args.real)
    twin.read_motion(real, args.real, cfg.duration)   # the pose columns, before the banner
    if not args.json:
        log(f"twin: {args.real} sensor={args.sensor} mount={args.mount} truth={args.truth} seed={args.seed}")
    drive = twin.twin_drive(real, cfg)
    drive.save(out)
    m = drive.meta
    return {"out": str(out), "rows": drive.n, "duration_s": float(drive.t[-1] - drive.t[0]),
            "real_duration_s": m["twin"]["of"]["duration_s"], "odr_hz": m["odr_hz"], "twin": m["twin"],
            "tracking": {k: v for k, v in m["tracking"].items() if k != "bounds"},
            "figures": twin.twin_figures(drive, real)}


def render(r):
    f, tw = r["figures"], r["twin"]
    lines = [f"wrote {r['out']}: {r['rows']} rows, {r['duration_s']:.2f} s at {r['odr_hz']:g} Hz, the twin of "
             f"{tw['of']['file']} ({r['real_duration_s']:.2f} s; sensor {tw['sensor']['preset']}, mount "
             f"{tw['mount']['name'] or tw['mount']['lever_arm_m']}, vibration "
             f"{'on' if tw['vibration']['enabled'] else 'off'}, {tw['truth']} truth)",
             f"path: RMS {f['path_rms_m']:.3f} m from the pose's track; speed RMS "
             + ", ".join(f"{f[k]:.3f} m/s vs {w}" for k, w in (("speed_rms_vs_pose", "the pose"),
                                                                ("speed_rms_vs_can", "CAN")) if k in f)]
    for ref in ("f_ref", "a_raw"):
        c = f.get(f"corr_1hz_vs_{ref}")
        if c:
            lines.append(f"f_band vs {ref}, both low-passed at 1 Hz: correlation "
                         + ", ".join(f"{a} {c[a]:.3f}" for a in "xyz"))
    return "\n".join(lines)
