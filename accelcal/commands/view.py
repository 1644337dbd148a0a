"""`accelcal view`: log a drive, a calibration or a sweep to Rerun"""
from __future__ import annotations

import os
from pathlib import Path

from accelcal.core.errors import BadInput

HELP = "log a drive, a calibration or a sweep to Rerun"
DESCRIPTION = (
    "Log a drive (3D scene: road lanes, ego car following its pose, traffic, path; time series of truth, raw and "
    "calibrated specific force and their errors per axis, encoder reference, speed, steering, temperature) or a "
    "stress sweep folder (per-cell metrics on a 'cell' timeline, bar charts, the worst cell's drive in its own tab) "
    "to a Rerun recording with a default blueprint. Headless by default: writes a .rrd that anyone opens with "
    "`rerun FILE.rrd` (default: next to the input). --spawn opens the native viewer; --serve serves the web viewer "
    "on 127.0.0.1 only."
)


def add_arguments(p):
    p.add_argument("target", metavar="DRIVE|DIR", help="a drive .parquet file, or a stress sweep output folder")
    p.add_argument("--model", action="append", default=[], metavar="[NAME=]MODEL",
                   help="a saved calibration model to apply to the drive (repeatable); its calibrated output, error "
                        "and training record are logged under NAME (default: the file's stem)")
    p.add_argument("--save", metavar="FILE.rrd",
                   help="where to write the recording (default: DRIVE with .rrd suffix, or DIR/sweep.rrd, "
                        "an existing file blocks it unless --force)")
    p.add_argument("--force", action="store_true",
                   help="replace an existing output file (--save, its default name, --png); without it none is replaced")
    sink = p.add_mutually_exclusive_group()
    sink.add_argument("--spawn", action="store_true", help="also open the native Rerun viewer on the recording")
    sink.add_argument("--serve", action="store_true",
                      help="also serve the web viewer on 127.0.0.1 until Ctrl-C (or --serve-seconds)")
    p.add_argument("--serve-seconds", type=float, default=None, metavar="S",
                   help="with --serve: stop serving after S seconds")
    p.add_argument("--web-port", type=int, default=None, help="with --serve: web viewer HTTP port (default: free)")
    p.add_argument("--grpc-port", type=int, default=None, help="with --serve: gRPC port (default: free)")
    p.add_argument("--png", metavar="FILE.png", help="also write a matplotlib PNG of the same panels (drives)")
    p.add_argument("--no-3d", action="store_true",
                   help="skip the 3D scene (a recording without pose columns x,y,z,qw,qx,qy,qz has none anyway: "
                        "the view leaves it out and says so)")
    p.add_argument("--worst-by", default="reduction_pct", choices=("reduction_pct", "rmse", "excess"),
                   help="sweep: how the worst cell is picked: smallest RMSE reduction, largest RMSE, or largest "
                        "RMSE / floor_filtered, the best non-causal linear filter given the true unit "
                        "parameters (default: reduction_pct)")
    p.add_argument("--no-worst-drive", action="store_true",
                   help="sweep: do not load or regenerate the worst cell's drive")


