"""What a drive exercises: duration, distance, speed and acceleration ranges, histograms.

Used by ``accelcal drives`` and by tests that check a scenario does what it claims.
Accelerations are the true kinematic ones in the sensor frame (``a_kin_x``
longitudinal, ``a_kin_y`` lateral) when the drive has them (synthetic drives); a
recording without truth falls back to the raw accelerometer (``a_raw_x/y``),
flagged by ``"accel_source": "a_raw"``.

``excitation`` (:func:`excitation`) is what a calibration can learn from, per axis of
:data:`accelcal.core.vocab.AXES`: the spread (RMS about the mean, min, max, range) of the truth
(``f_band_*``, the truth through the sensor's own chain, else ``f_true_*``) and of the raw
accelerometer ``a_raw_*``, and the time spent with ``|a_kin|`` above 1, 2 and 3 m/s^2 (each
sample counts one median sample interval; ``pct`` is the share of the samples). ``encoder`` is
the encoder reference's RMS error against ``a_kin_x`` over the whole drive, its interior and its
first and last second (:func:`accelcal.sim.sensor.encoder.error_summary`). A part whose columns the
drive lacks is None (a recording without truth has no truth spread, no time above and no encoder
error).

The road and tyre models of issue 17 add three optional parts, None where the drive lacks them
(recordings, older drives): ``slip`` (:func:`slip_stats`) from a ``slip`` column, the encoder
wheel's longitudinal slip ratio ``(omega r - v) / v`` (SAE J670: positive when driving,
negative when braking); ``grade`` (:func:`grade_stats`) from a ``grade`` column, rise/run under
the car; ``roughness`` (:func:`roughness_stats`) from ``meta["surface"]["stats"]``, the ISO
8608 class and the profile RMS the road model realised.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

from accelcal.calib.plot_style import palette
from accelcal.core.atomic import atomic_path
from accelcal.core.drive import Drive
from accelcal.core.errors import BadInput
from accelcal.core.vocab import AXES
from accelcal.sim.sensor.encoder import error_summary
from accelcal.sim.vehicle.attitude import attitude_summary
from accelcal.sim.vehicle.truth import GRAVITY

SPEED_EDGES = np.arange(0.0, 41.0, 1.0)            # m/s
ACCEL_EDGES = np.arange(-10.0, 10.5, 0.5)          # m/s^2
CORNERING = 3.0                                    # m/s^2: "sustained cornering" threshold
STOPPED = 0.1                                      # m/s
ABOVE = (1.0, 2.0, 3.0)                            # m/s^2 of |a_kin|: time spent above each
#: |slip| below which the encoder wheel counts as rolling freely, and above which as slipping
#: (dimensionless; the classes issue 17 asks for). With slip s the wheel's speed omega r is
#: v (1 + s), so 1 % slip is a 1 % scale error of the encoder reference -- as large as the consumer
#: accelerometer's own scale tolerance (sim/sensor/presets/consumer.toml); the gap to 0.5 % keeps the
#: two classes apart.
SLIP_FREE, SLIP_HIGH = 0.005, 0.01
#: the scalar entries of meta["surface"]["stats"] the report carries (the rest stays in the file)
ROUGHNESS_KEYS = ("class", "gd_n0", "w", "rms_left", "rms_right", "rms", "correlation", "length_m")


def _longest_run(mask: np.ndarray, dt: float) -> float:
    best = cur = 0
    for m in mask:
        cur = cur + 1 if m else 0
        best = max(best, cur)
    return best * dt


def _rng(a: np.ndarray) -> dict:
    return {"min": float(a.min()), "max": float(a.max()), "mean": float(a.mean()),
            "p01": float(np.percentile(a, 1)), "p99": float(np.percentile(a, 99))}


def _hist(a: np.ndarray, edges: np.ndarray) -> dict:
    counts, _ = np.histogram(np.clip(a, edges[0], edges[-1] - 1e-9), bins=edges)
    return {"edges": edges.tolist(), "fraction": (counts / max(len(a), 1)).tolist()}


def _spread(a: np.ndarray) -> dict:
    lo, hi = float(a.min()), float(a.max())
    return {"rms": float(np.sqrt(np.mean((a - a.mean()) ** 2))), "min": lo, "max": hi, "range": hi - lo}


def _above(a: np.ndarray, dt: float) -> list[dict]:
    mag = np.abs(a)
    return [{"m_s2": c, "s": float(np.count_nonzero(mag > c) * dt), "pct": float(100.0 * np.mean(mag > c))}
            for c in ABOVE]


def _finite(drive: Drive, col: str) -> tuple[np.ndarray, np.ndarray]:
    """The column and its finite-sample mask (slip ratio is undefined at standstill: v = 0)."""
    x = np.asarray(drive[col], dtype=float)
    return x, np.isfinite(x)


def slip_stats(drive: Drive, dt: float) -> dict | None:
    """Encoder-wheel slip from the optional ``slip`` column (module docstring), None without it:
    ``rms`` and ``max_abs`` of the slip ratio, time (``above_1pct_s``, one ``dt`` per sample) and
    share (``above_1pct_pct`` of all samples) with ``|slip| >`` :data:`SLIP_HIGH`; ``undefined``
    counts non-finite samples (skipped). With ``a_enc`` and ``a_kin_x``, ``encoder_rmse`` is the
    RMS of ``a_enc - a_kin_x`` over samples with ``|slip| <`` :data:`SLIP_FREE` (``free``) and
    ``>`` :data:`SLIP_HIGH` (``slipping``), each None when no sample falls in its class, with
    their sample counts: how much of the encoder reference's error slip explains."""
    if "slip" not in drive:
        return None
    s, ok = _finite(drive, "slip")
    mag = np.abs(s[ok])
    out = {"rms": float(np.sqrt(np.mean(mag ** 2))) if mag.size else None,
           "max_abs": float(mag.max()) if mag.size else None,
           "above_1pct_s": float(np.count_nonzero(mag > SLIP_HIGH) * dt),
           "above_1pct_pct": float(100.0 * np.count_nonzero(mag > SLIP_HIGH) / max(len(s), 1)),
           "undefined": int(np.count_nonzero(~ok)), "free_below": SLIP_FREE, "slipping_above": SLIP_HIGH,
           "encoder_rmse": None}
    if "a_enc" in drive and "a_kin_x" in drive:
        e = np.asarray(drive["a_enc"], dtype=float) - np.asarray(drive["a_kin_x"], dtype=float)
        a = np.where(ok, np.abs(s), np.nan)
        parts = {}
        for name, mask in (("free", a < SLIP_FREE), ("slipping", a > SLIP_HIGH)):
            parts[name] = float(np.sqrt(np.mean(e[mask] ** 2))) if mask.any() else None
            parts[f"{name}_samples"] = int(np.count_nonzero(mask))
        out["encoder_rmse"] = parts
    return out


