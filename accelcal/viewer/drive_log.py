"""Log one drive to a Rerun recording: the 3D scene and every sensor/truth series.

Entity layout (under an optional ``root`` prefix, e.g. ``/worst_cell`` in a sweep recording)::

    world/                     ViewCoordinates RIGHT_HAND_Z_UP (the drive's world frame, z up)
    world/road/lanes           LineStrips3D, static: meta["road"]["lanes"] polylines at z = 0
    world/road/surface         Mesh3D, static: asphalt ribbons along the lanes and the ego's path, just below z = 0
                               (below the road's height on a [road] with hills: ground_height)
    world/path                 LineStrips3D, static: the ego sensor's path (x, y, z)
    world/ego                  Transform3D on "time": translation (x, y, z), quaternion (qw..qz -> xyzw); the first
                               pose also at time 0, where the time panel opens, when the drive starts later
    world/ego/body             Boxes3D, static, in the sensor frame (x forward, y left, z up)
    world/ego/frame            Points3D, static, invisible: what the 3D view's camera tracks (see CHASE_FRAME)
    world/traffic/<id>         Transform3D on "time" from meta["traffic"]; .../body Boxes3D, static
    events                     TextLog on "time": meta["events"]
    accel/<axis>/truth|raw     Scalars on "time": f_true_<axis>, a_raw_<axis> (series "truth", "raw")
    error/<axis>/raw           a_raw_<axis> - f_true_<axis> (series "raw error")
    error/<axis>/split/<block> two-sample bars along the bottom of the error plots over the calibrator's
                               train / validation / test blocks (when the recording is given them)
    split                      StateChange on "time": "train", "validation", "test" (same blocks)
    reference/a_enc|a_kin_x    encoder-derived longitudinal acceleration vs the true kinematic one
    vehicle/speed|steer        v, steer
    sensor/temp                temp
    rate/<axis>                w_true_<axis>

Calibrated outputs go under ``accel/<axis>/cal/<model>`` and ``error/<axis>/<model>``
(see :mod:`accelcal.viewer.calibration_log`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree
import rerun as rr

from accelcal.core.drive import POSE_COLUMNS, Drive
from accelcal.core.errors import BadInput
from accelcal.core.vocab import AXES
from accelcal.viewer._series import RAW, REFERENCE, SPLIT_COLORS, TIME, TRUTH, duration_column, join, send_scalars

#: Default body of a car when the drive's metadata gives none: length, width, height in m.
DEFAULT_BODY = (4.5, 1.8, 1.5)
EGO_COLOR = (30, 120, 230)
TRAFFIC_COLOR = (120, 120, 120)
LANE_COLOR = (200, 200, 200)
PATH_COLOR = (30, 120, 230)
ROAD_COLOR = (70, 72, 78)
#: Half-widths of the asphalt ribbons (m): around the ego's path (a lane and a half each side, so
#: the car always sits on a road), around each lane polyline (half a 4 m lane: neighbouring
#: polylines' ribbons meet), and the square pad around the first pose (a drive that stands still).
PATH_HALF_WIDTH, LANE_HALF_WIDTH, PAD_HALF = 5.0, 2.0, 12.0
#: Half-size (m) of the invisible box of points the 3D view tracks (world/ego/frame). Measured with
#: the 0.41 web viewer (benchmarks/view_screenshot.py --scrub): it follows a tracked entity only if
#: the entity has geometry of its own (tracking the bare Transform3D world/ego left the camera
#: behind when scrubbing), and it keeps the eye at a distance set by that geometry's size (tracking
#: the car's own box put the eye ~5 m away with no road in view); a 40 m x 20 m frame gives a chase
#: view of the car with the road around it, and the camera stays on the car when scrubbing.
CHASE_FRAME = (20.0, 10.0, 5.0)
#: Ribbon vertices per polyline: at most this many, at least 1 m apart (a 600 s drive has 60 000 poses).
RIBBON_POINTS = 1500


@dataclass
class LoggedDrive:
    """What :func:`log_drive` wrote: entity path -> number of samples, plus what the blueprint needs."""

    root: str
    series: dict[str, int] = field(default_factory=dict)
    has_3d: bool = False
    axes: tuple[str, ...] = ()
    has_reference: bool = False
    has_vehicle: bool = False
    has_temp: bool = False
    has_rate: bool = False
    traffic: int = 0
    lanes: int = 0
    events: int = 0
    models: list[str] = field(default_factory=list)
    trained: list[str] = field(default_factory=list)
    #: (eye position, look target) of a chase camera behind the ego at the first sample
    camera: tuple | None = None
    has_speed: bool = False
    has_steer: bool = False
    has_truth: bool = False
    road: bool = False
    #: view origin (relative to root) -> fixed y range (lo, hi), see accelcal.viewer._series.robust_range
    ranges: dict = field(default_factory=dict)
    #: the calibrator's blocks shown on the time plots: name -> (t_start, t_end) s
    spans: dict = field(default_factory=dict)
    #: training curves are on the "time" timeline as well (at their wall time), see calibration_log
    training_on_time: bool = False


def chase_camera(drive: Drive, back: float = 35.0, up: float = 15.0) -> tuple[list, list] | None:
    """Eye ``back`` m behind and ``up`` m above the ego's first pose, looking at it.

    Yaw from the quaternion (w, x, y, z): psi = atan2(2 (w z + x y), 1 - 2 (y^2 + z^2))
    (the z-y-x Tait-Bryan angles of e.g. Diebel 2006, "Representing Attitude", eq. 290).
    A fixed eye would frame the whole road network, kilometres of it, and the cars would vanish.
    """
    c = drive.columns
    if not all(k in c for k in POSE_COLUMNS):
        return None
    w, x, y, z = (float(c[k][0]) for k in ("qw", "qx", "qy", "qz"))
    psi = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    p = np.array([float(c["x"][0]), float(c["y"][0]), float(c["z"][0])])
    eye = p + np.array([-back * np.cos(psi), -back * np.sin(psi), up])
    return eye.tolist(), p.tolist()


def check_drive(drive: Drive, *, need_pose: bool = True) -> None:
    """The view's own preconditions on top of :meth:`Drive.validate` (raise :class:`BadInput`)."""
    where = str(drive.path or "drive")
    if need_pose:
        missing = [c for c in POSE_COLUMNS if c not in drive.columns]
        if missing:
            raise BadInput(f"pose column {missing[0]!r} is missing (the 3D view needs {', '.join(POSE_COLUMNS)}); "
                           "pass --no-3d to view the series only", source=where)
        q = np.stack([drive[c] for c in POSE_COLUMNS[3:]], axis=1)
        norm = np.linalg.norm(q, axis=1)
        bad = np.abs(norm - 1.0) > 1e-3
        if bad.any():
            i = int(np.argmax(bad))
            raise BadInput(f"pose quaternion (qw, qx, qy, qz) at row {i} has norm {norm[i]:.6g}, expected 1",
                           source=where, field="column qw")
    if not any(f"a_raw_{a}" in drive.columns for a in AXES):
        raise BadInput("no raw accelerometer column (a_raw_x/y/z) to show", source=where)


