"""A real drive file from a log's streams (comma2k19's or the generic form's): every stream checked
(:mod:`accelcal.core.quality`), aligned onto the accelerometer's rows (:mod:`accelcal.real.streams`),
the device frame turned into the drive file's forward-left-up, the fused pose's specific force
``f_ref`` derived as a reference (:mod:`accelcal.real.geodesy`), the wheel reference ``a_enc`` by the
simulator's encoder differentiator, the CAN latency estimated (applied only when asked).

The streams a drive needs (:data:`REQUIRED`): ``accel`` (x, y, z), ``gyro`` (x, y, z), ``speed`` (v),
``wheel_speed`` (fl, fr, rl, rr), ``gnss`` (lat, lon, speed, alt, bearing; causal) and ``pose`` (ECEF
x, y, z, vx, vy, vz and the quaternion qw, qx, qy, qz that takes ECEF vectors into the device frame,
applied as q* v q); ``steering`` (deg at the steering wheel) is optional. A log with fewer streams (a
ROS 2 bag: :mod:`accelcal.real.rosbag_io`) passes its own ``required`` (at least :data:`MINIMAL`): without
``wheel_speed`` the wheel reference ``a_enc`` and the latency estimate use ``speed``; without ``pose`` the
drive has no ``f_ref`` (no reference but the wheels'); without ``gyro`` no ``w_raw``; a ``gnss`` stream
may lack ``speed`` and ``bearing``.
"""
from __future__ import annotations

import numpy as np
from scipy.signal import butter, coherence, sosfiltfilt

from accelcal.calib.protocol import RATE_RTOL
from accelcal.core import quality
from accelcal.core.drive import SCHEMA_VERSION, Drive
from accelcal.core.errors import BadInput
from accelcal.core.version import __version__
from accelcal.sim.sensor.encoder import EncoderSpec, acceleration_from_speed
from accelcal.real import geodesy
from accelcal.real.streams import GAP_STEPS, Stream, align, common_rows, drop_nonfinite

REQUIRED = ("accel", "gyro", "speed", "wheel_speed", "gnss", "pose")
#: the fewest streams a drive can be built from: its rows and the wheel reference
MINIMAL = ("accel", "speed")
OPTIONAL = ("steering",)
#: the streams the car's CAN bus delivers: one latency for all of them (``--can-latency``)
CAN_STREAMS = ("speed", "wheel_speed", "steering")
FRAMES = {"frd": geodesy.FRD_TO_FLU, "flu": np.ones(3)}
#: f_ref's band (Hz). Measured on the example segment (scipy.signal.coherence of f_ref against the
#: accelerometer, both at the pose's 20 Hz, 6.4 s segments): coherence >= 0.95 on x and y and >= 0.78
#: on z from 0 to 2 Hz; above 2 Hz z's falls to 0.50-0.73 (2.3-2.8 Hz) and x's below 0.8 from 5.2 Hz.
#: The pose is an INS/GNSS/vision fusion of this same IMU: the higher it follows the accelerometer the
#: less it is an independent reference, so the band stops where every axis still agrees: [0, 2] Hz.
#: Each import measures the coherence again and records it (``references.f_ref.coherence``).
FREF_BAND_HZ = (0.0, 2.0)
#: the zero-phase low-pass applied to f_ref at the pose's rate (Butterworth, sosfiltfilt): order 4 at
#: 3 Hz passes the band with a gain >= 0.96 at 2 Hz (|H|^2 of a 4th-order Butterworth forward and back)
#: and takes out the central difference's noise above it
FREF_LOWPASS = (4, 3.0)
#: the CAN latency: cross-correlation of the rear wheels' speed derivative against the accelerometer's
#: x, both low-passed at 1 Hz (2nd-order Butterworth, zero phase), over lags within +-SEARCH_S, on a
#: 1 ms grid, the peak refined by a parabola through its neighbours
LATENCY_LOWPASS_HZ = 1.0
LATENCY_SEARCH_S = 0.5
#: the least peak correlation for which ``--can-latency auto`` applies its estimate
LATENCY_MIN_CORR = 0.5


def _runs(t: np.ndarray, gap_steps: float = GAP_STEPS) -> list[tuple[int, int]]:
    """[start, stop) sample runs of ``t`` between steps longer than ``gap_steps`` x its median."""
    dt = np.diff(t)
    cut = np.flatnonzero(dt > gap_steps * np.median(dt)) + 1
    edges = [0, *cut.tolist(), len(t)]
    return list(zip(edges[:-1], edges[1:]))


