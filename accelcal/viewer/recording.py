"""Build whole recordings (drive, calibration, sweep) and hand them to a sink.

Every function uses its own :class:`rerun.RecordingStream` (never the global one), so the
library and its tests have no side effects on other recordings. Files are written to a
temporary name and renamed when complete (``accelcal.core.atomic``): a crash never leaves a
truncated .rrd at the target path.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import socket
import subprocess
import time
import uuid
from pathlib import Path
from typing import Mapping
from urllib.parse import quote

import rerun as rr
import rerun_cli

from accelcal.core.atomic import atomic_path
from accelcal.core.drive import POSE_COLUMNS, Drive
from accelcal.core.errors import BadInput
from accelcal.core.progress import log
from accelcal.core.vocab import AXES
from accelcal.viewer.blueprint import drive_blueprint, sweep_blueprint
from accelcal.viewer._series import robust_range
from accelcal.viewer.calibration_log import (carried_outputs, log_calibration, model_outputs, predict,
                                             training_wall_s)
from accelcal.viewer.drive_log import LoggedDrive, _events, chase_camera, check_drive, log_drive, log_split
from accelcal.viewer.sweep_log import WORST_ROOT, log_sweep

APP_ID = "accelcal"


def _recording_id(kind: str, payload) -> str:
    """A stable id per content, so re-logging the same drive gives the same recording id (no RNG)."""
    h = hashlib.sha256(json.dumps([kind, payload], sort_keys=True, default=str).encode()).hexdigest()
    return str(uuid.UUID(h[:32]))


def new_recording(recording_id: str | None = None) -> rr.RecordingStream:
    """A private recording stream (not made the global or thread default)."""
    return rr.RecordingStream(APP_ID, recording_id=recording_id or str(uuid.uuid4()), make_default=False,
                              make_thread_default=False)


def _drive_id(drive: Drive) -> str:
    rec = drive.record
    return _recording_id("drive", [rec.provenance.scenario, rec.seeds.seed, rec.seeds.unit_seed, drive.n,
                                   float(drive.t[0]), float(drive.t[-1]), str(drive.path or "")])


def log_drive_recording(rec: rr.RecordingStream, drive: Drive, models: Mapping[str, object] | None = None, *,
                        show_3d: bool = True, root: str = "", predictions=None, split: Mapping | None = None,
                        described: LoggedDrive | None = None) -> tuple[LoggedDrive, dict]:
    """Log a drive plus its calibrations into ``rec``; returns what was logged (for the blueprint).

    ``split`` (name -> (t_start, t_end), :func:`accelcal.viewer.calibration_log.split_spans`) marks
    the calibrator's blocks on the time plots, at the bottom of the y ranges of ``described``
    (:func:`describe_drive`, computed here when not given)."""
    described = described or describe_drive(drive, models, show_3d=show_3d, root=root, predictions=predictions)
    info = log_drive(rec, drive, root=root, show_3d=show_3d)
    cal = log_calibration(rec, drive, models, root=root, predictions=predictions,
                          train_on_time=described.training_on_time)
    info.series.update(cal["series"])
    info.models, info.trained = cal["models"], cal["trained"]
    if split:
        log_split(rec, described, dict(split))
        info.series.update(described.series)
        info.spans = described.spans
    return info, cal


def _check_models_first(drive: Drive, models) -> dict:
    # Validate everything before the first byte is written: bad input leaves no partial file.
    return {str(name): predict(drive, str(name), model) for name, model in (models or {}).items()}


def _write(path: Path, fill) -> int:
    """Run ``fill(tmp_path) -> (rec, blueprint)`` into a temp .rrd, rename it onto ``path``; return its size."""
    path = Path(path)
    if path.suffix != ".rrd":
        raise BadInput(f"output file {path.name!r} must end in .rrd", field="--save")
    if path.is_dir():
        raise BadInput("is a folder, expected a .rrd file path", source=str(path), field="--save")
    with atomic_path(path) as tmp:
        rec, blueprint = fill(str(tmp))
        rec.flush()
        rec.disconnect()  # finalizes the footer (manifest) so RrdReader.store() works
        del rec
    return path.stat().st_size


def save_drive_recording(drive: Drive, path: str | os.PathLike, models: Mapping[str, object] | None = None, *,
                         show_3d: bool = True, split: Mapping | None = None) -> dict:
    """Log ``drive`` (and ``models``' calibrated output and training) and save it as one .rrd.

    ``split``: the calibrator's train / validation / test spans of this drive to mark on the time
    plots (``split_spans(drive, report.info, test_drive=...)``). Returns ``{"path", "rrd_bytes",
    "series": {entity: samples}, "models", "trained", "spans"}``. This is what ``accelcal view
    --save``, ``accelcal calibrate --rerun`` and ``accelcal demo`` call.
    """
    check_drive(drive, need_pose=show_3d)
    predictions = _check_models_first(drive, models)
    out = {}

    def fill(tmp):
        rec = new_recording(_drive_id(drive))
        # The blueprint depends on what the drive holds; compute it from a dry description first.
        info = describe_drive(drive, models, show_3d=show_3d, predictions=predictions, split=split)
        bp = drive_blueprint(info)
        rec.save(tmp, default_blueprint=bp)
        logged, cal = log_drive_recording(rec, drive, models, show_3d=show_3d, predictions=predictions,
                                          split=split, described=info)
        out.update(series=logged.series, models=logged.models, trained=logged.trained, spans=logged.spans)
        return rec, bp

    size = _write(Path(path), fill)
    return {"path": str(path), "rrd_bytes": size, **out}


def describe_drive(drive: Drive, models=None, *, show_3d: bool = True, root: str = "", predictions=None,
                   split: Mapping | None = None) -> LoggedDrive:
    """What :func:`log_drive_recording` will log, without logging (the blueprint is sent first),
    with the fixed y range of each specific-force, error and reference plot."""
    c = drive.columns
    info = LoggedDrive(root=root)
    info.has_3d = show_3d
    info.road = show_3d
    info.camera = chase_camera(drive) if show_3d else None
    info.axes = tuple(a for a in AXES if f"a_raw_{a}" in c)
    info.has_reference = "a_enc" in c
    info.has_speed, info.has_steer = "v" in c, "steer" in c
    info.has_vehicle = info.has_speed or info.has_steer
    info.has_temp = "temp" in c
    info.has_rate = any(f"w_true_{a}" in c for a in AXES)
    info.has_truth = any(f"f_true_{a}" in c for a in info.axes)
    info.events = len(_events(drive.meta, str(drive.path or "drive"))) if show_3d else 0
    info.models = [str(n) for n in (models or {})] + list(carried_outputs(drive))
    info.trained = [str(n) for n, m in (models or {}).items() if getattr(m, "record", None)]
    walls = [training_wall_s(getattr(m, "record", None)) for m in (models or {}).values()
             if getattr(m, "record", None)]
    # training rows go on "time" too only when that does not stretch the drive's timeline
    info.training_on_time = bool(walls) and all(w is not None and w <= float(drive.t[-1]) for w in walls)
    info.spans = dict(split or {})
    outputs = model_outputs(drive, models, predictions).values()
    t = drive.t
    for a in info.axes:
        info.ranges[f"accel/{a}"] = robust_range(t, [c[f"a_raw_{a}"]] + ([c[f"f_true_{a}"]] if f"f_true_{a}" in c
                                                                      else []) + [o[a] for o, _ in outputs if a in o])
        errors = [c[f"a_raw_{a}"] - c[f"f_true_{a}"]] if f"f_true_{a}" in c else []
        errors += [o[a] - c[tc[a]] for o, tc in outputs if a in o and tc.get(a) in c]
        if errors:
            info.ranges[f"error/{a}"] = robust_range(t, errors, symmetric=True)
    if info.has_reference:
        info.ranges["reference"] = robust_range(t, [c["a_enc"]] + ([c["a_kin_x"]] if "a_kin_x" in c else []))
    info.ranges = {k: v for k, v in info.ranges.items() if v is not None}
    return info


def save_sweep_recording(cells: list, path: str | os.PathLike, *, worst=None, worst_by: str = "reduction_pct",
                         drive: Drive | None = None, models: Mapping[str, object] | None = None, note: str = "",
                         source: str | os.PathLike | None = None, presets: Mapping | None = None,
                         split: Mapping | None = None) -> dict:
    """Log a stress sweep's finished cells and its worst cell's drive into one .rrd.

    ``cells``, ``worst`` and the worst cell's ``drive``, retrained ``models`` and ``note`` (how
    the drive was obtained, or why there is none) come from
    ``accelcal.evaluate.stress.worst`` (``load_results``, ``worst_cell``). ``source``, the sweep
    folder, names the recording: viewing one folder again gives the same recording id. ``presets``
    (sensor -> {swept key: the preset's value}) names and orders the cells that keep a preset's value.
    ``split`` marks the calibrator's blocks on the worst cell's drive (as :func:`save_drive_recording`).
    """
    has_pose = drive is not None and all(c in drive.columns for c in POSE_COLUMNS)
    worst_note = (f"Its drive is in the **worst cell drive** tab (entities under `{WORST_ROOT}`): {note}."
                  if drive is not None else f"Its drive is not in this recording: {note}.")
    out = {}

    def fill(tmp):
        rec = new_recording(_recording_id("sweep", [str(Path(source).resolve()) if source else None, len(cells)]))
        axes = sorted({a for c in cells for a in c.rows})
        has_params = any((c.get("params") or {}) for c in cells)
        winfo = (describe_drive(drive, models, show_3d=has_pose, root=WORST_ROOT, split=split)
                 if drive is not None else None)
        bp = sweep_blueprint(axes, winfo, has_params=has_params)
        rec.save(tmp, default_blueprint=bp)
        summary = log_sweep(rec, cells, worst=worst, worst_by=worst_by, worst_note=worst_note, presets=presets)
        if drive is not None:
            logged, _ = log_drive_recording(rec, drive, models, show_3d=has_pose, root=WORST_ROOT, described=winfo,
                                            split=split)
            summary["series"].update(logged.series)
        summary["worst_drive"] = note if drive is not None else None
        out.update(summary)
        return rec, bp

    size = _write(Path(path), fill)
    return {"path": str(path), "rrd_bytes": size, **out}


# -- sinks other than a file ---------------------------------------------------------------

def rerun_binary() -> str:
    """The ``rerun`` executable shipped in the rerun-sdk wheel (no PATH lookup, no network)."""
    exe = Path(rerun_cli.__file__).parent / "rerun"
    if not exe.exists():
        found = shutil.which("rerun")
        if not found:
            raise FileNotFoundError("the rerun viewer binary is not installed (pip install rerun-sdk)")
        return found
    return str(exe)


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_port(port: int, timeout: float, proc: subprocess.Popen) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if proc.poll() is not None:
            raise RuntimeError(f"rerun exited with code {proc.returncode} before serving")
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.1)
    raise RuntimeError(f"rerun did not open port {port} within {timeout:.0f} s")


class WebServer:
    """``rerun --serve-web`` on 127.0.0.1 serving one .rrd; a context manager that always stops it.

    The web viewer (HTTP) and the gRPC proxy both bind to 127.0.0.1 only (``--bind``).
    """

    def __init__(self, rrd: str | os.PathLike, *, web_port: int | None = None, grpc_port: int | None = None):
        self.rrd = str(rrd)
        self.web_port = web_port or free_port()
        self.grpc_port = grpc_port or free_port()
        self.proc: subprocess.Popen | None = None

    @property
    def url(self) -> str:
        return (f"http://127.0.0.1:{self.web_port}/?url="
                + quote(f"rerun+http://127.0.0.1:{self.grpc_port}/proxy", safe=""))

    def start(self, timeout: float = 30.0) -> "WebServer":
        cmd = [rerun_binary(), "--serve-web", "--bind", "127.0.0.1", "--port", str(self.grpc_port),
               "--web-viewer-port", str(self.web_port), self.rrd]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.PIPE, start_new_session=True)
        try:
            _wait_port(self.web_port, timeout, self.proc)
            _wait_port(self.grpc_port, timeout, self.proc)
        except BaseException:
            self.stop()
            raise
        return self

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        if self.proc is not None and self.proc.stderr:
            self.proc.stderr.close()

    def __enter__(self) -> "WebServer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def serve(rrd: str | os.PathLike, *, seconds: float | None = None, web_port: int | None = None,
          grpc_port: int | None = None) -> dict:
    """Serve ``rrd`` in the web viewer on localhost until Ctrl-C or ``seconds`` elapse."""
    with WebServer(rrd, web_port=web_port, grpc_port=grpc_port) as server:
        log(f"accelcal view: serving the web viewer at {server.url} (Ctrl-C to stop)")
        t0 = time.monotonic()
        try:
            while seconds is None or time.monotonic() - t0 < seconds:
                if server.proc.poll() is not None:
                    raise RuntimeError(f"rerun exited with code {server.proc.returncode}")
                time.sleep(0.2)
        except KeyboardInterrupt:
            pass
        return {"url": server.url, "web_port": server.web_port, "grpc_port": server.grpc_port,
                "served_s": round(time.monotonic() - t0, 3)}


def spawn(rrd: str | os.PathLike) -> dict:
    """Open ``rrd`` in the native viewer (detached; needs a display)."""
    proc = subprocess.Popen([rerun_binary(), str(rrd)], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    return {"viewer_pid": proc.pid}
