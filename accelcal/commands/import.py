"""`accelcal import`: turn a real recording (CSV or Parquet) into a validated drive file."""
from pathlib import Path

import numpy as np

from accelcal.core.drive import import_table
from accelcal.core.record import thaw
from accelcal.core.errors import BadInput, did_you_mean

HELP = "import a recording as a drive file: your own table (CSV/Parquet), a comma2k19 segment, or one file per stream"
DESCRIPTION = (HELP + ". "
               "--format table (default): one CSV or Parquet, columns mapped by --map. Required: t and a_raw_x/y/z; "
               "optional references such as a_enc, enc_counts, f_true_x, v. "
               "With --encoder, a_enc (the longitudinal acceleration `calibrate --reference encoder` trains on) is "
               "derived from the cumulative wheel counts enc_counts by the simulator's own differentiator "
               "(Savitzky-Golay second derivative over 0.5 s by default). "
               "Example: accelcal import log.csv --map t=time,a_raw_x=ax,a_raw_y=ay,a_raw_z=az,enc_counts=ticks "
               "--encoder radius=0.31,ppr=200 --out drive.parquet. "
               "--format comma2k19: a segment folder of comma.ai's comma2k19 dataset (holding processed_log/ and "
               "global_pose/), e.g. accelcal import tests/data/comma2k19/b0c9d2329ad1606b_2018-08-02--08-34-47/40 "
               "--format comma2k19 --out real.parquet. Every stream keeps its own clock and is aligned onto the "
               "accelerometer's rows: speeds, gyro and pose by linear interpolation, GNSS fixes by the last fix at "
               "or before the row (never a later one); no value across a gap longer than 5 median steps of a "
               "stream (those rows are dropped and reported; the file is trimmed to the span every stream covers). "
               "The device's forward-right-down becomes the drive's forward-left-up (y, z negated). Columns: t, "
               "a_raw_x/y/z, w_raw_x/y/z (uncalibrated gyro), v (CAN speed), v_wheel_fl/fr/rl/rr, a_enc (the rear "
               "wheels' mean speed through the simulator's encoder differentiator), steering_wheel (rad), gnss_lat/"
               "lon/alt/speed/bearing/age/fix (u-blox), f_ref_x/y/z (the fused pose's specific force with WGS-84 "
               "normal gravity: a reference good from 0 to 2 Hz, never truth), pose_e/n/u, pose_ve/vn/vu (local "
               "ENU), pose_yaw/pitch/roll. The CAN latency (the wheel speeds' lag behind the IMU) is estimated "
               "and recorded; --can-latency auto|SECONDS applies it. "
               "--format streams: one CSV or Parquet per stream, mapped by --stream (below), aligned the same way. "
               "--format rosbag: a ROS 2 bag folder (MCAP or sqlite3), topics by --imu-topic (sensor_msgs/Imu), "
               "--speed-topic (std_msgs/Float64, geometry_msgs/TwistStamped, TwistWithCovarianceStamped or "
               "nav_msgs/Odometry), --gnss-topic (sensor_msgs/NavSatFix) and --gnss-velocity-topic (TwistStamped, "
               "ENU); each stream on its header stamps, aligned the same way; a bag `accelcal export --format "
               "rosbag` wrote gives its drive back.")
#: --encoder keys -> EncoderSpec fields (accelcal.sim.sensor.encoder) and their types
ENCODER_KEYS = {"radius": float, "ppr": int, "method": str, "window_s": float, "polyorder": int, "cutoff_hz": float}
#: largest spread of the sample interval the differentiator accepts, relative to the median
#: (it assumes uniform sampling: a 1 % jitter changes a 0.5 s Savitzky-Golay window by under one sample)
MAX_DT_JITTER = 0.01
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6}


FORMATS = ("table", "comma2k19", "streams", "rosbag")
#: --format rosbag's topic flags -> import_bag's arguments
TOPIC_FLAGS = {"--imu-topic": "imu_topic", "--speed-topic": "speed_topic", "--gnss-topic": "gnss_topic",
               "--gnss-velocity-topic": "gnss_velocity_topic"}