def grade_stats(drive: Drive) -> dict | None:
    """Road grade (rise/run) under the car from the optional ``grade`` column: mean, min, max
    over its finite samples; None without the column."""
    if "grade" not in drive:
        return None
    g, ok = _finite(drive, "grade")
    g = g[ok]
    if not g.size:
        return None
    return {"mean": float(g.mean()), "min": float(g.min()), "max": float(g.max())}


def roughness_stats(drive: Drive) -> dict | None:
    """The road's roughness from ``meta["surface"]["stats"]`` (the road model's own summary: ISO
    8608:2016 class, ``gd_n0`` m^3, profile RMS per wheel track m, ...): the scalar entries of
    :data:`ROUGHNESS_KEYS` present; None without them."""
    st = drive.record.surface_stats
    if st is None:
        return None
    out = {k: st[k] for k in ROUGHNESS_KEYS
           if k in st and (isinstance(st[k], str) or (isinstance(st[k], (int, float)) and not isinstance(st[k], bool)))}
    return out or None


def excitation(drive: Drive) -> dict:
    """Per-axis truth and raw spread, time above :data:`ABOVE`, encoder error; slip, grade and
    roughness where the drive has them (module docstring)."""
    dt = float(np.median(np.diff(drive.t)))
    # a real drive has no truth: its fused pose's specific force (f_ref, a reference) stands in, named as such
    truth = next((p for p in ("f_band", "f_true", "f_ref") if all(f"{p}_{a}" in drive for a in AXES)), None)
    axes = {}
    for a in AXES:
        axes[a] = {"truth": _spread(drive[f"{truth}_{a}"]) if truth else None,
                   "raw": _spread(drive[f"a_raw_{a}"]) if f"a_raw_{a}" in drive else None,
                   "above": _above(drive[f"a_kin_{a}"], dt) if f"a_kin_{a}" in drive else None}
    enc = (error_summary(drive["a_enc"], drive["a_kin_x"], drive.t)
           if "a_enc" in drive and "a_kin_x" in drive else None)
    rec = drive.record
    drawn = {} if rec.truth is None else rec.truth.meta
    if enc is not None and "encoder.radius_error" in drawn:
        # the radius the encoder assumes over the tyre's true rolling radius, less 1: its distance scale
        # error (the simulator's draw, in the record's truth part; the spread is the encoder's setting)
        enc = {**enc, "radius_error": drawn["encoder.radius_error"],
               "radius_spread": (rec.encoder or {}).get("radius_spread")}
    above = "a_kin" if any(v["above"] for v in axes.values()) else None
    return {"truth_source": truth, "above_source": above, "axes": axes, "encoder": enc,
            "slip": slip_stats(drive, dt), "grade": grade_stats(drive), "roughness": roughness_stats(drive),
            "attitude": attitude_stats(drive), "vibration": vibration_profile(drive)}


