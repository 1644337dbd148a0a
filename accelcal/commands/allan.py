"""`accelcal allan`: Allan deviation of a simulated unit at rest (against its whole configured noise
model) or of your own static recording, with confidence intervals and the N, B, K read-off"""
from __future__ import annotations

from accelcal.commands.sensors import parse_overrides
from accelcal.core.errors import BadInput
from accelcal.core.units import G0

HELP = "Allan deviation of a simulated unit at rest (against theory) or of your static recording"
DESCRIPTION = (
    "Without FILE: simulate unit --unit-seed of --sensor lying flat at rest (engine off, reference "
    "temperature) for --hours -- the same unit `accelcal drive` builds from that unit seed -- and compare "
    "its overlapping Allan deviation per axis and tau with the theoretical curve of every configured noise "
    "term (white through the low-pass, Gauss-Markov, 1/f, random walk, quantization). With FILE: the same "
    "analysis of your static recording (a drive file, or CSV/Parquet with --map as in `accelcal import`), "
    "without a theory. Both report a chi-square confidence interval per tau and read off white noise N "
    "(slope -1/2, at tau = 1 s), bias instability B (flat floor / 0.664) and random walk K (slope +1/2, at "
    "tau = 3 s) with their intervals. N is two-sided (IEEE 952): a datasheet's one-sided density is "
    "sqrt(2) N. The table and the plot are in ug; --json in SI. A simulated part with a gyroscope also "
    "reports the gyro's N, B, K the same way (JSON 'gyro', rad/s; the table in mdps/rtHz, deg/h, mdps/rts), "
    "over its own record, long enough to resolve its rate random walk K (--gyro-hours; 20.6 h for consumer).")

_SIM_ONLY = ("sensor", "hours", "gyro_hours", "seed", "unit_seed", "power_up", "input_hz", "save")


def add_arguments(p):
    p.add_argument("file", nargs="?", default=None,
                   help="a static recording to analyse (drive file, .csv or .parquet); omit to simulate")
    p.add_argument("--map", default=None, metavar="COL=SRC,...",
                   help="with FILE: drive column = file column (t, a_raw_x, a_raw_y, a_raw_z; w_raw_x/y/z for "
                        "the gyro), as `accelcal import`")
    p.add_argument("--sensor", default=None, help="preset name or .toml path to simulate (default: automotive)")
    p.add_argument("--hours", type=float, default=None, help="length of the simulated record (default 2)")
    p.add_argument("--gyro-hours", type=float, default=None,
                   help="length of the gyro's simulated record (default: long enough to resolve its rate random "
                        "walk K to 5 %% per Allan point, 1/sqrt(2(M-1)) with M clusters where K dominates -- 20.6 h "
                        "for consumer -- at least --hours, at most 24 h; with --save: --hours, one time base)")
    p.add_argument("--seed", type=int, default=None, help="noise seed (default 0)")
    p.add_argument("--unit-seed", type=int, default=None,
                   help="sensor unit, as `accelcal drive --unit-seed` (default 0 whatever --seed is: the unit "
                        "every drive is of by default). It is unit_seed= of the Python API "
                        "accelcal.sim.sensor.allan.static_seeds / static_series, where it defaults to seed instead")
    p.add_argument("--power-up", type=int, default=None,
                   help="power cycle of the unit (turn-on bias; default: derived from scenario 'static' and --seed)")
    p.add_argument("--input-hz", type=float, default=None,
                   help="input (physics) rate of the simulated truth in Hz (default: the sensor's ODR)")
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                   help="override a spec key, e.g. --set noise.density_ug=300; repeatable")
    p.add_argument("--save", metavar="FILE.parquet", help="also write the simulated static series as a drive file")
    p.add_argument("--plot", metavar="FILE.png", help="draw the Allan curves, intervals, theory and N/B/K lines")