def _body_size(drive: Drive) -> tuple[float, float, float]:
    veh = drive.record.vehicle            # the car's geometry (None: a recording, or a bare vehicle name)
    if veh is not None:
        try:
            size = (float(veh["length"]), float(veh["width"]), float(veh.get("height", DEFAULT_BODY[2])))
            if all(np.isfinite(s) and s > 0 for s in size):
                return size
        except (KeyError, TypeError, ValueError):
            pass
    return DEFAULT_BODY


def _num_list(obj, where: str, key: str) -> np.ndarray:
    try:
        arr = np.asarray(obj, dtype=np.float64)
    except (TypeError, ValueError):
        raise BadInput(f"metadata {key} is not a list of numbers", source=where) from None
    if arr.ndim != 1:
        raise BadInput(f"metadata {key} is not a flat list of numbers (shape {arr.shape})", source=where)
    return arr


def _lanes(meta: dict, where: str) -> list[tuple[str, np.ndarray]]:
    road = meta.get("road")
    if road is None:
        return []
    lanes = road.get("lanes") if isinstance(road, dict) else None
    if not isinstance(lanes, list):
        raise BadInput("metadata 'road' has no list 'lanes'", source=where)
    out = []
    for i, lane in enumerate(lanes):
        try:
            pts = np.asarray(lane["points"], dtype=np.float64)
        except (KeyError, TypeError, ValueError):
            raise BadInput(f"metadata road.lanes[{i}].points is not a list of [x, y] pairs", source=where) from None
        if pts.ndim != 2 or pts.shape[1] not in (2, 3) or len(pts) < 2 or not np.isfinite(pts).all():
            raise BadInput(f"metadata road.lanes[{i}].points has shape {pts.shape}; expected (>=2, 2) finite",
                           source=where)
        if pts.shape[1] == 2:
            pts = np.column_stack([pts, np.zeros(len(pts))])
        out.append((str(lane.get("id", i)), pts))
    return out