def _lowpass_runs(y: np.ndarray, t: np.ndarray, order: int, cutoff: float) -> np.ndarray:
    """``y`` through a zero-phase Butterworth low-pass within each run of ``t`` between gaps."""
    out = y.copy()
    for a, b in _runs(t):
        if b - a < 4:
            continue
        fs = 1.0 / float(np.median(np.diff(t[a:b])))
        sos = butter(order, min(cutoff / (0.5 * fs), 0.99), output="sos")
        out[a:b] = sosfiltfilt(sos, y[a:b], axis=0, padlen=min(3 * (2 * len(sos) + 1), b - a - 1))
    return out


def pose_products(pose: Stream, flip: np.ndarray) -> tuple[Stream, dict]:
    """The pose's derived columns at its own instants (a smooth stream): f_ref_x/y/z (FLU, low-passed),
    pose_e/n/u, pose_ve/vn/vu (local ENU at the first sample), pose_yaw/pitch/roll (unwrapped: they are
    interpolated, and wrapped to (-pi, pi] on the rows). Derivatives and filters stay within each run
    between the pose's gaps."""
    c = pose.columns
    p = pose.values[:, [c.index(k) for k in ("x", "y", "z")]]
    v = pose.values[:, [c.index(k) for k in ("vx", "vy", "vz")]]
    q = pose.values[:, [c.index(k) for k in ("qw", "qx", "qy", "qz")]]
    f = np.empty_like(p)
    for a, b in _runs(pose.t):
        if b - a >= 2:
            f[a:b] = geodesy.specific_force_ecef(pose.t[a:b], p[a:b], v[a:b])
        else:
            f[a:b] = np.nan                                  # a lone sample has no derivative
    f_dev = geodesy.ecef_to_device(q, f) * flip
    f_dev = _lowpass_runs(f_dev, pose.t, *FREF_LOWPASS)
    lat, lon, _ = geodesy.geodetic(p[:1])
    r = geodesy.enu_matrix(float(lat[0]), float(lon[0]))
    enu, venu = (p - p[0]) @ r.T, v @ r.T
    euler = np.unwrap(geodesy.device_to_enu_euler(q, r, flip), axis=0)
    cols = (*(f"f_ref_{a}" for a in "xyz"), *(f"pose_{a}" for a in "enu"), *(f"pose_v{a}" for a in "enu"),
            "pose_yaw", "pose_pitch", "pose_roll")
    vals = np.concatenate([f_dev, enu, venu, euler], axis=1)
    ok = np.isfinite(vals).all(axis=1)
    s = Stream("pose", pose.t[ok], vals[ok], cols, "smooth", pose.source)
    origin = {"lat_deg": float(np.degrees(lat[0])), "lon_deg": float(np.degrees(lon[0])),
              "ecef_m": [float(x) for x in p[0]]}
    return s, origin


def stream_findings(s: Stream) -> quality.Findings:
    """:func:`accelcal.core.quality.inspect` on one stream's own clock and columns."""
    # a receiver's own timestamp column is a clock, not a channel that clips or sticks
    cols = {"t": s.t, **{f"{s.name}.{c}": s.values[:, i] for i, c in enumerate(s.columns) if c != "utc"}}
    return quality.inspect(cols, channels=[k for k in cols if k != "t"])


def _lp(y: np.ndarray, fs: float, hz: float) -> np.ndarray:
    return sosfiltfilt(butter(2, hz, fs=fs, output="sos"), y)


def rear_speed(s: Stream) -> np.ndarray:
    """The wheel reference's speed of a stream: the rear wheels' mean (``wheel_speed``), else ``v``."""
    if "rl" in s.columns:
        return 0.5 * (s.values[:, s.columns.index("rl")] + s.values[:, s.columns.index("rr")])
    return s.values[:, s.columns.index("v")]


