"""`accelcal drives`: per-drive statistics report."""
from __future__ import annotations

import sys

HELP = "report what drives exercise: duration, distance, speed/acceleration ranges, excitation, histograms"
DESCRIPTION = (
    "For each drive file (or every .parquet in a folder): duration, distance, speed, longitudinal and "
    "lateral acceleration ranges and histograms, time spent cornering above 3 m/s^2, stops and the "
    "scenario's events (lane changes, ...); the excitation a calibration learns from, per axis: RMS about "
    "the mean and range of the truth (f_band, else f_true) and of a_raw, time with |a_kin| above 1, 2 and "
    "3 m/s^2; the encoder reference's RMS error over the whole drive, its interior and its first and last "
    "second; where the drive has them, encoder-wheel slip (RMS, max, time above 1 %, the encoder error "
    "with |slip| < 0.5 % and > 1 %), road grade (mean, min, max) and roughness (ISO 8608 class, profile "
    "RMS). --plot FILE.png draws the histograms of all drives.")
#: width of one "time above" cell, e.g. "  12.3 s  41 %", and of its header "|a_kin|>1 m/s^2"
_ABOVE_W = 15


def add_arguments(p):
    p.add_argument("files", nargs="+", metavar="FILE", help="drive .parquet files or folders of them")
    p.add_argument("--plot", default=None, metavar="FILE.png", help="write the histograms to a PNG")


def run(args):
    # numpy and the drive reader (pyarrow) stay out of `accelcal --help`: cli.py imports every command module
    from accelcal.evaluate import drive_stats

    from accelcal.core.outputs import Output, check_outputs

    check_outputs([Output("--plot", args.plot, (".png",))], inputs=list(args.files), force=args.force)
    skipped: list = []
    stats = drive_stats.report(args.files, skipped)
    for s in skipped:
        print(f"accelcal drives: skipped {s['path']}: {s['why']}", file=sys.stderr)
    out = {"drives": stats, "skipped": skipped}
    if args.plot:
        out["plot"] = str(drive_stats.plot(stats, args.plot))
    return out


def _fmt_range(r, unit):
    return f"[{r['min']:+.2f}, {r['max']:+.2f}] {unit} (p1 {r['p01']:+.2f}, p99 {r['p99']:+.2f})"


def _num(x: float, width: int, digits: int, sign: str = "") -> str:
    """``x`` in exactly ``width`` characters: fixed point while it fits, else exponent notation."""
    s = f"{x:{sign}{width}.{digits}f}"
    return s if len(s) <= width else f"{x:{sign}{width}.{max(width - 7, 0)}e}"


def _fmt_spread(sp) -> str:
    if sp is None:
        return f"{'-':>10s} {'-':^18s}"
    return f"{_num(sp['rms'], 10, 3)} [{_num(sp['min'], 7, 2, '+')}, {_num(sp['max'], 7, 2, '+')}]"


def _excitation_lines(ex) -> list[str]:
    """The per-axis table; fixed-width cells so every row lines up whatever the magnitudes."""
    truth = ex["truth_source"] or "truth"
    head = (f"  {'axis':<10s} {truth + ' rms':>10s} {'range':^18s} {'a_raw rms':>10s} {'range':^18s} "
            + " ".join(f"{'|a_kin|>' + format(c['m_s2'], 'g') + ' m/s^2':>{_ABOVE_W}s}"
                       for c in next((v["above"] for v in ex["axes"].values() if v["above"]), [])))
    lines = [head]
    for axis, v in ex["axes"].items():
        row = f"  {axis:<10s} {_fmt_spread(v['truth'])} {_fmt_spread(v['raw'])}"
        if v["above"]:
            row += " " + " ".join(f"{_num(c['s'], 7, 1)} s {c['pct']:3.0f} %".rjust(_ABOVE_W) for c in v["above"])
        lines.append(row)
    enc = ex["encoder"]
    if enc:
        def f(x):
            return "-" if x is None else f"{x:.4f}"
        lines.append(f"  encoder    RMS error vs a_kin_x {f(enc['rmse_vs_a_kin_x'])} m/s^2: interior "
                     f"{f(enc['rmse_vs_a_kin_x_interior'])}, first/last {enc['ends_s']:g} s "
                     f"{f(enc['rmse_vs_a_kin_x_ends'])}"
                     + (f"; rolling-radius error {100 * enc['radius_error']:+.2f} %" if "radius_error" in enc else ""))
    att = ex.get("attitude")
    if att and any(v is not None for v in att["apparent_scale"]):
        sc = ", ".join(f"{a} {v:.3f}" for a, v in zip("xyz", att["apparent_scale"]) if v is not None)
        pg, rg = att["pitch_gradient_deg_per_g"], att["roll_gradient_deg_per_g"]
        lines.append(f"  attitude   f_true / a_kin {sc}; pitch {'-' if pg is None else f'{pg:.2f}'} deg/g, "
                     f"roll {'-' if rg is None else f'{rg:.2f}'} deg/g (gravity through the body's attitude)")
    lines += _road_lines(ex)
    return lines