def vibration_profile(drive: Drive) -> dict | None:
    """The mount vibration a simulated drive's sensor carried (its spec's ``[vibration]``: whether on, and
    the named profile, issue 36); None for a drive without a sensor spec (a recording)."""
    spec = ((drive.meta.get("sensor") or {}).get("spec") or {}) if isinstance(drive.meta, dict) else {}
    vib = spec.get("vibration") if isinstance(spec, dict) else None
    if not isinstance(vib, dict):
        return None
    return {"enabled": bool(vib.get("enabled")), "profile": vib.get("profile") or None}


def attitude_stats(drive: Drive) -> dict | None:
    """The apparent scale of ``f_true`` on ``a_kin`` per axis and the body's pitch and roll gradients
    from the drive's pose (:func:`accelcal.sim.vehicle.attitude.attitude_summary`); None without
    those columns (a recording)."""
    cols = [*(f"f_true_{a}" for a in AXES), *(f"a_kin_{a}" for a in AXES), "qw", "qx", "qy", "qz"]
    if not all(c in drive for c in cols):
        return None
    g = drive.record.gravity
    return attitude_summary(drive.stack("f_true"), drive.stack("a_kin"),
                            np.column_stack([drive[c] for c in ("qw", "qx", "qy", "qz")]),
                            GRAVITY if g is None else g)