def estimate_can_latency(accel: Stream, wheel: Stream, flip: np.ndarray) -> dict:
    """The lag (s) of the CAN wheel speeds (or, passed a ``speed`` stream, the speed) behind the
    accelerometer: positive = CAN later (module constants). Computed over the rows both streams cover
    without a gap, on the accelerometer's nominal grid."""
    t0, t1 = max(accel.t[0], wheel.t[0]) + LATENCY_SEARCH_S, min(accel.t[-1], wheel.t[-1]) - LATENCY_SEARCH_S
    fs = 1.0 / accel.median_step
    if t1 - t0 < 10 * LATENCY_SEARCH_S:
        return {"latency_s": None, "correlation": None, "why": "streams overlap too little"}
    grid = np.arange(t0 - LATENCY_SEARCH_S, t1 + LATENCY_SEARCH_S, 1.0 / fs)
    ax = _lp(np.interp(grid, accel.t, accel.values[:, 0] * flip[0]), fs, LATENCY_LOWPASS_HZ)
    rear = rear_speed(wheel)
    d = _lp(np.gradient(np.interp(grid, wheel.t, rear), 1.0 / fs), fs, LATENCY_LOWPASS_HZ)
    inner = (grid >= t0) & (grid <= t1)
    a = ax[inner] - ax[inner].mean()
    lags = np.arange(-LATENCY_SEARCH_S, LATENCY_SEARCH_S + 5e-4, 1e-3)
    corr = np.empty(len(lags))
    for k, lag in enumerate(lags):           # the wheel's value lag seconds later matches the IMU now
        b = np.interp(grid[inner] + lag, grid, d)
        b = b - b.mean()
        corr[k] = float(a @ b) / float(np.sqrt((a @ a) * (b @ b)) or 1.0)
    i = int(np.argmax(corr))
    lag = float(lags[i])
    if 0 < i < len(lags) - 1:
        y0, y1, y2 = corr[i - 1:i + 2]
        den = y0 - 2 * y1 + y2
        if den < 0:
            lag += 0.5 * (y0 - y2) / den * 1e-3
    edge = i in (0, len(lags) - 1)
    # the peak of two 1 Hz low-passed signals is broad: the lags within 0.01 of its correlation say how
    # well one minute pins it (measured on the example segment: 71 ms, -188 to 369 ms; other low-passes
    # (0.5-3 Hz, order 2-4) put the peak anywhere from -21 to 172 ms)
    near = lags[corr >= corr[i] - 0.01]
    return {"latency_s": lag, "correlation": float(corr[i]), "at_search_edge": edge,
            "within_0.01_of_peak_s": [float(near.min()), float(near.max())],
            "method": f"cross-correlation of d/dt({'mean rear wheel speed' if 'rl' in wheel.columns else 'speed'}) against a_raw_x, both low-passed at "
                      f"{LATENCY_LOWPASS_HZ:g} Hz (2nd-order Butterworth, zero phase), lags within "
                      f"+-{LATENCY_SEARCH_S:g} s on a 1 ms grid, parabolic peak"}


def _latency_to_apply(request, est: dict) -> float:
    if request is None:
        return 0.0
    if request == "auto":
        if est["latency_s"] is None or est["at_search_edge"] or est["correlation"] < LATENCY_MIN_CORR:
            raise BadInput(f"--can-latency auto: no reliable estimate (peak correlation {est['correlation']}, "
                           f"at the search edge: {est.get('at_search_edge')}); give the latency in seconds",
                           field="--can-latency")
        return float(est["latency_s"])
    return float(request)


