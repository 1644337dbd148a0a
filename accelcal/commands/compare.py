"""`accelcal compare A.parquet B.parquet`: two drives band by band (a real drive against its simulated twin)."""
from __future__ import annotations

from pathlib import Path

HELP = "compare two drives band by band: RMS of the raw output and of raw minus reference, ratio B / A"
DESCRIPTION = (
    "Per axis (x, y, z) and band (0-0.5, 0.5-2, 2-5, 5-10, 10-20, 20-35, 35 Hz-Nyquist) the RMS of each "
    "drive's raw output (a_raw_*) and of its residual (a_raw_* minus its reference: f_ref_* for a real drive, "
    "else f_band_*, the simulated drive's band-limited truth, else f_true_*), side by side with their ratio "
    "B / A (A the first file: `accelcal compare real.parquet twin.parquet`). Band RMS is the square root of a "
    "Welch PSD (Hann, --segment s segments, 50 % overlap, the mean removed once and reported on its own row) "
    "integrated over the band (Parseval). Each drive uses its own rate and Nyquist; a band not below a drive's "
    "Nyquist is '-'. A drive whose sample interval varies by more than 1 % is first linearly interpolated onto "
    "a uniform grid (said in the output). --plot FILE.png draws both drives' PSDs per axis with the bands and "
    "their ratios; --rerun FILE.rrd writes both drives' raw and residual series and the PSDs for Rerun.")


def add_arguments(p):
    p.add_argument("a", metavar="A.parquet", help="first drive (e.g. the real one); ratios are B / A")
    p.add_argument("b", metavar="B.parquet", help="second drive (e.g. its simulated twin)")
    p.add_argument("--segment", type=float, default=None, metavar="S",
                   help="Welch segment length in seconds, at least 4 (default 8: 0.125 Hz bins, four in the 0-0.5 Hz band); "
                        "each drive must last at least two segments")
    p.add_argument("--window", default=None, metavar="START:END",
                   help="compare only the rows with START <= t - t0 < END seconds of each drive (t0 its first row; "
                        "either side may be empty: 30: is from 30 s to the end), e.g. the half of a real minute a "
                        "vibration profile was not fitted on")
    p.add_argument("--plot", default=None, metavar="FILE.png", help="write the PSD overlay to a PNG")
    p.add_argument("--rerun", default=None, metavar="FILE.rrd", help="write a Rerun recording of both drives")


def _label(path: str, other: str) -> str:
    """A drive's short name for legends: its file name, or the path where both names are equal."""
    name = Path(path).name
    return str(path) if name == Path(other).name else name


def run(args):
    # numpy, scipy and the drive reader stay out of `accelcal --help`: cli.py imports every command module
    from accelcal.core.drive import Drive
    from accelcal.core.outputs import Output, check_outputs
    from accelcal.real import bands

    check_outputs([Output("--plot", args.plot, (".png",)), Output("--rerun", args.rerun, (".rrd",))],
                  inputs=[args.a, args.b], force=args.force)
    segment = bands.SEGMENT_S if args.segment is None else args.segment
    window = parse_window(args.window)
    drives = [cut(Drive.load(args.a), window), Drive.load(args.b)]
    drives[1] = cut(drives[1], window)
    c = bands.Comparison(*(bands.drive_bands(d.columns, str(d.path), segment_s=segment) for d in drives),
                         segment_s=segment)
    out = c.to_dict()
    for key, d, drive in (("a", c.a, drives[0]), ("b", c.b, drives[1])):
        out[key]["reference_band_hz"] = _reference_band(drive.meta, d.reference)
        out[key]["label"] = _label(d.name, (c.b if key == "a" else c.a).name)
    if args.plot:
        from accelcal.real.bands_plot import plot_comparison

        plot_comparison(c, args.plot, label_a=f"A {out['a']['label']}", label_b=f"B {out['b']['label']}")
        out["plot"] = str(args.plot)
    if args.rerun:
        from accelcal.viewer.compare_log import save_compare_recording

        out["rerun"] = save_compare_recording(args.rerun, _viewer_drives(c, out), bands=out["bands"],
                                              ratios=_ratios(out), table=render(out, plain=True))
    return out


def parse_window(text: str | None) -> tuple[float, float] | None:
    """``"30:60"`` -> (30.0, 60.0); an empty side is 0 or infinity; BadInput naming --window otherwise."""
    import math

    from accelcal.core.errors import BadInput

    if text is None:
        return None
    lo, sep, hi = text.partition(":")
    try:
        if not sep:
            raise ValueError
        start = float(lo) if lo.strip() else 0.0
        end = float(hi) if hi.strip() else math.inf
    except ValueError:
        raise BadInput(f"{text!r} is not START:END in seconds (e.g. 30:60, or 30: to the end)",
                       field="--window") from None
    if not (math.isfinite(start) and start >= 0 and end > start):
        raise BadInput(f"{text!r} needs 0 <= START < END", field="--window")
    return start, end