def run(args):
    # scipy and the sensor model (allan) and tqdm (progress) stay out of `accelcal --help`
    from accelcal.core.progress import log
    from accelcal.sim.sensor import allan

    from accelcal.core.outputs import Output, check_outputs

    check_outputs([Output("--save", args.save, (".parquet",)), Output("--plot", args.plot, (".png",))],
                  inputs=[args.file], force=args.force)
    if args.file is not None:
        given = [f"--{k.replace('_', '-')}" for k in _SIM_ONLY if getattr(args, k) is not None] + \
                (["--set"] if args.set else [])
        if given:
            raise BadInput(f"{', '.join(given)} simulate a unit; a FILE is analysed as recorded", field=given[0])
        if not args.json:
            log(f"allan: analysing {args.file}")
        a_raw, fs, info = allan.load_recording(args.file, args.map)
        result, analyses = allan.analyze(a_raw, fs)
        if info["has_gyro"]:
            w_raw, _, _ = allan.load_recording(args.file, args.map, prefix="w_raw")
            gyro, _ = allan.analyze(w_raw, fs)
            result["gyro"] = {"axes": gyro["axes"], "units": dict(allan.GYRO_UNITS)}
        result.update(info)
        title = info["source"]
    else:
        if args.map is not None:
            raise BadInput("applies to a FILE only", field="--map")
        sensor = args.sensor or "automotive"
        hours = 2.0 if args.hours is None else args.hours
        seed = 0 if args.seed is None else args.seed
        # the CLI's unit is unit 0 unless --unit-seed says otherwise (as `accelcal drive`); the API's
        # static_seeds defaults it to the seed
        rec = allan.static_seeds(seed, 0 if args.unit_seed is None else args.unit_seed, args.power_up)
        overrides = parse_overrides(args.set)
        _check_record(sensor, hours, overrides, args.input_hz, args.gyro_hours, bool(args.save))
        # the banner once every flag has passed (a refused flag is one line), and never with --json
        if not args.json:
            log(f"allan: simulating {sensor} unit {rec['unit_seed']} at rest for {hours:g} h (seed {seed})")
        unit, out, fs_in, f_true = allan.static_series(sensor, hours, seed, rec["unit_seed"],
                                                       overrides, args.input_hz, rec["power_up"])
        result, analyses = allan.analyze(out.a_raw, out.fs_out, unit)
        w_raw = None
        if unit.gyro is not None:
            plan = allan.gyro_record(unit, hours)
            if args.gyro_hours is not None:
                g_hours = args.gyro_hours
            else:
                g_hours = hours if args.save else plan["hours"]
            if g_hours == hours:
                w_raw = allan.static_gyro(unit, f_true, fs_in, rec)
            else:
                log(f"allan: gyro record {g_hours:.3g} h (K read at tau {plan['tau_k_s']:.0f} s, "
                    f"{plan['clusters']} clusters)")
                w_raw = allan.static_gyro_series(unit, g_hours, fs_in, rec)
            gyro, _ = allan.analyze(w_raw, out.fs_out, allan.gyro_noise_unit(unit))
            result["gyro"] = {"axes": gyro["axes"], "units": dict(allan.GYRO_UNITS),
                              "curve_max_ratio_error": gyro["curve_max_ratio_error"],
                              "unit": unit.gyro.to_dict()["realized"], "hours": g_hours,
                              "n_samples": int(len(w_raw)), "record": {k: v for k, v in plan.items() if k != "hours"}}
            if plan["hours_needed"] is not None:   # of the record analysed (--save, --gyro-hours), not the plan's
                result["gyro"]["record"]["k_resolved"] = bool(g_hours >= plan["hours_needed"])
            if g_hours != hours:
                w_raw = None  # not the accelerometer's time base (with --save the gyro keeps --hours)
        result.update({"sensor": unit.spec.name, "hours": hours, "seed": seed, "unit_seed": rec["unit_seed"],
                       "power_up": rec["power_up"], "seeds": rec, "fs_hz": out.fs_out,
                       "n_samples": int(len(out.idx)), "unit": unit.to_dict()["realized"]})
        title = unit.spec.name
        if args.save:
            allan.save_static_drive(args.save, unit, out, fs_in, f_true, seed_record=rec, w_raw=w_raw)
            result["saved"] = args.save
    result["convention"] = "N two-sided (IEEE 952); datasheet one-sided density = sqrt(2) N"
    if args.plot:
        allan.plot(analyses, args.plot, title=title, confidence=result["confidence"])
        result["plot"] = args.plot
    return result


def _check_record(sensor: str, hours, overrides: dict, input_hz, gyro_hours, save: bool) -> None:
    """The simulated record's flags, with static_series' own messages, before the banner and the
    simulation (static_series checks them again for the Python API)."""
    import math

    from accelcal.sim.sensor.chain import decimation
    from accelcal.sim.sensor.spec_file import load_spec

    if not (isinstance(hours, (int, float)) and math.isfinite(hours) and hours > 0):
        raise BadInput(f"must be a positive number of hours, got {hours!r}", field="--hours")
    spec = load_spec(sensor, {**overrides, "vibration.enabled": False})
    fs = spec.output.odr_hz if input_hz is None else input_hz
    m = decimation(spec, fs)   # an ODR above the input rate, or a bad --input-hz: BadInput
    n = int(round(hours * 3600 * fs))
    if n < 64 * m:
        raise BadInput(f"{hours:g} h at {fs:g} Hz gives fewer than 64 output samples", field="--hours")
    if n > 200_000_000:
        raise BadInput(f"{hours:g} h at {fs:g} Hz is {n} samples; at most 2e8", field="--hours")
    if gyro_hours is None:
        return
    if not spec.to_dict().get("gyro", {}).get("enabled", False):
        raise BadInput("the unit has no gyro (gyro.enabled = false)", field="--gyro-hours")
    if not (math.isfinite(gyro_hours) and gyro_hours > 0):
        raise BadInput(f"must be a positive number of hours, got {gyro_hours!r}", field="--gyro-hours")
    if save and gyro_hours != hours:
        raise BadInput(f"{gyro_hours:g} h differs from --hours {hours:g}: the saved drive has one time base",
                       field="--gyro-hours")