def drive_stats(drive: Drive) -> dict:
    """Statistics of one drive (JSON-able)."""
    t = drive.t
    dt = float(np.median(np.diff(t)))
    if "a_kin_x" in drive and "a_kin_y" in drive:
        ax, ay, src = drive["a_kin_x"], drive["a_kin_y"], "a_kin"
    else:
        ax, ay, src = drive["a_raw_x"], drive["a_raw_y"], "a_raw"
    prov = drive.record.provenance
    out = {"path": str(drive.path) if drive.path else None, "scenario": prov.scenario,
           "seed": drive.record.seeds.seed, "truth_mode": prov.truth_mode,
           "source": prov.source, "samples": drive.n, "rate_hz": drive.rate_hz,
           "duration_s": drive.duration, "accel_source": src}
    if "v" in drive:
        v = drive["v"]
        out["distance_m"] = float(np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(t)))
        out["speed"] = _rng(v)
        out["speed_hist"] = _hist(v, SPEED_EDGES)
        stopped = v < STOPPED
        out["stopped_fraction"] = float(stopped.mean())
        out["stops"] = int(np.sum(stopped[1:] & ~stopped[:-1]))
    elif "x" in drive and "y" in drive:
        out["distance_m"] = float(np.sum(np.hypot(np.diff(drive["x"]), np.diff(drive["y"]))))
    out["accel_long"] = _rng(ax)
    out["accel_lat"] = _rng(ay)
    out["accel_long_hist"] = _hist(ax, ACCEL_EDGES)
    out["accel_lat_hist"] = _hist(ay, ACCEL_EDGES)
    corner = np.abs(ay) > CORNERING
    out["cornering_fraction"] = float(corner.mean())
    out["cornering_longest_s"] = _longest_run(corner, dt)
    kinds: dict[str, int] = {}
    for e in drive.record.events:
        if isinstance(e, Mapping) and "kind" in e:
            kinds[e["kind"]] = kinds.get(e["kind"], 0) + 1
    out["events"] = kinds
    out["excitation"] = excitation(drive)
    out["recording"] = recording_stats(drive)
    return out


def recording_stats(drive: Drive) -> dict | None:
    """What a real drive (meta ``format``: ``accelcal import --format comma2k19|streams``) has beyond a
    simulated one: its format and segment, the log clock's time of row 0, the CAN latency estimated and the
    one applied, the references with their bands (meta ``references``, keyed or listed), and the GNSS fixes
    (``gnss_fix`` rows, else the rows where ``gnss_age`` drops: a new fix) with their mean rate. None for a
    drive without ``format`` in its meta."""
    meta = drive.meta or {}
    fmt = meta.get("format")
    if not isinstance(fmt, str):
        return None
    listed = meta.get("references")
    if isinstance(listed, Mapping):
        listed = [{"name": k, **dict(v)} for k, v in listed.items() if isinstance(v, Mapping)]
    refs = [{"name": r.get("name"), "columns": list(r.get("columns") or []), "band_hz": r.get("band_hz"),
             "source": r.get("source")} for r in (listed or []) if isinstance(r, Mapping)]
    if "a_enc" in drive and not any(r["name"] in ("encoder", "a_enc") for r in refs):
        refs.insert(0, {"name": "encoder", "columns": ["a_enc"], "band_hz": None, "source": "wheel speeds"})
    if all(f"f_ref_{a}" in drive for a in AXES) and not any("f_ref_x" in r["columns"] for r in refs):
        refs.append({"name": "f_ref", "columns": [f"f_ref_{a}" for a in AXES], "band_hz": None,
                     "source": "not in meta"})
    fixes = None
    if "gnss_fix" in drive:
        fixes = int(np.count_nonzero(np.asarray(drive["gnss_fix"]) > 0.5))
    elif "gnss_age" in drive:
        age = np.asarray(drive["gnss_age"], dtype=float)
        fixes = int(1 + np.count_nonzero(np.diff(age) < 0))
    gnss = meta.get("gnss") if isinstance(meta.get("gnss"), Mapping) else {}
    return {"format": fmt, "segment": meta.get("segment"), "t0_boot_s": meta.get("t0_boot_s"),
            "can_latency_s": meta.get("can_latency_s"), "can_latency_applied": meta.get("can_latency_applied"),
            "references": refs, "gnss_fixes": fixes, "gnss_receiver": gnss.get("receiver"),
            "gnss_rate_hz": None if fixes is None or not drive.duration else fixes / drive.duration}


def expand_paths(items: Iterable[str | os.PathLike]) -> list[Path]:
    """Files as given; a folder means its *.parquet files (sorted)."""
    paths: list[Path] = []
    for it in items:
        p = Path(it)
        if p.is_dir():
            found = sorted(p.glob("*.parquet"))
            if not found:
                raise BadInput("folder holds no .parquet drive files", source=str(p))
            paths += found
        else:
            paths.append(p)
    if not paths:
        raise BadInput("no drive files given", field="FILES")
    return paths