def _traffic(meta: dict, where: str) -> tuple[np.ndarray, list[dict]]:
    """Traffic tracks, each with its own times: a vehicle present from traffic.t[start] on."""
    tr = meta.get("traffic")
    if tr is None:
        return np.zeros(0), []
    if not isinstance(tr, dict) or not isinstance(tr.get("vehicles"), list):
        raise BadInput("metadata 'traffic' must be {'t': [...], 'vehicles': [...]}", source=where)
    t = _num_list(tr.get("t", []), where, "traffic.t")
    vehicles = []
    for i, v in enumerate(tr["vehicles"]):
        if not isinstance(v, dict):
            raise BadInput(f"metadata traffic.vehicles[{i}] is not an object", source=where)
        cols = {k: _num_list(v.get(k, []), where, f"traffic.vehicles[{i}].{k}") for k in ("x", "y", "heading")}
        start = v.get("start", 0)
        if isinstance(start, bool) or not isinstance(start, int) or start < 0:
            raise BadInput(f"metadata traffic.vehicles[{i}].start is {start!r}, expected an index >= 0", source=where)
        for k, c in cols.items():
            if start + len(c) > len(t) or len(c) != len(cols["x"]):
                raise BadInput(f"metadata traffic.vehicles[{i}].{k} has {len(c)} values from index {start}; "
                               f"traffic.t has {len(t)}", source=where)
        try:
            size = (float(v.get("length", DEFAULT_BODY[0])), float(v.get("width", DEFAULT_BODY[1])),
                    float(v.get("height", DEFAULT_BODY[2])))
        except (TypeError, ValueError):
            raise BadInput(f"metadata traffic.vehicles[{i}] length/width is not a number", source=where) from None
        vehicles.append({"id": v.get("id", i), "size": size, "t": t[start:start + len(cols["x"])], **cols})
    return t, vehicles


def _events(meta: dict, where: str) -> list[dict]:
    ev = meta.get("events")
    if ev is None:
        return []
    if not isinstance(ev, list):
        raise BadInput("metadata 'events' is not a list", source=where)
    out = []
    for i, e in enumerate(ev):
        if not isinstance(e, dict) or not isinstance(e.get("t"), (int, float)):
            raise BadInput(f"metadata events[{i}] has no numeric 't'", source=where)
        out.append(e)
    return out


def _heading_quats(heading: np.ndarray) -> np.ndarray:
    """Rotation about world z by ``heading`` as xyzw quaternions (Rerun's order)."""
    h = 0.5 * heading
    return np.column_stack([np.zeros_like(h), np.zeros_like(h), np.sin(h), np.cos(h)])