def add_arguments(p):
    from accelcal.real.generic import syntax_help

    p.add_argument("file", nargs="?", default=None,
                   help="the CSV or Parquet recording (--format table) or the segment folder (--format comma2k19); "
                        "none with --format streams")
    p.add_argument("--format", default="table", choices=FORMATS,
                   help="table: one file, --map (default); comma2k19: a comma2k19 segment folder; streams: one "
                        "file per stream, --stream")
    p.add_argument("--stream", action="append", default=None, metavar="NAME=FILE[:KEY=COLUMN,...]",
                   help="--format streams: " + syntax_help() + ". Example: --stream accel=imu.csv:t=time,x=ax,y=ay,"
                        "z=az --stream speed=can.csv:t=time,v=speed")
    p.add_argument("--frame", default=None, choices=("flu", "frd"),
                   help="--format streams: the device frame of accel, gyro and the pose's quaternion: flu "
                        "(forward-left-up, the drive file's; default) or frd (forward-right-down: y, z negated); "
                        "comma2k19 is frd")
    p.add_argument("--can-latency", default=None, metavar="auto|SECONDS",
                   help="comma2k19 / streams: take the CAN streams' latency behind the IMU out of their times: "
                        "auto (the estimate: cross-correlation of the rear wheels' speed derivative against "
                        "a_raw_x, both low-passed at 1 Hz) or seconds (-1..1); default: estimated and recorded "
                        "(meta can_latency_s), not applied")
    for flag, what in (("--imu-topic", "sensor_msgs/Imu: linear_acceleration and angular_velocity, REP 103 "
                                       "forward-left-up"),
                       ("--speed-topic", "the car's forward speed: std_msgs/Float64 (clock: the bag's receive time), "
                                         "geometry_msgs/TwistStamped, TwistWithCovarianceStamped or nav_msgs/Odometry "
                                         "(twist.linear.x)"),
                       ("--gnss-topic", "sensor_msgs/NavSatFix (optional; STATUS_NO_FIX messages dropped)"),
                       ("--gnss-velocity-topic", "geometry_msgs/TwistStamped in ENU, x east, y north (optional; "
                                                 "gnss_speed and gnss_bearing)")):
        p.add_argument(flag, default=None, metavar="TOPIC",
                       help=f"--format rosbag: {what}; default: the topic accelcal's own bag names")
    p.add_argument("--map", default=None, metavar="COL=SRC,...",
                   help="drive column = file column, comma separated (same-named columns map themselves)")
    p.add_argument("--encoder", default=None, metavar="radius=R,ppr=N[,...]",
                   help="derive a_enc from enc_counts: wheel rolling radius R in m and pulses per revolution N "
                        "(counts per revolution as logged); optional method=savgol|butter2, window_s=, polyorder=, "
                        "cutoff_hz= (accelcal.sim.sensor.encoder.EncoderSpec)")
    p.add_argument("--out", required=True, help="drive file to write (.parquet)")
    p.add_argument("--time-unit", default=None, choices=sorted(TIME_UNITS),
                   help="the unit of the time column (default: seconds; a median step of 0.5 or more is refused "
                        "as milliseconds or microseconds unless this says which; in any unit, a sample rate it "
                        "implies outside 0.5 Hz..40 kHz is refused)")
    p.add_argument("--resample", type=float, default=None, metavar="HZ",
                   help="put the recording on a uniform grid of HZ (linear interpolation; no rows invented across "
                        "a gap; below the recording's rate anti-aliased first by a zero-phase low-pass at 0.35 HZ; "
                        "at most 100x the recording's rate); without it gaps, dropped samples and jitter are "
                        "reported and kept, and calibrate and apply leave out the rows whose delayed inputs span a gap")


def parse_encoder(text: str) -> dict:
    """``"radius=0.31,ppr=200"`` -> ``{"radius": 0.31, "ppr": 200}`` (BadInput naming --encoder)."""
    out = {}
    for part in filter(None, (p.strip() for p in text.split(","))):
        k, sep, v = (s.strip() for s in part.partition("="))
        if not sep or k not in ENCODER_KEYS:
            raise BadInput(f"entry {part!r} is not KEY=VALUE with KEY one of {', '.join(ENCODER_KEYS)}"
                           f"{did_you_mean(k, ENCODER_KEYS)}", field="--encoder")
        try:
            out[k] = ENCODER_KEYS[k](v)
        except ValueError:
            raise BadInput(f"{k}={v!r} is not a {ENCODER_KEYS[k].__name__}", field="--encoder") from None
    missing = [k for k in ("radius", "ppr") if k not in out]
    if missing:
        raise BadInput(f"{missing[0]}= is required (e.g. --encoder radius=0.31,ppr=200)", field="--encoder")
    return out