def _road_lines(ex) -> list[str]:
    """Slip, grade and roughness, one line each, only where the drive has them."""
    def f(x, spec=".4f"):
        return "-" if x is None else format(x, spec)

    lines = []
    slip = ex.get("slip")
    if slip:
        row = (f"  slip       rms {f(slip['rms'] and 100 * slip['rms'], '.2f')} %, max |slip| "
               f"{f(slip['max_abs'] and 100 * slip['max_abs'], '.2f')} %, |slip| > {100 * slip['slipping_above']:g} % "
               f"for {slip['above_1pct_s']:.1f} s ({slip['above_1pct_pct']:.0f} %)")
        er = slip.get("encoder_rmse")
        if er:
            row += (f"; encoder error rms {f(er['free'])} m/s^2 at |slip| < {100 * slip['free_below']:g} %, "
                    f"{f(er['slipping'])} above {100 * slip['slipping_above']:g} %")
        lines.append(row)
    g = ex.get("grade")
    if g:
        lines.append(f"  grade      mean {100 * g['mean']:+.2f} %, [{100 * g['min']:+.2f}, {100 * g['max']:+.2f}] %")
    v = ex.get("vibration")
    if v:
        lines.append("  vibration  " + (f"mount profile {v['profile']}" if v["enabled"] and v["profile"] else
                                       "on, the preset's flat band and orders" if v["enabled"] else "off"))
    r = ex.get("roughness")
    if r:
        rms = ", ".join(f"{k[4:] or 'both'} {1e3 * r[k]:.2f} mm" for k in ("rms_left", "rms_right", "rms")
                        if isinstance(r.get(k), (int, float)))
        lines.append(f"  roughness  ISO 8608 class {r.get('class', '-')}" + (f", profile rms {rms}" if rms else "")
                     + (f", Gd(n0) {1e6 * r['gd_n0']:.3g}e-6 m^3" if isinstance(r.get("gd_n0"), (int, float)) else ""))
    return lines


def _recording_lines(rec) -> list[str]:
    """A real drive's references with their bands, its GNSS fixes and CAN latency (one line each)."""
    def band(b):
        return "band unknown" if not b else f"band [{b[0]:g}, {b[1]:g}] Hz"

    refs = "; ".join(f"{r['name']} ({', '.join(r['columns'])}, {band(r.get('band_hz'))}"
                     + (f", {r['source']}" if r.get("source") else "") + ")" for r in rec["references"])
    lines = [f"  references   {refs or 'none'}"]
    if rec.get("gnss_fixes") is not None:
        lines.append(f"  GNSS         {rec['gnss_fixes']} fixes ({rec['gnss_rate_hz']:.1f} Hz)"
                     + (f", receiver {rec['gnss_receiver']}" if rec.get("gnss_receiver") else ""))
    lat = rec.get("can_latency_s")
    if isinstance(lat, (int, float)):
        applied = rec.get("can_latency_applied") or 0.0
        lines.append(f"  CAN latency  {1e3 * lat:.0f} ms estimated, {1e3 * applied:.0f} ms applied")
    return lines


def render(result) -> str:
    lines = []
    for s in result["drives"]:
        rec = s.get("recording")
        if rec:
            lines.append(f"{s['path']}: real drive, format {rec['format']}"
                         + (f", segment {rec['segment']}" if rec.get("segment") else "") + " (no truth)")
        else:
            lines.append(f"{s['path']}: scenario {s['scenario']!r} seed {s['seed']} truth {s['truth_mode']}")
        dist = s.get("distance_m")
        lines.append(f"  duration {s['duration_s']:.1f} s, {s['samples']} samples at {s['rate_hz']:.0f} Hz"
                     + (f", distance {dist:.0f} m" if dist is not None else ""))
        if "speed" in s:
            lines.append(f"  speed        {_fmt_range(s['speed'], 'm/s')}; stopped {100 * s['stopped_fraction']:.0f} %"
                         f" of the time, {s['stops']} stops")
        lines.append(f"  accel long   {_fmt_range(s['accel_long'], 'm/s^2')}")
        lines.append(f"  accel lat    {_fmt_range(s['accel_lat'], 'm/s^2')}; |a_lat| > 3 m/s^2 for "
                     f"{100 * s['cornering_fraction']:.0f} % (longest {s['cornering_longest_s']:.1f} s)")
        if s["events"]:
            lines.append("  events       " + ", ".join(f"{k} x{v}" for k, v in sorted(s["events"].items())))
        if rec:
            lines += _recording_lines(rec)
        if s.get("excitation"):
            lines += _excitation_lines(s["excitation"])
    if result.get("plot"):
        lines.append(f"histograms: {result['plot']}")
    return "\n".join(lines)