def _ribbon(xy: np.ndarray, half: float, z: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray] | None:
    """A strip ``half`` m either side of a polyline at its heights ``z`` (0 when None):
    (vertices (2m, 3), triangles (2m - 2, 3))."""
    xy = np.asarray(xy, dtype=np.float64)[:, :2]
    step = np.r_[0.0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]
    if step[-1] < 1.0:
        return None
    spacing = max(1.0, step[-1] / RIBBON_POINTS)
    keep = np.unique(np.r_[np.searchsorted(step, np.arange(0.0, step[-1], spacing)), len(xy) - 1])
    p = xy[keep]
    tangent = np.gradient(p, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])
    m = len(p)
    verts = np.empty((2 * m, 3))
    verts[0::2, :2], verts[1::2, :2] = p + half * normal, p - half * normal
    verts[:, 2] = -0.03  # under the lane lines, above nothing
    if z is not None:
        verts[0::2, 2] += z[keep]
        verts[1::2, 2] += z[keep]
    k = np.arange(m - 1)
    tris = np.concatenate([np.column_stack([2 * k, 2 * k + 1, 2 * k + 2]),
                           np.column_stack([2 * k + 1, 2 * k + 3, 2 * k + 2])])
    return verts, tris


def ground_height(drive: Drive):
    """The road's height under the drive as a function of (x, y) points, or None on a level road.

    A drive over a ``[road]`` with hills (its ``grade`` column) climbs: the road under it is the
    sensor's height less its height at the start (where the road's elevation is 0), and any other
    point (a lane line) takes the height of the nearest point of the path."""
    c = drive.columns
    if "grade" not in c or not np.any(np.asarray(c["grade"]) != 0):
        return None
    xy = np.column_stack([c["x"], c["y"]])
    h = np.asarray(c["z"], dtype=np.float64) - float(c["z"][0])
    tree = cKDTree(xy)
    return lambda pts: h[tree.query(np.asarray(pts, dtype=np.float64)[:, :2])[1]]


def road_surface(drive: Drive, lanes: list[tuple[str, np.ndarray]], ground=None) -> tuple[np.ndarray, np.ndarray]:
    """One mesh of asphalt: ribbons along every lane polyline and the ego's path, and a pad at the start;
    at the road's heights when ``ground`` (:func:`ground_height`) is given."""
    c = drive.columns
    x0, y0 = float(c["x"][0]), float(c["y"][0])
    parts = [(np.array([[x0 - PAD_HALF, y0 - PAD_HALF, -0.03], [x0 + PAD_HALF, y0 - PAD_HALF, -0.03],
                        [x0 + PAD_HALF, y0 + PAD_HALF, -0.03], [x0 - PAD_HALF, y0 + PAD_HALF, -0.03]]),
              np.array([[0, 1, 2], [0, 2, 3]]))]
    for pts, half in [(np.column_stack([c["x"], c["y"]]), PATH_HALF_WIDTH)] + [(p, LANE_HALF_WIDTH) for _, p in lanes]:
        r = _ribbon(pts, half, None if ground is None else ground(pts))
        if r is not None:
            parts.append(r)
    verts, tris, base = [], [], 0
    for v, t in parts:
        verts.append(v)
        tris.append(t + base)
        base += len(v)
    return np.concatenate(verts), np.concatenate(tris).astype(np.uint32)


def log_split(rec: rr.RecordingStream, info: "LoggedDrive", spans: dict) -> None:
    """Mark the calibrator's blocks: a StateChange lane (``split``, coloured like the bars) and a bar
    along the bottom of every error plot per block (their y ranges come from ``info.ranges``)."""
    spans = {k: v for k, v in spans.items() if v is not None}
    if not spans:
        return
    root = info.root
    starts = sorted((float(a), name) for name, (a, b) in spans.items())
    rec.send_columns(join(root, "split"), indexes=[duration_column([a for a, _ in starts])],
                     columns=rr.StateChange.columns(state=[n for _, n in starts]))
    names = [n for n in SPLIT_COLORS if n in spans]
    rec.log(join(root, "split"), rr.StateConfiguration(values=names, labels=[f"{n} block" for n in names],
                                                       colors=[SPLIT_COLORS[n] for n in names]), static=True)
    info.series[join(root, "split")] = len(starts)
    for origin, (lo, hi) in info.ranges.items():
        # the error plots only: the specific-force plots sit under the blocks' own lane already,
        # and three more legend entries there would cover the curves
        if not origin.startswith("error/"):
            continue
        y = lo + 0.04 * (hi - lo)
        for name, (a, b) in spans.items():
            path = join(root, origin, "split", name)
            info.series[path] = send_scalars(rec, path, duration_column([a, b]), np.array([y, y]),
                                             name=f"{name} block", color=SPLIT_COLORS.get(name))
            rec.log(path, rr.SeriesLines(widths=6.0), static=True)
    info.spans = dict(spans)