def _ug(v, width: int = 10) -> str:
    return f"{v * 1e6 / G0:{width}.3f}" if v is not None else f"{'-':>{width}}"


#: the gyro table's units: N mdps/rtHz, B deg/h, K mdps/rts (from rad/s)
_GYRO_SCALE = {"N": 180e3 / 3.141592653589793, "B": 180 * 3600 / 3.141592653589793, "K": 180e3 / 3.141592653589793}


def _fmt(v, k: str, gyro: bool, width: int = 10) -> str:
    if not gyro:
        return _ug(v, width)
    return f"{v * _GYRO_SCALE[k]:{width}.3f}" if v is not None else f"{'-':>{width}}"


def _nbk_rows(axes: dict, sim: bool, gyro: bool, result: dict) -> list[str]:
    conf = f"{100 * result['confidence']:g} %"
    lines = []
    for ax, d in axes.items():
        for k in "NBK":
            e = d[k]
            lo, hi = e["ci"]
            cols = [f"{ax:<5} {k:<5}"]
            if sim:
                cols.append(_fmt(e["configured"], k, gyro))
            cols.append(_fmt(e["estimated"], k, gyro))
            cols.append(f"[{_fmt(lo, k, gyro, 9).strip()}, {_fmt(hi, k, gyro, 9).strip()}]".ljust(22))
            if sim:
                cols.append(f"{e['ratio']:7.3f}" if e["ratio"] is not None else f"{'-':>7}")
            lines.append("  ".join(cols))
        f = d["fit"]
        lines.append(f"      fit: tau {f['tau_range'][0]:.2g}..{f['tau_range'][1]:.3g} s, "
                     f"rms log residual {100 * f['rms_log_residual']:.1f} %, R^2(log) {f['r2_log']:.4f}")
        if sim and d.get("curve_max_ratio_error") is not None:
            lines.append(f"      curve vs theory: max |est/theory - 1| = {d['curve_max_ratio_error']:.3f} over taus "
                         f">= {result['min_clusters']} clusters, theory inside the {conf} interval at "
                         f"{100 * d['curve_within_ci']:.0f} % of them")
    return lines


def render(result) -> str:
    sim = "sensor" in result
    if sim:
        head = (f"{result['sensor']} unit {result['unit_seed']} (power-up {result['power_up']}): "
                f"{result['hours']:g} h at rest, {result['n_samples']} samples at {result['fs_hz']:g} Hz "
                f"(seed {result['seed']})")
    else:
        head = (f"{result['source']}: {result['duration_s']:.1f} s, {result['n_samples']} samples at "
                f"{result['fs_hz']:.4g} Hz")
    conf = f"{100 * result['confidence']:g} %"
    lines = [head, f"N ug/rtHz two-sided, B ug, K ug/rts; intervals {conf}",
             "axis  term  " + ("configured " if sim else "") + " estimated   interval               "
             + ("ratio" if sim else "")]
    lines += _nbk_rows(result["axes"], sim, False, result)
    if sim and result.get("curve_max_ratio_error") is not None:
        lines.append(f"curve_max_ratio_error {result['curve_max_ratio_error']:.3f}")
    if "gyro" in result:
        g = result["gyro"]
        rec = f" over {g['hours']:.3g} h ({g['n_samples']} samples)" if "hours" in g else ""
        lines.append(f"gyro{rec}: N mdps/rtHz two-sided, B deg/h, K mdps/rts")
        if g.get("record", {}).get("k_resolved") is False:
            rel = 100 / (2 * (g["record"]["clusters"] - 1)) ** 0.5   # IEEE 952 C.1, at tau_k
            lines.append(f"      K dominates from tau {g['record']['tau_k_s']:.0f} s: resolving it to {rel:.0f} % "
                         f"needs {g['record']['hours_needed']:.1f} h (--gyro-hours)")
        lines += _nbk_rows(result["gyro"]["axes"], sim, True, result)
        if result["gyro"].get("curve_max_ratio_error") is not None:
            lines.append(f"gyro curve_max_ratio_error {result['gyro']['curve_max_ratio_error']:.3f}")
    for key in ("saved", "plot"):
        if key in result:
            lines.append(f"{key}: {result[key]}")
    return "\n".join(lines)
