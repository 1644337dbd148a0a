"""Fit a mount vibration profile (:mod:`accelcal.sim.sensor.vibration`) to a real drive.

The vibration is the part of the raw output above the motion: ``r = a_raw - f_ref`` on each axis
(``f_ref``, the fused pose's specific force, is the motion in its band, a few Hz at most; above it
``r`` is the raw output itself), its mean removed. From ``r`` over a time window (the fit half):

1. wheel orders: the rolling circumference ``C`` that maximizes the least-squares power of a sine in
   the distance driven, ``sin(2 pi s / C)``, summed over the axes (searched over 1.6-2.8 m); each order
   ``k`` kept on an axis where the distance-domain periodogram of ``r`` at ``k / C`` stands
   :data:`ORDER_SNR` times above its neighbourhood's median (order tracking: a component tied to the
   wheel's angle is a line in the distance domain however the speed changes; Brandt, *Noise and
   Vibration Analysis*, 2011, ch. 12). Its least-squares sine is subtracted from ``r``.
2. the PSD per axis: Welch (Hann, :data:`NPERSEG` samples, half overlap; Welch 1967) of what is left,
   its power in each band of ``edges`` (the bins' sum times the bin width), divided by the band's width:
   a piecewise-constant PSD whose band integral is the measured band power (Parseval).
3. the speed law ``(v / v_ref)^p``: ``v_ref`` the window's mean speed, the levels divided by the
   window's mean of ``(v / v_ref)^p`` so that they are the levels at ``v_ref``. ``p`` is given
   (default 1, ISO 8608's road, module docstring of :mod:`accelcal.sim.sensor.vibration`);
   :func:`speed_exponent` fits it (log band power of 2 s windows on log speed) for the report.

The recording's own chain (its anti-alias filter) is taken as flat to its Nyquist rate: a phone's
output that keeps rising up to Nyquist says its filter passes (or folds in) that content, and the
profile represents folded content as in-band content.

``python -m accelcal.real.vibration_fit DRIVE.parquet --t-max 30 --out PROFILE.toml`` writes the
table (:func:`to_toml`); ``--json`` prints it.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
from scipy import signal

from accelcal.core.atomic import atomic_path
from accelcal.core.drive import Drive
from accelcal.core.errors import BadInput

AXES = ("x", "y", "z")
#: the comparison bands of ``accelcal compare`` above the motion (the last edge: the recording's Nyquist)
CHECK_EDGES = (0.5, 2.0, 5.0, 10.0, 20.0, 35.0)
#: the profile's bands: the comparison bands split so the profile keeps the spectrum's shape
PROFILE_EDGES = (0.5, 1.0, 2.0, 3.0, 5.0, 7.0, 10.0, 13.0, 16.0, 20.0, 25.0, 30.0, 35.0, 40.0, 45.0)
NPERSEG = 512
ORDER_SNR = 4.0
ORDERS = (1.0, 2.0)


def _series(drive, t_lo: float, t_hi: float):
    """(fs, t, r (3, n), v (n,), s (n,)) of the drive's rows within the window, read as uniform samples
    at the drive's mean rate: an accelerometer's own rows jitter by microseconds (comma2k19: 14 us on
    9.6 ms), and interpolating onto a grid would low-pass the band near Nyquist (linear interpolation's
    gain falls to 0.4 at 0.9 Nyquist at half a sample's offset)."""
    c = drive.columns
    where = "vibration fit"
    for k in ("t", "v", *(f"a_raw_{a}" for a in AXES)):
        if k not in c:
            raise BadInput(f"the drive has no column {k!r}", source=where, field=k)
    t = np.asarray(c["t"], dtype=float)
    fs = (len(t) - 1) / float(t[-1] - t[0])
    sel = (t >= t_lo) & (t < t_hi)
    if sel.sum() < 4 * NPERSEG:
        raise BadInput(f"the window [{t_lo:g}, {t_hi:g}) s holds {int(sel.sum())} samples; at least {4 * NPERSEG}",
                       source=where, field="--t-max")
    r = []
    for a in AXES:
        x = np.asarray(c[f"a_raw_{a}"], dtype=float)
        if f"f_ref_{a}" in c:
            x = x - np.asarray(c[f"f_ref_{a}"], dtype=float)
        r.append(x[sel] - x[sel].mean())
    vw = [k for k in ("v_wheel_rl", "v_wheel_rr") if k in c]
    v_all = np.mean([np.asarray(c[k], dtype=float) for k in vw], axis=0) if vw else np.asarray(c["v"], dtype=float)
    dist = np.concatenate([[0.0], np.cumsum(0.5 * np.abs(v_all[1:] + v_all[:-1]) * np.diff(t))])
    return fs, t[sel], np.array(r), np.abs(np.asarray(c["v"], dtype=float))[sel], dist[sel]


def band_rms(x: np.ndarray, fs: float, edges) -> np.ndarray:
    """RMS in each band ``[edges[b], edges[b+1])`` of each row of ``x`` (Welch, Hann, NPERSEG)."""
    f, p = signal.welch(np.atleast_2d(x), fs=fs, nperseg=NPERSEG, detrend="constant", axis=-1)
    df = f[1] - f[0]
    return np.sqrt(np.stack([p[:, (f >= lo) & (f < hi)].sum(axis=1) * df
                             for lo, hi in zip(edges[:-1], edges[1:])], axis=1))


def _order_fit(r: np.ndarray, s: np.ndarray, circ: float, k: float):
    """Least-squares sine of order ``k`` in the distance ``s`` on each row: (fitted (3, n), rms (3,))."""
    ph = 2 * math.pi * k * s / circ
    a = np.stack([np.cos(ph), np.sin(ph)], axis=1)
    coef, *_ = np.linalg.lstsq(a, r.T, rcond=None)
    return (a @ coef).T, np.sqrt((coef ** 2).sum(axis=0) / 2.0)


def _order_snr(r: np.ndarray, s: np.ndarray, k_per_m: float) -> np.ndarray:
    """Periodogram of each row in the distance domain at ``k_per_m`` over its neighbourhood's median."""
    grid = np.arange(s[0], s[-1], 0.1)
    rs = np.stack([np.interp(grid, s, x) for x in r])
    kk, q = signal.welch(rs, fs=10.0, nperseg=min(2048, len(grid) // 2), axis=-1)
    near = (kk > k_per_m - 0.1) & (kk < k_per_m + 0.1)
    at = np.abs(kk - k_per_m) < 1.5 * (kk[1] - kk[0])
    return q[:, at].max(axis=1) / np.median(q[:, near], axis=1)


def fit_orders(r: np.ndarray, s: np.ndarray, orders=ORDERS):
    """(circumference m, kept orders, RMS (no, 3), r with them subtracted): step 1 of the module docstring."""
    circs = np.arange(1.6, 2.8, 0.002)
    power = [(_order_fit(r, s, c, 1.0)[1] ** 2).sum() for c in circs]
    circ = float(circs[int(np.argmax(power))])
    kept, rms, left = [], [], r.copy()
    for k in orders:
        fit, amp = _order_fit(r, s, circ, k)
        on = _order_snr(r, s, k / circ) >= ORDER_SNR
        if on.any():
            kept.append(k)
            rms.append(np.where(on, amp, 0.0))
            left -= np.where(on[:, None], fit, 0.0)
    return circ, kept, np.array(rms).reshape(len(kept), 3), left


def speed_exponent(r: np.ndarray, v: np.ndarray, fs: float, lo: float = 2.0, window_s: float = 2.0) -> dict:
    """The power law of each axis's band power above ``lo`` in speed, fitted over 2 s windows
    (half overlap): ``log P = p log v + c`` by least squares; ``{axis: p}`` and the speeds spanned."""
    w = int(window_s * fs)
    starts = range(0, r.shape[1] - w, w // 2)
    vv = np.array([v[i:i + w].mean() for i in starts])
    out = {}
    for j, a in enumerate(AXES):
        pw = []
        for i in starts:
            f, p = signal.welch(r[j, i:i + w], fs=fs, nperseg=w // 2)
            pw.append(p[f >= lo].sum() * (f[1] - f[0]))
        out[a] = float(np.polyfit(np.log(vv), np.log(pw), 1)[0])
    return {"exponent": out, "v_span_mps": [float(vv.min()), float(vv.max())], "windows": len(vv)}


def fit_profile(drive, t_max: float = 30.0, t_min: float = 0.0, exponent: float = 1.0,
                edges=PROFILE_EDGES, orders=ORDERS) -> dict:
    """The profile table (the TOML keys of :func:`accelcal.sim.sensor.vibration.from_table`) fitted on
    ``t_min <= t < t_max`` of ``drive`` (module docstring), with a ``"fit"`` entry of diagnostics."""
    fs, tg, r, v, s = _series(drive, t_min, t_max)
    nyq = fs / 2
    e = [x for x in edges if x < nyq] + [nyq]
    circ, kept, rms, left = fit_orders(r, s, orders)
    v_ref = float(v.mean())
    gain = float(np.mean((v / v_ref) ** exponent))
    levels = band_rms(left, fs, e) ** 2 / np.diff(e)[None, :] / gain
    # an order's RMS at v_ref: the fitted RMS over the window's mean amplitude factor
    rms = rms / float(np.mean(np.sqrt((v / v_ref) ** exponent)))
    table = {"name": "fitted", "form": "bands", "band_edges_hz": [round(x, 4) for x in e],
             **{f"psd_{a}": [float(f"{x:.4g}") for x in levels[j]] for j, a in enumerate(AXES)},
             "v_ref_mps": round(v_ref, 3), "speed_exponent": float(exponent),
             "wheel_circumference_m": round(circ, 3), "wheel_orders": [float(k) for k in kept],
             "wheel_order_rms": [[float(f"{x:.4g}") for x in row] for row in rms]}
    table["fit"] = {"window_s": [float(tg[0]), float(tg[-1])], "fs_hz": fs, "v_mean_mps": v_ref,
                    "speed_law": speed_exponent(r, v, fs),
                    "band_rms_at_v_ref": {a: band_rms(left, fs, list(CHECK_EDGES) + [nyq])[j].tolist()
                                          for j, a in enumerate(AXES)}}
    return table


def to_toml(table: dict, header: str = "") -> str:
    """The profile keys of ``table`` as TOML (``header``: comment lines put first)."""
    def val(v):
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return repr(float(v)) if isinstance(v, float) else str(v)
    lines = [f"# {h}" if h else "#" for h in header.splitlines()] if header else []
    lines += [f"{k} = {val(v)}" for k, v in table.items() if k != "fit"]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m accelcal.real.vibration_fit", description=__doc__.split("\n")[0])
    ap.add_argument("drive")
    ap.add_argument("--t-max", type=float, default=30.0, help="fit on t < T (s); default 30")
    ap.add_argument("--exponent", type=float, default=1.0, help="speed exponent p of the PSD (default 1, ISO 8608)")
    ap.add_argument("--out", help="write the profile TOML here")
    ap.add_argument("--force", action="store_true")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    try:
        table = fit_profile(Drive.load(args.drive), t_max=args.t_max, exponent=args.exponent)
        if args.out:
            out = Path(args.out)
            if out.exists() and not args.force:
                raise BadInput("exists; give --force to replace it", source=str(out), field="--out")
            with atomic_path(out) as tmp:
                Path(tmp).write_text(to_toml(table), encoding="utf-8")
    except BadInput as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(table, indent=1) if args.json else to_toml(table), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
