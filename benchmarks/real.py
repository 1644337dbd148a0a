"""A real drive through the environment's own path (issue 36): the comma2k19 minute in ``tests/data``
imported, calibrated by the paper's protocol against the fused pose's specific force, replayed by the
simulator's twin and compared band by band. Prints one JSON object (RESULTS.md, "A real drive").

Keys:

* ``import``: rows kept, seconds, CAN latency (s) and its peak correlation, ``f_ref``'s band; per axis
  ``raw_minus_device_mean`` (m/s^2: the drive file's ``a_raw_*`` mean less the device's own mean after
  the forward-right-down -> forward-left-up flip, computed here from the segment's arrays),
  ``mean_diff_mg`` (raw minus f_ref, mg), and at 1 Hz (both low-passed by a zero-phase Butterworth of
  order 2) ``corr``, ``gain`` (least-squares slope of raw on f_ref) and ``resid`` (RMS of raw - f_ref).
* ``calibrate``: per protocol (``pose``: trained on f_ref in its band; ``pose_plain``: on f_ref with the
  regressor as recorded, the paper's way, vibration and all; ``encoder``: on the rear wheels
  in the same band with the constant from the raw output; ``encoder_plain``: the paper's fit on the
  wheels, nothing band-limited) the rows of ``calibrate --json`` reduced to trainer, axis, fold mean
  RMSE against f_ref in [0, 2] Hz, its 95 % CI over 5 blocked folds, raw's, ``below_raw`` and
  ``model_kept``.
* ``twin``: per world (``quiet``: the consumer part without mount vibration; ``profile``: the
  windshield-phone profile on the consumer part with its 25 Hz low-pass; ``phone``: the profile with
  the part's low-pass off, as the real phone's output is not low-passed below its Nyquist) the raw
  RMS ratio twin / real per axis and band on the half of the minute the profile was not fitted on
  (t >= 30 s), and ``within`` (the bands above 0.5 Hz within 0.5-2x, of 18).
* ``halves``: the real minute's second half over its first, per axis and band: how much the road
  itself moves between the halves (the spread a profile fitted on one half meets on the other).

    python benchmarks/real.py --json
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SEGMENT = ROOT / "tests" / "data" / "comma2k19" / "b0c9d2329ad1606b_2018-08-02--08-34-47" / "40"
TRAINERS = "lm,fir,linear"
PROTOCOLS = {"pose": ["--reference", "pose", "--fit-band", "0,2"], "pose_plain": ["--reference", "pose"],
             "encoder": ["--reference", "encoder", "--fit-band", "0,2", "--constant", "raw"],
             "encoder_plain": ["--reference", "encoder"]}
PROFILE = ["--set", "vibration.enabled=true", "--set", "vibration.profile=windshield-phone"]
WORLDS = {"quiet": [], "profile": PROFILE, "phone": PROFILE + ["--set", "filter.enabled=false"]}
CHECK_WINDOW = "30:"          # the profile is fitted on t < 30 s (sim/sensor/presets/vibration/windshield-phone.toml)
ABOVE = ("0.5-2", "2-5", "5-10", "10-20", "20-35", "35-nyq")


def cli(*args: str) -> dict:
    proc = subprocess.run([sys.executable, "-m", "accelcal.cli", *args, "--json"], capture_output=True, text=True,
                          cwd=ROOT)
    if proc.returncode != 0:
        raise SystemExit(f"accelcal {' '.join(args)} failed (exit {proc.returncode}): {proc.stderr.strip()[-600:]}")
    return json.loads(proc.stdout)


def import_figures(drive_path: Path, report: dict) -> dict:
    from scipy.signal import butter, sosfiltfilt

    from accelcal.core.drive import Drive

    d = Drive.load(drive_path)
    device = np.load(SEGMENT / "processed_log" / "IMU" / "accelerometer" / "value", allow_pickle=False)
    flip = np.array([1.0, -1.0, -1.0])        # forward-right-down -> forward-left-up (DATA.md)
    dev_mean = (device * flip).mean(axis=0)
    fs = (d.n - 1) / d.duration
    sos = butter(2, 1.0, fs=fs, output="sos")
    axes = {}
    for k, a in enumerate("xyz"):
        raw, ref = np.asarray(d[f"a_raw_{a}"]), np.asarray(d[f"f_ref_{a}"])
        lr, lf = sosfiltfilt(sos, raw - raw.mean()), sosfiltfilt(sos, ref - ref.mean())
        axes[a] = {"raw_minus_device_mean": float(raw.mean() - dev_mean[k]),
                   "mean_diff_mg": float((raw - ref).mean() / 9.80665e-3),
                   "corr": float(np.corrcoef(lr, lf)[0, 1]), "gain": float(lr @ lf / (lf @ lf)),
                   "resid": float(np.sqrt(np.mean((lr - lf) ** 2))), "signal": float(np.sqrt(np.mean(lf ** 2)))}
    lat = d.meta.get("can_latency") or {}
    return {"rows": d.n, "duration_s": d.duration, "can_latency_s": d.meta.get("can_latency_s"),
            "can_latency_corr": lat.get("correlation") if isinstance(lat, dict) else None,
            "f_ref_band_hz": d.meta["references"]["f_ref"]["band_hz"], "axes": axes,
            "wall_s": report["wall_s"]}


def calibrate_rows(drive: Path, extra: list[str]) -> dict:
    t0 = time.perf_counter()
    r = cli("calibrate", str(drive), "--trainer", TRAINERS, *extra)
    rows = [{k: row.get(k) for k in ("trainer", "axis", "rmse_mean", "rmse_ci95", "raw_rmse_mean", "raw_rmse_ci95",
                                 "rmse_minus_raw_ci95", "below_raw", "model_kept")} for row in r["results"]]
    return {"rows": rows, "by": {f"{row['trainer']}_{row['axis']}": row for row in rows},
            "band_hz": r["info"]["band_hz"], "folds": r["info"]["folds"]["k"], "wall_s": time.perf_counter() - t0}


def ratios(real: Path, twin: Path, window: str | None) -> dict:
    args = ["compare", str(real), str(twin)] + (["--window", window] if window else [])
    r = cli(*args)
    out = {ax: {b: r["raw"][ax][b]["ratio"] for b in r["bands"]} for ax in "xyz"}
    within = [(ax, b) for ax in "xyz" for b in ABOVE if out[ax][b] is not None and 0.5 <= out[ax][b] <= 2.0]
    worst = min(((out[ax][b], f"{ax} {b}") for ax in "xyz" for b in ABOVE if out[ax][b] is not None),
                key=lambda p: abs(np.log(p[0])))
    outside = [f"{ax} {b} {out[ax][b]:.2f}" for ax in "xyz" for b in ABOVE
               if out[ax][b] is not None and not 0.5 <= out[ax][b] <= 2.0]
    return {"ratio": out, "within": len(within), "of": 3 * len(ABOVE), "outside": "; ".join(outside) or "none",
            "closest": worst[1]}


def halves(real: Path) -> dict:
    from accelcal.commands.compare import cut
    from accelcal.core.drive import Drive
    from accelcal.real import bands

    d = Drive.load(real)
    c = bands.Comparison(bands.drive_bands(cut(d, (0.0, 30.0)).columns, "first half", segment_s=bands.SEGMENT_S),
                         bands.drive_bands(cut(d, (30.0, np.inf)).columns, "second half", segment_s=bands.SEGMENT_S),
                         segment_s=bands.SEGMENT_S).to_dict()
    out = {ax: {b: c["raw"][ax][b]["ratio"] for b in c["bands"]} for ax in "xyz"}
    spread = max(max(v, 1 / v) for ax in "xyz" for b, v in out[ax].items() if b in ABOVE and v)
    v = np.asarray(d["v"])
    return {"ratio": out, "largest_spread": spread, "speed_first": float(v[d.t < 30].mean()),
            "speed_second": float(v[d.t >= 30].mean())}


def measure() -> dict:
    t_all = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="accelcal-real-") as tmp:
        real = Path(tmp) / "real.parquet"
        t0 = time.perf_counter()
        imp = cli("import", str(SEGMENT), "--format", "comma2k19", "--out", str(real))
        out = {"import": import_figures(real, {"wall_s": time.perf_counter() - t0, **imp})}
        out["calibrate"] = {name: calibrate_rows(real, extra) for name, extra in PROTOCOLS.items()}
        out["twin"] = {}
        for name, extra in WORLDS.items():
            twin = Path(tmp) / f"twin-{name}.parquet"
            cli("twin", str(real), "--sensor", "consumer", *extra, "--out", str(twin))
            out["twin"][name] = ratios(real, twin, CHECK_WINDOW)
            out["twin"][name]["whole_minute"] = ratios(real, twin, None)["ratio"]
        out["halves"] = halves(real)
    out["seconds"] = time.perf_counter() - t_all
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object (the default; kept for make bench)")
    ap.parse_args(argv)
    print(json.dumps(measure()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