def log_drive(rec: rr.RecordingStream, drive: Drive, *, root: str = "", show_3d: bool = True) -> LoggedDrive:
    """Log ``drive`` into ``rec`` (columnar, on the drive's own "time" timeline).

    ``root`` prefixes every entity path; ``show_3d=False`` skips the scene (for recordings
    without pose). Raises :class:`BadInput` for a drive the view cannot show.
    """
    where = str(drive.path or "drive")
    check_drive(drive, need_pose=show_3d)
    info = LoggedDrive(root=root)
    cols = drive.columns
    idx = duration_column(drive.t)

    def series(path, values, name, color=None):
        info.series[path] = send_scalars(rec, path, idx, values, name=name, color=color)

    if show_3d:
        info.has_3d = True
        rec.log(join(root, "world"), rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        lanes = _lanes(drive.meta, where)
        ground = ground_height(drive)
        if ground is not None:      # lane lines over the hills, not through them
            lanes = [(n, np.column_stack([p[:, :2], ground(p)])) for n, p in lanes]
        if lanes:
            rec.log(join(root, "world/road/lanes"),
                    rr.LineStrips3D([p for _, p in lanes], labels=[n for n, _ in lanes], show_labels=False,
                                    colors=[LANE_COLOR] * len(lanes), radii=0.08), static=True)
        info.lanes = len(lanes)
        verts, tris = road_surface(drive, lanes, ground)
        rec.log(join(root, "world/road/surface"),
                rr.Mesh3D(vertex_positions=verts, triangle_indices=tris, vertex_normals=np.tile([0.0, 0.0, 1.0],
                                                                                                  (len(verts), 1)),
                          albedo_factor=ROAD_COLOR), static=True)
        info.road = True
        pos = np.column_stack([cols["x"], cols["y"], cols["z"]])
        rec.log(join(root, "world/path"), rr.LineStrips3D([pos], colors=[PATH_COLOR], radii=0.05), static=True)
        quat_xyzw = np.column_stack([cols["qx"], cols["qy"], cols["qz"], cols["qw"]])
        ego_idx = idx
        if drive.t[0] > 0:
            # the time panel opens at 0; without a pose there the ego is not drawn until one scrubs
            ego_idx = duration_column(np.r_[0.0, drive.t])
            pos, quat_xyzw = np.vstack([pos[:1], pos]), np.vstack([quat_xyzw[:1], quat_xyzw])
        rec.send_columns(join(root, "world/ego"), indexes=[ego_idx],
                         columns=rr.Transform3D.columns(translation=pos, quaternion=quat_xyzw))
        info.series[join(root, "world/ego")] = drive.n
        length, width, height = _body_size(drive)
        rec.log(join(root, "world/ego/body"),
                rr.Boxes3D(half_sizes=[[length / 2, width / 2, height / 2]], colors=[EGO_COLOR],
                           fill_mode=rr.components.FillMode.Solid, labels=["ego"]), static=True)
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * CHASE_FRAME
        rec.log(join(root, "world/ego/frame"), rr.Points3D(corners, radii=0.001, colors=[(0, 0, 0, 0)] * 8),
                static=True)
        t_tr, vehicles = _traffic(drive.meta, where)
        dt_tr = float(np.median(np.diff(t_tr))) if len(t_tr) > 1 else 0.1
        for v in vehicles:
            ok = np.isfinite(v["x"]) & np.isfinite(v["y"]) & np.isfinite(v["heading"]) & np.isfinite(v["t"])
            if not ok.any():
                continue
            path = join(root, f"world/traffic/{v['id']}")
            l, w, h = v["size"]
            tv = v["t"][ok]
            trans = np.column_stack([v["x"][ok], v["y"][ok], np.full(ok.sum(), h / 2)])
            rec.send_columns(path, indexes=[duration_column(tv)],
                             columns=rr.Transform3D.columns(translation=trans,
                                                            quaternion=_heading_quats(v["heading"][ok])))
            # the box exists only while the vehicle is on the road: it appears at its first sample
            # (not static, or it would sit at the origin before) and is cleared after its last
            rec.set_time(TIME, duration=np.timedelta64(int(round(tv[0] * 1e9)), "ns"))
            rec.log(join(path, "body"), rr.Boxes3D(half_sizes=[[l / 2, w / 2, h / 2]], colors=[TRAFFIC_COLOR],
                                                   labels=[f"vehicle {v['id']}"], show_labels=False,
                                                   fill_mode=rr.components.FillMode.Solid))
            if v["t"][-1] < t_tr[-1]:
                rec.set_time(TIME, duration=np.timedelta64(int(round((tv[-1] + dt_tr) * 1e9)), "ns"))
                rec.log(path, rr.Clear(recursive=True))
            rec.reset_time()
            info.series[path] = int(ok.sum())
            info.traffic += 1
        events = _events(drive.meta, where)
        if events:
            texts = [f"{e.get('kind', 'event')}" + "".join(f" {k}={e[k]}" for k in sorted(e) if k not in ("t", "kind"))
                     for e in events]
            levels = ["ERROR" if e.get("kind") == "crash" else "INFO" for e in events]
            rec.send_columns(join(root, "events"), indexes=[duration_column([e["t"] for e in events])],
                             columns=rr.TextLog.columns(text=texts, level=levels))
            info.events = len(events)

    for a in AXES:
        truth, raw = f"f_true_{a}", f"a_raw_{a}"
        if raw not in cols:
            continue
        info.axes += (a,)
        if truth in cols:
            info.has_truth = True
            series(join(root, f"accel/{a}/truth"), cols[truth], "truth", TRUTH)
        series(join(root, f"accel/{a}/raw"), cols[raw], "raw", RAW)
        if truth in cols:
            series(join(root, f"error/{a}/raw"), cols[raw] - cols[truth], "raw error", RAW)
    if "a_enc" in cols:
        info.has_reference = True
        series(join(root, "reference/a_enc"), cols["a_enc"], "encoder", REFERENCE)
        if "a_kin_x" in cols:
            series(join(root, "reference/a_kin_x"), cols["a_kin_x"], "truth", TRUTH)
    for col, path, name, flag in (("v", "vehicle/speed", "speed", "has_speed"),
                                  ("steer", "vehicle/steer", "steering", "has_steer")):
        if col in cols:
            info.has_vehicle = True
            setattr(info, flag, True)
            series(join(root, path), cols[col], name)
    if "temp" in cols:
        info.has_temp = True
        series(join(root, "sensor/temp"), cols["temp"], "temperature")
    for a in AXES:
        if f"w_true_{a}" in cols:
            info.has_rate = True
            series(join(root, f"rate/{a}"), cols[f"w_true_{a}"], f"w_{a}")
    return info


def missing_parts(drive: Drive, *, show_3d: bool = True) -> list[str]:
    """What a view of ``drive`` leaves out and why, one phrase each (for one stderr line)."""
    c = drive.columns
    out = []
    if show_3d and not all(k in c for k in POSE_COLUMNS):
        out.append("no pose (x, y, z, qw..qz): no 3D scene")
    if not any(f"f_true_{a}" in c for a in AXES):
        out.append("no truth (f_true_*): no error plots")
    if "a_enc" not in c:
        out.append("no a_enc: no encoder reference plot")
    if "v" not in c and "steer" not in c:
        out.append("no v/steer: no vehicle plots")
    if "temp" not in c:
        out.append("no temp: no temperature plot")
    return out