def _derive_a_enc(drive, params: dict, source: str):
    from accelcal.sim.sensor.encoder import EncoderSpec, acceleration  # scipy.signal, 0.73 s: only --encoder needs it

    if "enc_counts" not in drive.columns:
        raise BadInput("--encoder derives a_enc from enc_counts, which the recording lacks; map it with "
                       "--map enc_counts=YOUR_COLUMN", field="--encoder", source=source)
    if "a_enc" in drive.columns:
        raise BadInput("--encoder derives a_enc, but the recording already has one (mapped or same-named); "
                       "drop one of them", field="--encoder", source=source)
    counts = drive["enc_counts"]
    if not np.all(counts == np.round(counts)):
        i = int(np.argmax(counts != np.round(counts)))
        raise BadInput(f"enc_counts is not a whole number at row {i} ({float(counts[i])!r}); expected cumulative "
                       "counts", source=source, field="column enc_counts")
    dt = np.diff(drive.t)
    med = float(np.median(dt))
    jitter = float(np.max(np.abs(dt - med))) / med
    if jitter > MAX_DT_JITTER:
        i = int(np.argmax(np.abs(dt - med)))
        raise BadInput(f"the sample interval varies by {100 * jitter:.3g} % (row {i + 1}: {dt[i]:.6g} s, median "
                       f"{med:.6g} s); --encoder needs uniform sampling (at most {100 * MAX_DT_JITTER:g} %)",
                       source=source, field="column t")
    spec = EncoderSpec(**params).validate()
    return type(drive)({**drive.columns, "a_enc": acceleration(counts, 1.0 / med, spec)},
                       {**drive.meta, "encoder": {**spec.to_dict(), "derived_by": "accelcal import --encoder"}},
                       drive.path)


def run(args):
    from accelcal.core.progress import log

    from accelcal.core.outputs import Output, check_outputs

    if args.format == "rosbag":
        return _run_bag(args)
    for flag in TOPIC_FLAGS:
        if getattr(args, TOPIC_FLAGS[flag]) is not None:
            raise BadInput(f"{flag} is for --format rosbag", field=flag)
    if args.format != "table":
        return _run_real(args)
    for flag, val in (("--stream", args.stream), ("--frame", args.frame), ("--can-latency", args.can_latency)):
        if val is not None:
            raise BadInput(f"{flag} is for --format comma2k19 or streams, not a table import", field=flag)
    if args.file is None:
        raise BadInput("the recording to import is missing (accelcal import FILE --out drive.parquet)", field="FILE")
    out = Path(args.out)
    check_outputs([Output("--out", out, (".parquet",))], inputs=[args.file], force=args.force)
    if args.resample is not None and not (np.isfinite(args.resample) and args.resample > 0):
        # before the findings are logged: a bad flag is one line
        raise BadInput(f"{args.resample!r} must be a positive rate in Hz", field="--resample")
    params = parse_encoder(args.encoder) if args.encoder is not None else None
    drive = import_table(args.file, args.map)
    drive, findings = _check_time_and_channels(drive, args)
    if params is not None:
        drive = _derive_a_enc(drive, params, str(args.file))
    elif "enc_counts" in drive.columns and "a_enc" not in drive.columns:
        log("accelcal import: enc_counts imported but no a_enc: pass --encoder radius=R,ppr=N to derive it "
            "(calibrate --reference encoder trains on a_enc)")
    drive.save(out)
    rec = drive.record
    return {"out": str(out), "rows": drive.n, "duration_s": drive.duration,
            "columns": sorted(drive.columns), "encoder": None if rec.encoder is None else thaw(rec.encoder),
            "findings": findings.to_dict(), "findings_text": findings.lines(str(args.file)),
            "resampled": None if rec.provenance.resampled is None else thaw(rec.provenance.resampled),
            "odr_hz": rec.odr_hz}


def _check_time_and_channels(drive, args):
    """The time base and the channels checked (:mod:`accelcal.core.quality`): each finding on stderr and in
    the JSON; what no calibration can use refused; resampled when ``--resample`` asks. The drive records
    its nominal rate (``odr_hz``: 1 / the median step, or the resampled rate) and its tolerance."""
    from accelcal.core import quality
    from accelcal.core.drive import Drive
    from accelcal.core.progress import log
    from accelcal.calib.protocol import RATE_RTOL

    where = str(args.file)
    if args.time_unit is not None:
        drive.columns["t"] = np.asarray(drive.columns["t"], dtype=np.float64) * TIME_UNITS[args.time_unit]
    findings = quality.inspect(drive.columns)
    if args.time_unit is not None and findings.time["unit_guess"] != "s":
        findings = quality.Findings({**findings.time, "unit_guess": "s"}, findings.channels)   # as the user says
    # every refusal before the findings are logged: a refused recording is one line
    quality.refuse_unusable(findings, where)
    quality.refuse_rate(findings, where, args.time_unit or "s")
    if args.resample is not None:
        quality.check_resample(drive.columns["t"], args.resample)
    for line in findings.lines(where):
        log(f"accelcal import: {line}")
    meta = {**drive.meta, "time_base": findings.time, "rate_tolerance": RATE_RTOL,
            "odr_hz": findings.time["rate_hz"], "time_unit": args.time_unit or "s"}
    if args.resample is not None:
        cols, report = quality.resample(drive.columns, args.resample)
        log(f"accelcal import: resampled {report['rows_in']} rows to {report['rows_out']} at {report['hz']:g} Hz "
            f"({report['method']})")
        meta.update(resampled=report, odr_hz=float(args.resample))
        drive = Drive(cols, meta, drive.path).validate(where)
    else:
        drive = Drive(drive.columns, meta, drive.path)
    return drive, findings


