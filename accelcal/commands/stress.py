"""`accelcal stress`: sweep calibration over scenarios x sensors x seeds x trainers"""
from __future__ import annotations

import os

from accelcal.core.errors import BadInput
from accelcal.core.vocab import TRUTH_MODES

HELP = "sweep calibration over scenarios x sensors x seeds x trainers"
DESCRIPTION = (
    HELP + ". Give a TOML spec -- a path, or the name of a shipped sweep (listed under SPEC below; "
    "`accelcal stress example` runs sweeps/example.toml from a checkout or a wheel alike) -- or flags for the "
    "common case; flags override the spec's keys. Without a SPEC the flags must name --scenarios, --sensors, "
    "--trainers and --seeds (or --repeat). Results go to OUT/results.jsonl (one line per finished cell, "
    "appended atomically), the "
    "report to OUT/summary.md plus PNG plots. A killed sweep continues with `--resume --out OUT`. Example: "
    "accelcal stress --scenarios brake,slalom --sensors automotive,consumer --seeds 2 --trainers lm,linear "
    "--duration 30 --out out/sweep --workers 2"
)


def _shipped() -> str:
    """The shipped sweeps' names for --help (the ladders beside them are `accelcal ladder`'s)."""
    from accelcal.core.resources import is_ladder, presets

    names = [n for n, p in presets("sweep").items() if not is_ladder(p)]
    return ", ".join(names) if names else "none found"


def add_arguments(p):
    p.add_argument("spec", nargs="?", default=None, metavar="SPEC",
                   help="sweep spec: a TOML path (an existing path wins), or a shipped sweep by name: "
                        f"{_shipped()}")
    p.add_argument("--scenarios", metavar="A,B", help="scenario names, comma separated (required without SPEC)")
    p.add_argument("--sensors", metavar="X,Y", help="sensor preset names, comma separated (required without SPEC)")
    p.add_argument("--seeds", metavar="N|A:B|a,b", help="N seeds 0..N-1, a range A:B or a list (the repeats: "
                                                         "the report gives mean, sd and 95 %% CI over them; "
                                                         "required without SPEC, or --repeat)")
    p.add_argument("--repeat", type=int, metavar="N", help="N repeats: the same as --seeds N")
    p.add_argument("--trainers", metavar="lm,gn,linear", help="trainers, comma separated (required without SPEC); "
                                                             "plugins by name, or by 'package.module:attribute'")
    p.add_argument("--protocols", metavar="cross-drive,...",
                   help="cross-drive (default: train on one drive, test on an independent drive of the same unit), "
                        "same (train and test on blocks of one drive), cross-scenario, cross-unit")
    p.add_argument("--truth", choices=TRUTH_MODES, help="truth mode (default kinematic)")
    p.add_argument("--duration", type=float, metavar="S", help="seconds per drive (default 60)")
    p.add_argument("--axes", metavar="x,y,z", help="axes to calibrate (default x)")
    p.add_argument("--vary", action="append", metavar="KEY=MIN:MAX:STEPS[:log]|KEY=v1,v2",
                   help="sweep one sensor error term, e.g. noise.density_ug=50:500:4 (repeatable)")
    p.add_argument("--design", choices=("oat", "grid"), help="swept terms one at a time (default) or full grid")
    p.add_argument("--evaluator", metavar="NAME", help="calib (default) or synthetic (tests the machinery only)")
    p.add_argument("--out", required=True, metavar="DIR", help="results folder")
    p.add_argument("--workers", type=int, default=None, metavar="K",
                   help="worker processes (local) or local Ray CPUs (default: number of cores)")
    p.add_argument("--backend", choices=("local", "ray", "inline"), default="local",
                   help="local process pool (default), ray (optional extra), inline (one process, debugging)")
    p.add_argument("--ray-address", default=None, metavar="ADDR",
                   help="Ray cluster address for --backend ray (default: start a local Ray)")
    p.add_argument("--resume", action="store_true", help="continue a sweep in OUT, skipping finished cells")
    p.add_argument("--progress", choices=("auto", "bar", "lines", "off"), default="auto",
                   help="a progress bar with ETA (default on a terminal) or one summary line per 10 cells "
                        "(default when stderr is not a terminal); off: no progress (other log lines stay)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr (errors still go there)")
    p.add_argument("--cache", default=None, metavar="DIR",
                   help="drive cache folder passed to every worker (default $ACCELCAL_CACHE or ~/.cache/accelcal)")