def _a_enc(t: np.ndarray, rear: np.ndarray, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The encoder differentiator on the rear wheels' mean speed, per run of kept rows (uniform grid at
    the rows' median step, interpolated back): (a_enc on every row, NaN off the kept rows; rows too
    short a run for the window)."""
    spec = EncoderSpec()
    out = np.full(len(t), np.nan)
    idx = np.flatnonzero(keep)
    cut = np.flatnonzero(np.diff(idx) > 1) + 1
    for run in np.split(idx, cut):
        if len(run) < 2:
            continue
        tr = t[run]
        step = float(np.median(np.diff(tr)))
        grid = tr[0] + step * np.arange(int(np.floor((tr[-1] - tr[0]) / step)) + 2)
        if len(grid) < int(round(spec.window_s / step)) + 2:
            continue
        acc = acceleration_from_speed(np.interp(grid, tr, rear[run]), 1.0 / step, spec)
        out[run] = np.interp(tr, grid, acc)
    return out, spec


def build(streams: dict[str, Stream], *, frame: str = "frd", can_latency=None, meta: dict | None = None,
          log=None, required: tuple[str, ...] = REQUIRED) -> tuple[dict, dict, dict]:
    """(columns, meta, report) of a real drive from ``streams`` (``required``, the rest of
    :data:`REQUIRED` and :data:`OPTIONAL` where present). ``can_latency``: None (estimated, not
    applied), "auto" or seconds. ``log``: a callable for each finding line (stderr in the CLI)."""
    log = log or (lambda line: None)
    required = tuple(dict.fromkeys((*MINIMAL, *required)))
    missing = [n for n in required if n not in streams]
    if missing:
        raise BadInput(f"stream {missing[0]!r} is missing (a real drive needs {', '.join(required)})",
                       field=missing[0])
    flip = FRAMES[frame]
    findings, per_stream, masked = {}, {}, []
    clean = {}
    for name, s in streams.items():
        s, f = drop_nonfinite(s)
        if f is not None:
            masked.append(f)
            log(f["text"])
        clean[name] = s
        fi = stream_findings(s)
        findings[name] = fi
        for line in fi.lines(s.where):
            log(line)
        per_stream[name] = {"source": s.where, "alignment": s.alignment, "samples": int(len(s.t)),
                            "rate_hz": fi.time["rate_hz"], "findings": fi.to_dict(),
                            "findings_text": fi.lines(s.where)}
    wheel_name = "wheel_speed" if "wheel_speed" in clean else "speed"
    est = estimate_can_latency(clean["accel"], clean[wheel_name], flip)
    applied = _latency_to_apply(can_latency, est)
    for n in CAN_STREAMS:
        if n in clean and applied:
            clean[n] = clean[n].shifted(applied)
    acc = clean["accel"]
    rows = acc.t
    pose, origin = pose_products(clean["pose"], flip) if "pose" in clean else (None, None)
    aligned = {n: align(clean[n], rows) for n in clean if n not in ("accel", "pose")}
    if pose is not None:
        aligned["pose"] = align(pose, rows)
    for n, a in aligned.items():
        for g in a.gaps:
            line = (f"{a.stream.where}: a gap of {g['length_s']:.3f} s from t = {g['start_s']:.3f} "
                    f"({'held: gnss_age shows it' if a.stream.alignment == 'causal' else 'rows inside it dropped'})")
            log(line)
            per_stream[n].setdefault("gaps_text", []).append(line)
    keep, report = common_rows(aligned, len(rows))
    wheel = aligned[wheel_name]
    rear = rear_speed(Stream(wheel_name, rows, wheel.values, wheel.stream.columns))
    a_enc, spec = _a_enc(rows, np.where(keep, rear, 0.0), keep)
    short = keep & ~np.isfinite(a_enc)
    if short.any():
        report["dropped_short_runs"] = int(short.sum())
        keep &= np.isfinite(a_enc)
        report["rows_kept"] = int(keep.sum())
    if report["trimmed_start"] or report["trimmed_end"] or report["dropped_inside"]:
        log(f"alignment: kept {report['rows_kept']} of {report['rows_in']} accelerometer rows (trimmed "
            f"{report['trimmed_start']} at the start and {report['trimmed_end']} at the end to the span every "
            f"stream covers; {report['dropped_inside']} dropped inside, in gaps)")
    t_rows = rows[keep]
    cols = {"t": t_rows - t_rows[0]}
    for i, a in enumerate("xyz"):
        cols[f"a_raw_{a}"] = acc.values[keep, i] * flip[i]
    if "gyro" in aligned:
        for i, a in enumerate("xyz"):
            cols[f"w_raw_{a}"] = aligned["gyro"].values[keep, i] * flip[i]
    cols["v"] = aligned["speed"].column("v")[keep]
    if "wheel_speed" in aligned:
        for w in ("fl", "fr", "rl", "rr"):
            cols[f"v_wheel_{w}"] = wheel.column(w)[keep]
    cols["a_enc"] = a_enc[keep]
    if "steering" in aligned:
        cols["steering_wheel"] = np.radians(aligned["steering"].values[keep, 0])
    if "gnss" in aligned:
        g = aligned["gnss"]
        for k in ("lat", "lon", "alt", "speed", "bearing"):
            if k in g.stream.columns:
                cols[f"gnss_{k}"] = g.column(k)[keep]
        cols["gnss_age"] = g.age[keep]
        new = np.diff(np.concatenate([[-1], g.held])) != 0
        # the very first row holds a new fix only if the fix arrived within one row step before it (a log
        # that starts on the accelerometer knows no earlier row to compare with)
        new[0] = g.held[0] >= 0 and g.age[0] < float(np.median(np.diff(rows)))
        cols["gnss_fix"] = new[keep].astype(np.float64)
    if pose is not None:
        for c in pose.columns:
            cols[c] = aligned["pose"].column(c)[keep]
        for c in ("pose_yaw", "pose_pitch", "pose_roll"):
            cols[c] = np.angle(np.exp(1j * cols[c]))             # (-pi, pi]
    coh = fref_coherence(cols) if pose is not None else None
    m = dict(meta or {})
    m.update({
        "source": "recording", "scenario": None, "seed": None, "vehicle": None, "sensor": None,
        "t0_boot_s": float(t_rows[0]),
        "frame": {"drive": "flu", "device": frame, "note": "forward-left-up; from forward-right-down y and z "
                  "are negated" if frame == "frd" else "forward-left-up as logged"},
        "can_latency_s": est["latency_s"], "can_latency_applied": applied,
        "can_latency": {k: v for k, v in est.items() if k != "latency_s"},
        "encoder": {**{k: v for k, v in spec.to_dict().items() if k not in ("ppr", "radius")},
                    "input": "speed", "from": "mean of the rear wheel speeds (v_wheel_rl, v_wheel_rr)"
                    if wheel_name == "wheel_speed" else "the speed (v)",
                    "derived_by": "accelcal.sim.sensor.encoder.acceleration_from_speed"},
        "references": {"f_ref": {
            "name": "pose", "columns": ["f_ref_x", "f_ref_y", "f_ref_z"], "band_hz": list(FREF_BAND_HZ),
            "source": m.get("pose_source", "global_pose"), "truth": False,
            "method": "central differences (numpy.gradient) of the pose's ECEF velocity, + 2 Omega x v + WGS-84 "
                      "normal gravity (Somigliana, height series; NIMA TR8350.2) along the ellipsoid normal, "
                      "rotated into the device frame (q* v q), forward-left-up, zero-phase Butterworth low-pass "
                      f"order {FREF_LOWPASS[0]} at {FREF_LOWPASS[1]:g} Hz, linear interpolation onto the rows",
            "coherence": coh}},
        "pose_origin": origin,
        "alignment": {**report, "masked_nonfinite": masked},
        "streams": per_stream,
    })
    m.pop("pose_source", None)
    if pose is None:              # no pose, no f_ref: the wheels' a_enc is the drive's only reference
        m["references"] = {}
        m.pop("pose_origin")
    return cols, m, {"alignment": report, "can_latency": est, "applied": applied, "streams": per_stream,
                     "masked": masked, "coherence": coh}


def fref_coherence(cols: dict) -> dict:
    """Mean magnitude-squared coherence (scipy.signal.coherence, Welch, 1024-sample segments) of f_ref
    against the raw accelerometer per axis, in f_ref's band and in the octave above it: the measurement
    the band rests on (:data:`FREF_BAND_HZ`), repeated on every import."""
    t = cols["t"]
    fs = (len(t) - 1) / float(t[-1] - t[0])
    nper = int(min(1024, len(t) // 4))
    out = {}
    lo, hi = FREF_BAND_HZ
    for a in "xyz":
        f, c = coherence(cols[f"a_raw_{a}"], cols[f"f_ref_{a}"], fs=fs, nperseg=max(nper, 16))
        inb, above = (f > lo) & (f <= hi), (f > hi) & (f <= 2 * hi)
        out[a] = {"in_band": float(c[inb].mean()) if inb.any() else None,
                  "octave_above": float(c[above].mean()) if above.any() else None}
    return out


def to_drive(cols: dict, meta: dict, where: str, log=None):
    """The validated :class:`~accelcal.core.drive.Drive` of :func:`build`'s columns and metadata, with
    the drive rows' own checks (:func:`accelcal.core.quality.inspect`; refused as the table import
    refuses: too few rows, a clipped raw axis) and the time base and nominal rate in its metadata."""
    # a_enc is left out: its stream (the wheel speeds) is checked on its own clock, and the differentiator's
    # end windows (one polynomial each, mode "interp") repeat one value over half a window, which the
    # saturation check would read as a rail
    findings = quality.inspect(cols, channels=[c for c in quality.CHANNELS if c != "a_enc"])
    quality.refuse_unusable(findings, where)
    quality.refuse_rate(findings, where, "s")
    for line in findings.lines(f"{where} (drive rows)"):
        (log or (lambda x: None))(line)
    m = {"schema_version": SCHEMA_VERSION, "software_version": __version__, **meta,
         "time_base": findings.time, "rate_tolerance": RATE_RTOL, "odr_hz": findings.time["rate_hz"],
         "time_unit": "s"}
    return Drive(cols, m).validate(where), findings