def render(r):
    if r.get("format") == "rosbag":
        a = r["alignment"]
        head = (f"wrote {r['out']}: {r['rows']} rows, {r['duration_s']:.1f} s, {len(r['columns'])} columns from the bag "
                f"{r['bag']}")
        if r["restored"]:
            return head + " (accelcal's own bag: the drive it was written from)"
        return (head + f" ({a['rows_kept']} of {a['rows_in']} IMU rows kept: {a['trimmed_start']} trimmed at the "
                f"start, {a['trimmed_end']} at the end, {a['dropped_inside']} dropped in gaps); no f_ref (a bag has "
                "no pose reference): a_enc from the speed is the drive's reference")
    if r.get("format") in ("comma2k19", "streams"):
        a, lat = r["alignment"], r["can_latency"]
        est = "none" if lat["estimated_s"] is None else f"{1e3 * lat['estimated_s']:.0f} ms (correlation {lat['correlation']:.2f})"
        n = sum(len(s.get("findings_text", [])) + len(s.get("gaps_text", [])) for s in r["streams"].values())
        return (f"wrote {r['out']}: {r['rows']} rows, {r['duration_s']:.1f} s ({a['rows_kept']} of {a['rows_in']} "
                f"accelerometer rows kept: {a['trimmed_start']} trimmed at the start, {a['trimmed_end']} at the end, "
                f"{a['dropped_inside']} dropped in gaps), {len(r['columns'])} columns\n"
                f"CAN latency estimated {est}, applied {1e3 * lat['applied_s']:.0f} ms; f_ref (a reference, "
                f"not truth) good in {r['f_ref']['band_hz'][0]:g}-{r['f_ref']['band_hz'][1]:g} Hz"
                + (f"\n{n} finding{'s' if n != 1 else ''} on the streams (listed on stderr; `--json` has them per "
                   "stream)" if n else ""))
    extra = (f"; a_enc derived from enc_counts (radius {r['encoder']['radius']:g} m, {r['encoder']['ppr']} ppr, "
             f"{r['encoder']['method']})" if r.get("encoder") else "")
    head = f"wrote {r['out']}: {r['rows']} rows, {r['duration_s']:.1f} s, columns {', '.join(r['columns'])}{extra}"
    n = len(r.get("findings_text") or [])
    return head + (f"\n{n} finding{'s' if n != 1 else ''} on the time base and channels (listed on stderr; "
                   "`--json` has them per column)" if n else "")


def _can_latency(text):
    if text is None or text == "auto":
        return text
    try:
        v = float(text)
    except ValueError:
        raise BadInput(f"{text!r} is neither auto nor a number of seconds", field="--can-latency") from None
    if not (np.isfinite(v) and -1.0 <= v <= 1.0):
        raise BadInput(f"{text!r} s is outside -1..1 s (a CAN latency is milliseconds)", field="--can-latency")
    return v


