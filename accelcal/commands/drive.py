"""`accelcal drive`: generate a synthetic drive (scenario -> truth -> sensor -> encoder) into a Parquet file"""
from __future__ import annotations

from accelcal.commands.sensors import parse_overrides



def manoeuvre_names() -> tuple[str, ...]:
    """``accelcal.sim.path.manoeuvres.KINDS``, read from that module's source: the one list, without
    the numpy that importing it costs every `accelcal --help` (cli.py builds every command's help)."""
    import ast
    import importlib.util

    origin = importlib.util.find_spec("accelcal.sim.path.manoeuvres").origin
    tree = ast.parse(open(origin, encoding="utf-8").read())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "KINDS" for t in node.targets):
            return tuple(ast.literal_eval(node.value))
    raise RuntimeError(f"no KINDS in {origin}")   # a renamed constant: a bug, caught by the tests


HELP = "generate a synthetic drive (scenario -> truth -> sensor -> encoder) into a Parquet file"
DESCRIPTION = (
    "Run one synthetic drive end to end and write it as a Parquet drive file. SCENARIO is a scenario "
    "file name (see `accelcal scenarios`) or a canonical manoeuvre: " + ", ".join(manoeuvre_names()) + ". "
    "--truth kinematic replays the smoothed path exactly through MuJoCo (mj_inverse); "
    "--truth dynamic simulates the car (suspension, tyres) with a tracking controller and fails (exit 2) "
    "if it cannot follow the path within the tracking bounds. --trajectory FILE.csv instead of --scenario "
    "simulates your own path: time t and the sensor's pose (x, y with qw,qx,qy,qz, or roll,pitch,yaw, or "
    "heading; m and rad, world frame, z up: a drive's own pose columns are one), other names mapped with --map; "
    "the drive's rows are at the sensor ODR from the trajectory's first instant on.")