def _parse_models(specs: list[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for spec in specs:
        name, sep, path = spec.partition("=")
        if not sep:
            name, path = Path(spec).stem, spec
        if not name or not path:
            raise BadInput(f"--model {spec!r} is not [NAME=]PATH", field="--model")
        if name in out:
            raise BadInput(f"--model name {name!r} given twice", field="--model")
        out[name] = path
    return out


def preset_values(cells: list) -> dict[str, dict[str, float]]:
    """sensor -> {swept key: the preset's own value}: what a cell that does not override a key runs
    with (so the base cell reads ``noise.density_ug=80 (preset)`` and sorts among the swept ones);
    the stress report's :func:`accelcal.evaluate.stress.report.preset_values` per sensor."""
    # the stress report reads the simulator's presets: only a sweep view needs them
    from accelcal.evaluate.stress.report import preset_values as of_preset

    keys = sorted({k for c in cells for k in (c.get("params") or {})})
    return {sensor: {k: v for k, v in of_preset(sensor, keys).items()
                     if isinstance(v, (int, float)) and not isinstance(v, bool)}
            for sensor in sorted({str(c.get("sensor")) for c in cells})}


def run(args) -> dict:
    # pyarrow (0.15 s CPU) here, not for `accelcal --help`; rerun (0.5 s CPU) after the flags and files are checked
    from accelcal.core.drive import POSE_COLUMNS, Drive
    from accelcal.core.progress import log

    target = Path(args.target)
    if args.serve_seconds is not None and args.serve_seconds <= 0:
        raise BadInput(f"--serve-seconds is {args.serve_seconds}, expected > 0", field="--serve-seconds")
    for flag in ("web_port", "grpc_port"):
        v = getattr(args, flag)
        if v is not None and not (1 <= v <= 65535):
            raise BadInput(f"--{flag.replace('_', '-')} is {v}, expected 1..65535", field=f"--{flag.replace('_', '-')}")
    from accelcal.core.outputs import Output, check_outputs

    # checked before anything is written; a name the command chooses replaces nothing without --force
    default = (target / "sweep.rrd") if target.is_dir() else target.with_suffix(".rrd")
    check_outputs([Output("--png", args.png, (".png",)),
                   Output("--save", args.save or default, (".rrd",), default=not args.save)],
                  inputs=[target, *(_parse_models(args.model).values() if args.model else [])], force=args.force)
    drive = None if target.is_dir() else Drive.load(target)
    from accelcal import viewer

    if target.is_dir():
        if args.model:
            raise BadInput("--model applies to a drive, not to a sweep folder", field="--model")
        if args.png:
            raise BadInput("--png applies to a drive, not to a sweep folder", field="--png")
        # the worst cell's drive is rebuilt with the simulator and retrained with torch: sweeps only
        from accelcal.evaluate.stress.worst import load_results, worst_cell

        out = Path(args.save) if args.save else target / "sweep.rrd"
        cells = load_results(target)
        worst = worst_cell(target, cells, args.worst_by, with_drive=not args.no_worst_drive)
        split = None
        if worst.drive is not None and worst.cell is not None:
            # `same` trains and tests on blocks of the drive shown; the other protocols show the cell's test drive
            split = viewer.split_spans(worst.drive, None, test_drive=worst.cell.get("protocol") != "same")
        result = viewer.save_sweep_recording(cells, out, worst=worst.cell, worst_by=args.worst_by, drive=worst.drive,
                                             models=worst.models, note=worst.note, source=target,
                                             presets=preset_values(cells), split=split)
        result = {"kind": "sweep", "input": str(target), **_summarize(result)}
    else:
        models = {name: viewer.load_model(path) for name, path in _parse_models(args.model).items()}
        out = Path(args.save) if args.save else target.with_suffix(".rrd")
        show_3d = not args.no_3d and all(c in drive.columns for c in POSE_COLUMNS)
        lacks = viewer.missing_parts(drive, show_3d=not args.no_3d)
        if lacks:  # one line: what the view leaves out, so empty space is not a surprise
            log(f"accelcal view: {target.name} has {'; '.join(lacks)}")
        result = viewer.save_drive_recording(drive, out, models, show_3d=show_3d)
        result = {"kind": "drive", "input": str(target), **_summarize(result), "lacks": lacks}
        if args.png:
            result["png"] = viewer.plot_drive_png(drive, args.png, models, show_3d=show_3d)
    if args.spawn or args.serve:
        from accelcal.core.outputs import commit

        commit()   # the recording is complete: a Ctrl-C that ends --serve keeps it
    if args.spawn:
        result["spawn"] = viewer.spawn(out)
    if args.serve:
        result["serve"] = viewer.serve(out, seconds=args.serve_seconds, web_port=args.web_port,
                                       grpc_port=args.grpc_port)
    return result


def _summarize(result: dict) -> dict:
    series = result.pop("series", {})
    return {"rrd": result.pop("path"), "rrd_bytes": result.pop("rrd_bytes"), "entities": len(series),
            "samples": int(sum(series.values())), **result}


def render(result: dict) -> str:
    lines = [f"wrote {result['rrd']} ({result['rrd_bytes'] / 1e6:.2f} MB, {result['entities']} series, "
             f"{result['samples']} samples) from {result['kind']} {result['input']}"]
    if result.get("models"):
        lines.append(f"calibrated outputs: {', '.join(result['models'])}")
    if result["kind"] == "sweep":
        lines.append(f"cells: {result['cells']} ({result['failed']} failed)")
        w = result.get("worst")
        if w:
            lines.append(f"worst cell by {w['by']}: {w.get('name', w['cell'])} (cell timeline {w['index']}); drive: "
                         f"{result.get('worst_drive') or 'not included'}")
    if result.get("png"):
        lines.append(f"wrote {result['png']}")
    if result.get("serve"):
        lines.append(f"served at {result['serve']['url']} for {result['serve']['served_s']} s")
    lines.append(f"open it with: rerun {os.fspath(result['rrd'])}")
    return "\n".join(lines)
