"""`accelcal` console script: a thin layer over the Python API.

Every subcommand lives in ``accelcal/commands/<name>.py`` and exposes

* ``HELP`` -- one-line summary shown by ``accelcal --help``;
* ``add_arguments(parser)`` -- its flags;
* ``run(args) -> dict`` -- does the work through the Python API, returns the result;
* ``render(result) -> str`` (optional) -- the human-readable form.

Conventions (README, "A tour of the CLI"): ``--json`` prints exactly one JSON object on stdout,
logs and progress go to stderr; exit 0 success, 2 bad input (one-line message,
no traceback), 1 internal error, 130 interrupted. Every subcommand takes ``--force``: without it no
existing file is replaced (accelcal/core/outputs.py), and a command that does not finish leaves none
of its outputs.
"""
from __future__ import annotations

import os

# Calibration networks are small (tens to hundreds of weights): torch's intra-op threads only
# fight each other and any other process for the cores (measured on 2 cores: an LM iteration
# took 18x longer with 2 threads than with 1 under load). Set before torch is imported;
# OMP_NUM_THREADS in the environment still wins.
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import importlib
import json
import math
import sys
import traceback

from accelcal import __version__
from accelcal.core import outputs, progress
from accelcal.core.errors import BadInput

COMMANDS = ("demo", "drive", "calibrate", "apply", "paper", "allan", "stress", "view",
            "scenarios", "sensors", "sweeps", "ladder", "drives", "import", "export")


class _Parser(argparse.ArgumentParser):
    #: set by main(): whether ``--json`` is among the arguments, so a usage error still prints
    #: its one JSON object on stdout
    json_errors = False

    def error(self, message):  # one line, exit 2 (argparse's own convention too)
        line = f"{self.prog}: error: {message} (see `{self.prog} --help`)"
        if _Parser.json_errors:
            _print_json_error(2, line, field=None, source=None)
        self.exit(2, line + "\n")


def _print_json_error(code: int, message: str, *, field, source) -> None:
    """The ``--json`` form of a failure: ``{"error": {"code", "message", "field", "source"}}``."""
    sys.stdout.write(_to_json({"error": {"code": code, "message": message, "field": field,
                                         "source": source}}) + "\n")
    sys.stdout.flush()


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="accelcal",
        description="Simulate drives, corrupt them with a MEMS accelerometer model, and calibrate it "
                    "with a neural network trained by Levenberg-Marquardt.",
        epilog="Run `accelcal COMMAND --help` for a command's options. `--json` prints one JSON object "
               "on stdout. Exit codes: 0 ok, 2 bad input, 1 internal error.",
    )
    parser.add_argument("--version", action="version", version=f"accelcal {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMANDS:
        mod = importlib.import_module(f".commands.{name.replace('-', '_')}", __package__)
        p = sub.add_parser(name, help=mod.HELP, description=getattr(mod, "DESCRIPTION", mod.HELP))
        mod.add_arguments(p)
        p.add_argument("--json", action="store_true", help="print exactly one JSON object on stdout")
        flags = {o for a in p._actions for o in a.option_strings}
        if "--quiet" not in flags:   # stress has its own, with per-cell progress lines
            p.add_argument("--quiet", action="store_true", help="no progress bars or progress lines on stderr")
        if "--force" not in flags:   # the one output rule (accelcal/core/outputs.py): view and ladder say more
            p.add_argument("--force", action="store_true",
                           help="replace an existing output file (without it an existing file is never replaced)")
        if "--progress" not in flags:
            p.add_argument("--progress", choices=progress.MODES, default="auto",
                           help="progress bars: on a terminal (auto, default), always (bar) or never (off)")
        p.set_defaults(_module=mod, _parser=p)
    return parser


def _finite(obj):
    """``obj`` with every non-finite float (NaN, inf: JSON has none) as None, recursively."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if hasattr(obj, "item") and getattr(obj, "ndim", 1) == 0:     # a numpy scalar
        return _finite(obj.item())
    if hasattr(obj, "tolist"):
        return _finite(obj.tolist())
    return obj


def _to_json(obj) -> str:
    return json.dumps(_finite(obj), allow_nan=False, default=str)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    _Parser.json_errors = "--json" in argv
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if args.command is None:
        parser.print_help(sys.stderr)
        message = "accelcal: no command given (see `accelcal --help`)"
        print(message, file=sys.stderr)
        if _Parser.json_errors:
            _print_json_error(2, message, field="COMMAND", source=None)
        return 2
    if extra:  # name the subcommand, whose --help lists what it takes
        args._parser.error(f"unrecognized arguments: {' '.join(extra)}")
    mod = args._module

    def fail(code: int, message: str, *, field=None, source=None) -> int:
        print(message, file=sys.stderr)
        if args.json:
            _print_json_error(code, message, field=field, source=source)
        return code

    wanted = "off" if getattr(args, "quiet", False) else getattr(args, "progress", "auto")
    before = os.environ.get(progress.ENV)
    os.environ[progress.ENV] = wanted if wanted in progress.MODES else "auto"
    try:
        # a command's outputs are all or nothing: one that does not finish (Ctrl-C, an error) takes
        # back every file it wrote or replaced (accelcal/core/outputs.py)
        with outputs.all_or_nothing():
            result = mod.run(args)
    except BadInput as exc:
        return fail(2, f"accelcal {args.command}: error: {exc}", field=exc.field, source=exc.source)
    except KeyboardInterrupt:
        return fail(130, f"accelcal {args.command}: interrupted")
    except Exception as exc:  # internal error: short message, traceback on request
        if os.environ.get("ACCELCAL_DEBUG"):
            traceback.print_exc()
        return fail(1, f"accelcal {args.command}: internal error: {type(exc).__name__}: {exc} "
                       "(set ACCELCAL_DEBUG=1 for a traceback)")
    finally:
        if before is None:
            os.environ.pop(progress.ENV, None)
        else:
            os.environ[progress.ENV] = before
    if result is None:
        result = {}
    try:
        if args.json:
            sys.stdout.write(_to_json(result) + "\n")
        else:
            render = getattr(mod, "render", None)
            text = render(result) if render else json.dumps(_finite(result), indent=2, default=str)
            if text:
                print(text)
        sys.stdout.flush()
    except BrokenPipeError:  # `accelcal ... | head`: the reader left; not an error of ours
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except Exception as exc:  # the work is done and written; only printing its result failed
        if os.environ.get("ACCELCAL_DEBUG"):
            traceback.print_exc()
        print(f"accelcal {args.command}: internal error while printing the result: {type(exc).__name__}: {exc} "
              "(set ACCELCAL_DEBUG=1 for a traceback)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