def cut(drive, window: tuple[float, float] | None):
    """The drive's rows inside ``window`` (seconds from its first row); the drive itself without one."""
    if window is None:
        return drive
    import numpy as np

    rel = np.asarray(drive.t, dtype=np.float64) - float(drive.t[0])
    i, j = np.searchsorted(rel, window[0], side="left"), np.searchsorted(rel, window[1], side="left")
    return drive.slice(int(i), int(j))


def _reference_band(meta: dict, ref: str | None):
    """The band a recorded reference is good for (meta "references" -> {ref: {"band_hz": [lo, hi]}}), if said."""
    refs = meta.get("references") if isinstance(meta, dict) else None
    entry = refs.get(ref) if isinstance(refs, dict) and ref else None
    band = entry.get("band_hz") if isinstance(entry, dict) else None
    return list(band) if isinstance(band, (list, tuple)) and len(band) == 2 else None


def _viewer_drives(c, out) -> list[dict]:
    """What the viewer is handed: plain arrays and names (accelcal.real must not import the viewer, nor the
    viewer accelcal.real)."""
    rows = []
    for key, d in (("A", c.a), ("B", c.b)):
        rows.append({"key": key, "label": out[key.lower()]["label"], "reference": d.reference, "t": d.t,
                     "raw": d.series_raw, "residual": d.series_residual, "freq": d.freq, "psd_raw": d.psd_raw,
                     "psd_residual": d.psd_residual})
    return rows


def _ratios(out) -> dict:
    return {kind: {ax: [out[kind][ax][lab]["ratio"] for lab in out["bands"]] for ax in "xyz"}
            for kind in ("raw", "residual")}


def _g(v, width=9) -> str:
    """Three significant digits, trailing zeros kept (0.150, not 0.15), no exponent down to 1e-4."""
    if v is None:
        return f"{'-':>{width}s}"
    return f"{v:>{width}.0f}" if abs(v) >= 100 else f"{v:>#{width}.3g}"


def _drive_line(key: str, d: dict) -> str:
    from accelcal.real.bands import REFERENCES

    what = dict(REFERENCES).get(d["reference"][:-2]) if d["reference"] else None
    ref = (f"reference {d['reference']} ({what}" + (f"; good for {d['reference_band_hz'][0]:g}-"
                                                    f"{d['reference_band_hz'][1]:g} Hz" if d["reference_band_hz"]
                                                    else "") + ")") if d["reference"] else \
        "no reference (no f_ref_*, f_band_* or f_true_*): residual '-'"
    rs = d["resampled"]
    rate = (f"resampled to {rs['hz']:.5g} Hz by linear interpolation (interval varied by {100 * rs['jitter']:.3g} %, "
            f"{rs['rows_in']} -> {rs['rows_out']} rows)" if rs else f"{d['fs_hz']:.5g} Hz as recorded")
    return f"{key} = {d['name']}: {d['duration_s']:.1f} s, {rate}, Nyquist {d['nyquist_hz']:.4g} Hz; {ref}"


def render(r, plain: bool = False) -> str:
    m = r["method"]
    lines = [_drive_line("A", r["a"]), _drive_line("B", r["b"]),
             f"RMS in m/s^2 per band: sqrt of a Welch PSD ({m['window'].capitalize()}, {m['segment_s']:g} s segments, "
             f"{100 * m['overlap']:g} % overlap) integrated over the band, about the mean (row 'mean'); "
             "residual = a_raw - reference; ratio = B / A; '-': band not below that drive's Nyquist ('nyq')",
             "",
             f"{'axis':<4s} {'band Hz':<8s} {'raw A':>9s} {'raw B':>9s} {'B / A':>9s}   "
             f"{'resid A':>9s} {'resid B':>9s} {'B / A':>9s}"]
    for ax in "xyz":
        mean = r["mean"][ax]
        lines.append(f"{ax:<4s} {'mean':<8s} {mean['raw_a']:>+9.3f} {mean['raw_b']:>+9.3f} {'':>9s}   "
                     + (f"{mean['residual_a']:>+9.3f}" if mean["residual_a"] is not None else _g(None))
                     + " " + (f"{mean['residual_b']:>+9.3f}" if mean["residual_b"] is not None else _g(None)))
        for lab in r["bands"]:
            raw, res = r["raw"][ax][lab], r["residual"][ax][lab]
            lines.append(f"{ax:<4s} {lab:<8s} {_g(raw['rms_a'])} {_g(raw['rms_b'])} {_g(raw['ratio'])}   "
                         f"{_g(res['rms_a'])} {_g(res['rms_b'])} {_g(res['ratio'])}")
    if not plain:
        for key, what in (("plot", "PSD overlay"), ("rerun", "Rerun recording")):
            if r.get(key):
                path = r[key]["path"] if isinstance(r[key], dict) else r[key]
                lines.append(f"wrote {what}: {path}")
    return "\n".join(lines)