def _run_real(args):
    """--format comma2k19 | streams: the streams read and checked, aligned, written (accelcal.real)."""
    import time

    from accelcal.core.outputs import Output, check_outputs
    from accelcal.core.progress import log
    from accelcal.real import assemble

    start = time.perf_counter()
    for flag, val in (("--map", args.map), ("--encoder", args.encoder), ("--time-unit", args.time_unit),
                      ("--resample", args.resample)):
        if val is not None:
            raise BadInput(f"{flag} is for --format table; --format {args.format} reads its own layout", field=flag)
    out = Path(args.out)
    latency = _can_latency(args.can_latency)
    if args.format == "comma2k19":
        from accelcal.real import comma2k19

        if args.stream or args.frame:
            raise BadInput("--stream and --frame are for --format streams (a comma2k19 segment is its own layout, "
                           "forward-right-down)", field="--stream" if args.stream else "--frame")
        if args.file is None:
            raise BadInput("the segment folder to import is missing (accelcal import SEGMENT_DIR --format comma2k19 "
                           "--out drive.parquet)", field="SEGMENT_DIR")
        check_outputs([Output("--out", out, (".parquet",))], inputs=[args.file], force=args.force)
        streams = comma2k19.read_segment(args.file)
        comma2k19.check_quaternions(streams["pose"])
        where, frame = str(args.file), comma2k19.DEVICE_FRAME
        meta = {"format": "comma2k19", "segment": comma2k19.segment_name(args.file),
                "imported_from": str(Path(args.file).name), "pose_source": "comma2k19 global_pose",
                "gnss": {"receiver": comma2k19.GNSS_RECEIVER}}
    else:
        from accelcal.real import generic

        if args.file is not None:
            raise BadInput(f"--format streams takes its files from --stream, not {args.file!r}", field="FILE")
        if not args.stream:
            raise BadInput("--format streams needs --stream NAME=FILE[:KEY=COLUMN,...] per stream", field="--stream")
        files = [str(generic.parse_stream_flag(s)[1]) for s in args.stream]
        check_outputs([Output("--out", out, (".parquet",))], inputs=files, force=args.force)
        streams = generic.read_streams(args.stream)
        where, frame = "--stream files", args.frame or "flu"
        meta = {"format": "streams", "segment": None, "imported_from": ", ".join(Path(f).name for f in files),
                "pose_source": "pose stream (--stream pose=...)", "gnss": {"receiver": "unknown (--stream gnss)"}}
    cols, meta, rep = assemble.build(streams, frame=frame, can_latency=latency, meta=meta,
                                     log=lambda line: log(f"accelcal import: {line}"))
    drive, findings = assemble.to_drive(cols, meta, where, log=lambda line: log(f"accelcal import: {line}"))
    drive.save(out)
    est = rep["can_latency"]
    return {"out": str(out), "format": args.format, "rows": drive.n, "duration_s": drive.duration,
            "columns": list(drive.columns), "segment": meta.get("segment"), "t0_boot_s": meta["t0_boot_s"],
            "alignment": rep["alignment"], "masked_nonfinite": rep["masked"],
            "can_latency": {"estimated_s": est["latency_s"], "correlation": est["correlation"],
                            "applied_s": rep["applied"]},
            "f_ref": {"band_hz": list(assemble.FREF_BAND_HZ), "coherence": rep["coherence"]},
            "streams": {n: {k: v for k, v in s.items()} for n, s in rep["streams"].items()},
            "findings": findings.to_dict(), "findings_text": findings.lines(where), "odr_hz": drive.record.odr_hz,
            "elapsed_s": time.perf_counter() - start}


def _run_bag(args):
    """--format rosbag: the bag's topics read, aligned and written (accelcal.real.rosbag_io)."""
    import time

    from accelcal.core.outputs import Output, check_outputs
    from accelcal.core.progress import log
    from accelcal.real.rosbag_io import import_bag

    start = time.perf_counter()
    for flag, val in (("--map", args.map), ("--encoder", args.encoder), ("--time-unit", args.time_unit),
                      ("--resample", args.resample), ("--stream", args.stream)):
        if val is not None:
            raise BadInput(f"{flag} is not for --format rosbag (a bag's topics are named by --imu-topic, --speed-topic, "
                           "--gnss-topic)", field=flag)
    if args.file is None:
        raise BadInput("the bag to import is missing (accelcal import BAG --format rosbag --imu-topic /imu "
                       "--speed-topic /vehicle/speed --out drive.parquet)", field="BAG")
    out = Path(args.out)
    check_outputs([Output("--out", out, (".parquet",))], inputs=[args.file], force=args.force)
    latency = _can_latency(args.can_latency)
    drive, rep = import_bag(args.file, **{v: getattr(args, v) for v in TOPIC_FLAGS.values()},
                            frame=args.frame or "flu", can_latency=latency,
                            log=lambda line: log(f"accelcal import: {line}"))
    drive.save(out)
    est = rep["can_latency"]
    return {"out": str(out), "format": "rosbag", "bag": str(args.file), "restored": rep["restored"],
            "rows": drive.n, "duration_s": drive.duration, "columns": list(drive.columns),
            "t0_stamp_ns": rep["rosbag"]["t0_stamp_ns"], "topics": rep["rosbag"]["topics"],
            "clocks": rep["rosbag"]["clocks"], "alignment": rep["alignment"], "masked_nonfinite": rep["masked"],
            "can_latency": {"estimated_s": est["latency_s"], "correlation": est["correlation"],
                            "applied_s": rep["applied"]},
            "streams": rep["streams"], "odr_hz": drive.record.odr_hz, "elapsed_s": time.perf_counter() - start}