def add_arguments(p):
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--scenario", help="scenario name or path, or a manoeuvre name")
    src.add_argument("--trajectory", metavar="FILE.csv",
                     help="your own path: CSV/Parquet of t and the sensor's pose (see above) instead of a scenario")
    p.add_argument("--map", default=None, metavar="COL=SRC,...",
                   help="with --trajectory: trajectory column = file column, comma separated, e.g. t=time,heading=psi "
                        "(columns t x y z qw qx qy qz roll pitch yaw heading map themselves)")
    p.add_argument("--driver", default=None, metavar="STYLE",
                   help="ego driver style of a highway-env scenario: calm, normal, aggressive "
                        "(default: the scenario's [ego] style, else normal)")
    p.add_argument("--sensor", default="automotive", help="sensor preset name or TOML path (default automotive)")
    p.add_argument("--truth", default="kinematic", choices=("kinematic", "dynamic"),
                   help="truth mode (default kinematic)")
    p.add_argument("--duration", type=float, default=None, help="seconds (default: the scenario's)")
    p.add_argument("--seed", type=int, default=0, help="drive seed (scenario, noise); default 0")
    p.add_argument("--unit-seed", type=int, default=0,
                   help="sensor unit: the manufacturing draw of its scale, bias, misalignment, ... (default 0: "
                        "every drive is of unit 0 unless this says otherwise, so a new --seed is a new drive and "
                        "power-up of the same unit). It is unit_seed= of the Python API "
                        "accelcal.sim.pipeline.generate_drive, where it defaults to seed instead")
    p.add_argument("--power-up", type=int, default=None, metavar="N",
                   help="power cycle of the unit: its turn-on bias, and with the seeds the noise and "
                        "temperature draw (default: derived from scenario and seed, a new cycle per drive)")
    p.add_argument("--ppr", type=int, default=200, help="wheel encoder pulses per revolution (default 200)")
    p.add_argument("--radius-spread", type=float, default=None, metavar="FRACTION",
                   help="1-sigma rolling-radius error of the encoder wheel per drive, as a fraction (default 0.01: "
                        "pressure, wear and load; 0 for an encoder that knows its radius exactly; at most 0.2)")
    p.add_argument("--vehicle", default="car", help="vehicle model name in models/ or MJCF path (default car)")
    p.add_argument("--lever-arm", default=None, metavar="X,Y,Z",
                   help="imu position from the centre of mass, chassis frame, m (default 0.40,0.20,0.15)")
    p.add_argument("--physics-hz", type=float, default=1000.0, help="physics rate (default 1000)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="sensor spec override, dotted TOML key (repeatable), e.g. noise.density_ug=300")
    p.add_argument("--out", required=True, help="output .parquet file (written atomically)")


def _parse_lever(text):
    from accelcal.core.errors import BadInput

    if text is None:
        return None
    try:
        vals = tuple(float(s) for s in text.split(","))
    except ValueError:
        raise BadInput(f"--lever-arm {text!r} is not X,Y,Z in metres", field="--lever-arm") from None
    if len(vals) != 3:
        raise BadInput(f"--lever-arm {text!r} needs three comma-separated numbers", field="--lever-arm")
    return vals


def _check_numbers(args, pipeline, veh) -> None:
    """The numeric flags, with the pipeline's own messages, before the banner and the simulation
    (pipeline.generate_drive checks them again for the Python API)."""
    import math

    from accelcal.core.errors import BadInput
    from accelcal.sim.sensor.encoder import EncoderSpec

    for name in ("seed", "unit_seed", "power_up"):
        v = getattr(args, name)
        if v is not None and v < 0:
            raise BadInput(f"{name} must be a non-negative integer, got {v!r}", field=f"--{name.replace('_', '-')}")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise BadInput(f"duration {args.duration!r} must be a positive number of seconds", field="--duration")
    if not (math.isfinite(args.physics_hz) and 50 <= args.physics_hz <= 20000):   # sim/vehicle/truth.py's range
        raise BadInput(f"physics rate {args.physics_hz!r} Hz must be within 50..20000", field="--physics-hz")
    if args.radius_spread is not None and not 0.0 <= args.radius_spread <= pipeline.MAX_RADIUS_SPREAD:
        raise BadInput(f"must be a fraction in [0, {pipeline.MAX_RADIUS_SPREAD:g}] (1 sigma), got "
                       f"{args.radius_spread!r}", field="--radius-spread")
    EncoderSpec(ppr=args.ppr, radius=veh.params.wheel_radius).validate()


def run(args):
    from pathlib import Path

    from accelcal.core.errors import BadInput
    from accelcal.core.outputs import Output, check_outputs
    from accelcal.core.progress import log
    from accelcal.sim.sensor.spec_file import load_spec
    from accelcal.sim.vehicle import car as vehicle

    out = Path(args.out)
    check_outputs([Output("--out", out, (".parquet",))], inputs=[args.trajectory], force=args.force)
    lever = _parse_lever(args.lever_arm)
    cfg = vehicle.VehicleConfig(args.vehicle, lever if lever is not None else vehicle.DEFAULT_LEVER_ARM)
    if args.map is not None and args.trajectory is None:
        raise BadInput("--map applies to --trajectory", field="--map")
    if args.trajectory is not None and args.duration is not None:
        raise BadInput("--duration applies to a scenario; a trajectory lasts as long as its file", field="--duration")
    if args.driver is not None and args.trajectory is not None:
        raise BadInput("--driver applies to a highway-env scenario, not to --trajectory", field="--driver")
    overrides = parse_overrides(args.set)
    load_spec(args.sensor, overrides)       # the unit and the scenario named right before the simulator's imports
    from accelcal.sim.path import scenario, scenario_spec

    # a built-in manoeuvre no file names is a scenario too (`accelcal scenarios` lists it): None here
    spec = scenario.check_scenario(args.scenario) if args.trajectory is None else None
    style = None
    if args.driver is not None:
        style = scenario_spec.check_style(args.driver)
        if spec is None:
            raise BadInput(f"applies to highway-env scenarios; {args.scenario!r} is a built-in manoeuvre",
                           field="--driver")
        spec = scenario_spec.with_style(spec, style)
    from accelcal.sim import pipeline, trajectory

    _check_numbers(args, pipeline, vehicle.load(cfg))
    if args.trajectory is not None:   # the file and whether --truth can honour its pose: no simulation
        trajectory.check_trajectory(args.trajectory, args.map, args.truth)
    # the banner once every flag above has passed (a refused flag is one line), and never with --json
    if not args.json:
        log(f"drive: {args.scenario or args.trajectory} truth={args.truth} sensor={args.sensor} seed={args.seed}")
    common = dict(sensor=args.sensor, truth=args.truth, seed=args.seed, unit_seed=args.unit_seed,
                  power_up=args.power_up, sensor_overrides=overrides, ppr=args.ppr, vehicle=cfg,
                  physics_hz=args.physics_hz,
                  **({} if args.radius_spread is None else {"radius_spread": args.radius_spread}))
    if args.trajectory is not None:
        drive = trajectory.generate_drive(args.trajectory, args.map, **common)
    elif style is not None:
        ref = scenario.reference_path(spec, seed=args.seed, duration=args.duration)
        drive = pipeline.generate_drive(ref, **common)
    else:
        drive = pipeline.generate_drive(args.scenario, duration=args.duration, **common)
    drive.save(out)
    m = drive.meta
    return {"out": str(out), "rows": drive.n, "duration_s": drive.duration, "odr_hz": m["odr_hz"],
            "scenario": m["scenario"], "truth_mode": m["truth_mode"], "seed": m["seed"],
            "unit_seed": m["unit_seed"], "power_up": m["power_up"], "vehicle": m["vehicle"]["model"],
            "driver": (m.get("reference") or {}).get("driver"),
            "tracking": {k: v for k, v in m["tracking"].items() if k != "bounds"},
            "encoder_rmse": m["encoder"]["rmse_vs_a_kin_x"],
            "trajectory": (m.get("reference") or {}).get("trajectory")}


def render(r):
    tr = r["tracking"]
    return (f"wrote {r['out']}: {r['rows']} rows, {r['duration_s']:.1f} s at {r['odr_hz']:g} Hz "
            f"({r['scenario']}, {r['truth_mode']} truth, seed {r['seed']}, unit {r['unit_seed']}, "
            f"power-up {r['power_up']})\n"
            f"tracking: lateral RMS {tr.get('lateral_rms', 0):.3f} m, speed RMS {tr.get('speed_rms', 0):.3f} m/s; "
            f"encoder acceleration RMSE {r['encoder_rmse']:.4f} m/s^2")
