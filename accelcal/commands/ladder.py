"""`accelcal ladder`: climb one sensor term, LM against fir rung by rung, and name the crossover."""
from __future__ import annotations

HELP = "where a network is worth it: LM against fir up a ladder of one sensor term, with the corrected crossover"
DESCRIPTION = (
    "Run a ladder spec (sweeps/NAME.toml with kind = \"ladder\": `accelcal sweeps` lists the shipped ones, "
    "nonlinearity-ladder and temperature-ladder). Per rung and seed: one unit, three training drives (one "
    "power-up each, per-drive offsets) and an independent test drive; LM and the closed-form fir from the "
    "same start, scored against the band-limited truth. Writes OUT/ladder.md (the table), OUT/ladder.json "
    "(every cell) and OUT/ladder.png (LM/fir with its 95 % CI against the nonlinear room, the ratio of the "
    "error no affine calibration can absorb to the white noise), one table and panel per preset (--presets), and "
    "prints per preset the crossover, corrected for testing every rung (one-sided paired t on log LM/fir per "
    "rung, Holm over the rungs: the lowest rung from which every rung to the top is rejected), the trend "
    "verdict (decreasing / increasing / no trend / non-monotone) and marks the rungs outside the preset's "
    "datasheet (accelcal/evaluate/ladder.py, ladder_stats.py)."
)


def add_arguments(p):
    p.add_argument("spec", metavar="SPEC", help="a shipped ladder name (nonlinearity-ladder, temperature-ladder) "
                                                "or a path to a ladder .toml")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for ladder.md, ladder.json, ladder.png")
    p.add_argument("--presets", default=None, metavar="LIST",
                   help="sensor presets to run the ladder on, comma-separated, or 'all' (every shipped preset with "
                        "a nonlinear term); default: the spec's sensor")
    p.add_argument("--seeds", type=int, default=None, metavar="N", help="seeds (units) per rung (default: the spec's)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="sensor spec override of every rung of every preset, dotted TOML key (repeatable; see "
                        "`accelcal sensors --schema`), e.g. vibration.profile=chassis-ecu; a key the ladder sets "
                        "itself (its vary key, its [base]) is refused, as is a key or value some preset does not "
                        "take. Recorded in ladder.json (sensor_overrides) and ladder.md's first lines")
    p.add_argument("--workers", type=int, default=2, metavar="K",
                   help="worker processes (default 2; the numbers do not depend on it)")
    p.add_argument("--force", action="store_true", help="overwrite the outputs of an earlier run in OUT")


def run(args):
    from pathlib import Path

    from accelcal.commands.sensors import parse_overrides, sensor_overrides
    from accelcal.core.cache import Cache
    from accelcal.core.errors import BadInput
    from accelcal.core.outputs import Output, check_outputs
    from accelcal.evaluate import ladder

    if args.workers < 1:
        raise BadInput(f"must be >= 1, got {args.workers}", field="--workers")
    spec = ladder.load_ladder(args.spec, seeds=args.seeds)
    presets = ladder.resolve_presets(spec, args.presets)
    ladder.check_collisions(spec, parse_overrides(args.set))   # the ladder's own keys named before any preset
    spec = ladder.with_overrides(spec, sensor_overrides(args.set, presets), presets)
    out = Path(args.out)
    # OUT itself may be new (made inside a folder that exists); in an existing OUT an earlier run's
    # files are replaced only with --force
    check_outputs([Output("--out", out, folder=True)], force=args.force)
    if out.is_dir():
        check_outputs([Output("--out", str(out / name), (ext,), default=True) for name, ext in
                       (("ladder.json", ".json"), ("ladder.md", ".md"), ("ladder.png", ".png"))], force=args.force)
    result = ladder.run_ladder(spec, presets=presets, workers=args.workers, cache_dir=str(Cache().root))
    paths = ladder.write_outputs(result, out)
    return {k: v for k, v in result.items() if k != "cells"} | {"outputs": paths,
                                                               "crossover_line": ladder.crossover_line(result)}


def render(r):
    from accelcal.evaluate.ladder import report_markdown

    return "\n".join([report_markdown(r), r["crossover_line"], f"wrote {r['outputs']['report']}, "
                      f"{r['outputs']['json']}, {r['outputs']['plot']}"])