#: what a sweep from flags alone must name (with --seeds or --repeat): spec_parse requires them too
_REQUIRED = ("scenarios", "sensors", "trainers")


def parse_vary(text: str) -> dict:
    """``noise.density_ug=50:500:4[:log]`` or ``noise.density_ug=50,100`` -> a [[vary]] table."""
    if "=" not in text:
        raise BadInput(f"{text!r} is not KEY=MIN:MAX:STEPS or KEY=v1,v2", field="--vary")
    key, rhs = (s.strip() for s in text.split("=", 1))
    try:
        if ":" in rhs:
            parts = rhs.split(":")
            if len(parts) not in (3, 4) or (len(parts) == 4 and parts[3] not in ("log", "linear")):
                raise ValueError
            d = {"key": key, "min": float(parts[0]), "max": float(parts[1]), "steps": int(parts[2])}
            if len(parts) == 4:
                d["spacing"] = parts[3]
            return d
        return {"key": key, "values": [float(x) for x in rhs.split(",") if x.strip()]}
    except ValueError:
        raise BadInput(f"{text!r} is not KEY=MIN:MAX:STEPS[:log] or KEY=v1,v2 with numbers",
                       field="--vary") from None


def _mapping(args, parse_seeds) -> dict:
    m: dict = {}
    for name in ("scenarios", "sensors", "trainers", "protocols", "axes"):
        v = getattr(args, name)
        if v is not None:
            m[name] = [s.strip() for s in v.split(",") if s.strip()]
    if "trainers" in m and any(":" in t for t in m["trainers"]):
        # a plugin by its target (accelcal.calib.registry.Registry.add: the workers find it through the
        # environment); the sweep knows it by its name
        from accelcal.calib.registry import TRAINERS

        m["trainers"] = [TRAINERS.add(t) if ":" in t else t for t in m["trainers"]]
    if args.seeds is not None:
        m["seeds"] = parse_seeds(args.seeds)
    if args.repeat is not None:
        m["repeat"] = args.repeat
    for name in ("truth", "duration", "design", "evaluator"):
        v = getattr(args, name)
        if v is not None:
            m[name] = v
    if args.vary:
        m["vary"] = [parse_vary(v) for v in args.vary]
    return m


def run(args):
    # the sweep machinery loads numpy and more (0.16 s): imported here, not for `accelcal --help`
    from accelcal.evaluate import stress
    from accelcal.evaluate.stress.spec import parse_seeds_flag

    from accelcal.core.outputs import Output, check_outputs

    flags = _mapping(args, parse_seeds_flag)
    if not args.spec and not (args.resume and not flags):
        missing = [f"--{k}" for k in _REQUIRED if k not in flags] + \
                  ([] if "seeds" in flags or "repeat" in flags else ["--seeds"])
        if missing:
            raise BadInput(f"without a SPEC the flags must name --scenarios, --sensors, --trainers and --seeds "
                           f"(or --repeat); missing {', '.join(missing)}", field=missing[0])
    if args.spec:
        spec = stress.load_spec_file(args.spec, flags)
    elif args.resume and not flags:
        spec = stress.spec_of_folder(args.out)   # `--resume --out DIR` alone continues DIR's own sweep
    else:
        spec = stress.spec_from_mapping(flags, source="flags")
    # before any cell runs: OUT may be new (made inside a folder that exists) or a sweep's own folder
    # (--resume continues it); the spec was read first, so a misspelt sweep name is the one line
    check_outputs([Output("--out", args.out, folder=True)], force=args.force)
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    quiet = {"log": None} if args.quiet else {}
    return stress.sweep(spec, args.out, workers=workers, backend=args.backend, resume=args.resume,
                        cache_dir=args.cache, ray_address=args.ray_address, progress=args.progress, **quiet)


def render(result):
    from accelcal.evaluate.stress.report import render as _render  # as in run(): not for --help

    return _render(result)