def report(paths: Sequence[str | os.PathLike], skipped: list | None = None) -> list[dict]:
    """Statistics of every drive named or found in a named folder. A file found in a folder that is
    no drive (another tool's Parquet) is skipped and appended to ``skipped`` as ``{"path", "why"}``;
    a file named explicitly must be a drive (BadInput otherwise)."""
    named = {Path(p) for p in paths if not Path(p).is_dir()}
    out = []
    for p in expand_paths(paths):
        try:
            out.append(drive_stats(Drive.load(p)))
        except BadInput as exc:
            if p in named or skipped is None:
                raise
            skipped.append({"path": str(p), "why": str(exc)})
    if not out:
        raise BadInput("no drive among the files given" + (f" ({len(skipped)} skipped: not accelcal drives)"
                                                           if skipped else ""), field="FILES")
    return out


def plot(stats: Sequence[dict], path: str | os.PathLike) -> Path:
    """Histograms of speed, longitudinal and lateral acceleration, one line per drive (PNG, atomic):
    :func:`figure` written to ``path``."""
    import matplotlib  # lazy: 0.38 s at import, only needed with --plot

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: as above

    path = Path(path)
    if path.suffix.lower() != ".png":
        raise BadInput(f"--plot {str(path)!r} must end in .png", field="--plot")
    fig = figure(stats)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)
    return path


def drive_label(s: Mapping) -> str:
    """How the plot names one drive: scenario, seed and truth of a simulated drive; the file and
    ``recording`` for an imported one (no seed to name)."""
    stem = Path(s.get("path") or "").stem
    if s.get("scenario") is None:
        return f"{stem or 'drive'} (recording{', raw accelerometer' if s.get('accel_source') == 'a_raw' else ''})"
    name = f"{s['scenario']} (seed {s.get('seed')}" + (f", {s['truth_mode']})" if s.get("truth_mode") else ")")
    return f"{name} {stem}" if stem and stem != s["scenario"] else name


def figure(stats: Sequence[dict]):
    """The histograms as a matplotlib Figure (unsaved): one colour per drive in every panel (a
    qualitative palette, never one colour for two drives), one legend below the panels with every
    drive, and a drive that lacks a panel's quantity (a recording has no speed) says so there."""
    import matplotlib  # lazy: as in plot
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6 + 0.22 * ((len(stats) + 2) // 3)), layout="constrained")
    panels = (("speed_hist", "speed [m/s]"), ("accel_long_hist", "longitudinal acceleration [m/s^2]"),
              ("accel_lat_hist", "lateral acceleration [m/s^2]"))
    colours = palette(len(stats))
    labels = [drive_label(s) for s in stats]
    for ax, (key, label) in zip(axes, panels):
        missing = []
        for s, c, name in zip(stats, colours, labels):
            h = s.get(key)
            if not h:
                missing.append(name)
                continue
            ax.stairs(np.asarray(h["fraction"]) * 100.0, np.asarray(h["edges"]), color=c, lw=1.3)
        ax.set_xlabel(label)
        ax.set_ylabel("time share [%]")
        ax.set_ylim(bottom=0.0)     # a share of time starts at 0
        ax.grid(alpha=0.3)
        if missing:     # named here, so a drive absent from a panel is not taken for a flat line
            what = "speed (no v column)" if key == "speed_hist" else "this quantity"
            ax.set_title(f"{what} not in: " + ", ".join(missing), fontsize=8, wrap=True)
    handles = [Line2D([], [], color=c, lw=2) for c in colours]
    fig.legend(handles, labels, loc="outside lower center", ncol=min(3, max(1, len(stats))), fontsize=8,
               frameon=False)
    fig.suptitle("What the drives exercise (recordings without truth: raw accelerometer x, y)")
    return fig
