"""Where a network is worth it: a ladder of one sensor term, LM against the closed-form ``fir`` on
independent test drives, rung by rung, and the crossover where LM's advantage is real.

A ladder spec (``sweeps/NAME.toml`` with ``kind = "ladder"``, :func:`load_ladder`) names a part
(a sensor preset plus ``base`` overrides), the key it climbs (``vary``: a dotted sensor key such as
``scale.quadratic_pct_fs``, or ``drive.temp_swing_c``, the temperature span of every drive) and its
rungs. Per rung and seed ``s`` (unit seed ``s``, one unit per seed): the training drives
(``train``: one power-up each, drive seeds ``10 s + i``) and one independent test drive (``test``,
drive seed ``10 s + 5``, another power-up, a scenario none of the training drives is), as
``benchmarks/drive_offsets.py``; LM (the residual network with ``hidden`` units) and ``fir`` (least
squares on the same inputs) trained from the same start, with one offset per training power-up
(:mod:`accelcal.calib.drive_offsets`), scored offline against ``f_band``.

Per rung the report gives LM/fir (per seed: the mean over ``axes`` of LM's test RMSE over fir's)
with its 95 % CI over the seeds (Student t, :func:`accelcal.evaluate.stats.summarize`), LM's wins,
and the **nonlinear room** of the test drive (:func:`nonlinear_room`): the RMS of the part of the
unit's deterministic error that no affine calibration in the three raw axes (and the temperature,
when the features read it) can absorb, over the RMS of the white noise at the output, on
``ratio_axis`` (x by default). A ladder runs on one preset (the spec's ``sensor``) or several
(``presets``: :func:`resolve_presets`, ``all`` = :func:`nonlinear_presets`), each summarized on its
own (``by_preset``, :func:`summarize_preset`). The **crossover** of a preset is corrected for
testing every rung (:mod:`accelcal.evaluate.ladder_stats`): per rung a one-sided paired p for
LM/fir < 1, Holm's step-down over the rungs, and the crossover is the lowest rung from which every
rung up to the top is rejected (None when the top rung is not); beside it the **trend** verdict, and
per rung whether it lies outside the preset's datasheet (:func:`accelcal.evaluate.datasheet.rung_outside`).
"""
from __future__ import annotations

import json
import math
import tomllib
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
from scipy import signal

from accelcal.calib.api import calibrate
from accelcal.calib.features import check_part, resolve
from accelcal.core import resources
from accelcal.core.resources import LADDER_KIND as KIND, is_ladder
from accelcal.core.atomic import atomic_path, write_text
from accelcal.core.cache import Cache
from accelcal.core.errors import BadInput, did_you_mean
from accelcal.core.progress import progress
from accelcal.core.vocab import TRUTH_MODES
from accelcal.evaluate.datasheet import datasheet_range, rung_outside
from accelcal.evaluate.ladder_plot import ladder_figure
from accelcal.evaluate.ladder_report import crossover_line, report_markdown  # noqa: F401 (the report, re-exported)
from accelcal.evaluate.ladder_stats import corrected_crossover, holm, paired_p_less, trend
from accelcal.evaluate.pool import WorkerPool
from accelcal.evaluate.stats import summarize as stat
from accelcal.sim.pipeline import DEFAULT_TEMPERATURE, TemperatureProfile, generate_drive
from accelcal.sim.sensor import chain, spec_file
from accelcal.sim.sensor.unit import SensorUnit
_KEYS = {"kind", "name", "about", "sensor", "base", "vary", "rungs", "train", "test", "seeds", "first_seed",
         "hidden", "features", "axes", "truth", "duration", "temperature", "ratio_axis"}
#: the temperature profile keys a ladder's [temperature] table may set (the drives' warm-up)
_PROFILE = ("start_c", "tau_s", "start_spread_c", "rise_spread", "tau_spread")


@dataclass(frozen=True)
class LadderSpec:
    """A validated ladder (module docstring). Trusted once built by :func:`load_ladder`."""

    name: str
    source: str
    sensor: str
    vary: str
    rungs: tuple[float, ...]
    train: tuple[str, ...] = ("highway", "slalom", "accel-brake")
    test: str = "u-turn"
    seeds: int = 10
    first_seed: int = 0
    hidden: tuple[int, ...] = (5,)
    features: str = "taps"
    axes: str = "xy"
    truth: str = "kinematic"
    duration: float | None = None
    base: dict = field(default_factory=dict)
    temperature: dict = field(default_factory=dict)
    ratio_axis: str = "x"
    about: str = ""
    #: sensor spec overrides of every rung of every preset (``ladder --set``, :func:`with_overrides`), on top
    #: of ``base``; not a key of the spec file
    sensor_overrides: dict = field(default_factory=dict)

    @property
    def temperature_input(self) -> bool:
        return resolve(self.features, tuple(self.axes)).temperature

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


def shipped_ladders() -> dict[str, Path]:
    """``{name: path}`` of the ladders shipped in ``sweeps/`` (a checkout or a wheel alike)."""
    return {k: p for k, p in resources.presets("sweep").items() if is_ladder(p)}


def resolve_ladder(name_or_path: str) -> Path:
    p = Path(name_or_path)
    if p.exists():
        return p
    shipped = shipped_ladders()
    stem = p.stem if p.suffix == ".toml" else str(name_or_path)
    if stem in shipped:
        return shipped[stem]
    raise BadInput(f"no ladder {str(name_or_path)!r}{did_you_mean(stem, list(shipped))} (shipped: "
                   f"{', '.join(shipped)}; or give a path to a .toml file)", field="SPEC")


def load_ladder(name_or_path: str, *, seeds: int | None = None) -> LadderSpec:
    """Read and validate a ladder spec (a shipped name or a path); BadInput names the file and key.
    ``seeds`` overrides the file's number of seeds."""
    path = resolve_ladder(name_or_path)
    where = str(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise BadInput(f"not valid TOML ({exc})", source=where) from None

    def bad(key, msg):
        return BadInput(msg, source=where, field=f"key {key!r}")

    for k in raw:
        if k not in _KEYS:
            raise bad(k, f"unknown key (allowed: {', '.join(sorted(_KEYS))})")
    if raw.get("kind") != KIND:
        raise bad("kind", f"must be {KIND!r} for a ladder, got {raw.get('kind')!r}")
    for k in ("name", "sensor", "vary", "rungs"):
        if k not in raw:
            raise bad(k, "is required")
    kw: dict = {}
    for k in ("name", "sensor", "vary", "test", "features", "axes", "truth", "ratio_axis", "about"):
        if k in raw:
            if not isinstance(raw[k], str) or not raw[k]:
                raise bad(k, f"must be a non-empty string, got {raw[k]!r}")
            kw[k] = raw[k]
    rungs = raw["rungs"]
    if (not isinstance(rungs, list) or len(rungs) < 2
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) for v in rungs)):
        raise bad("rungs", f"must be a list of at least two numbers, got {rungs!r}")
    if sorted(rungs) != list(rungs) or len(set(rungs)) != len(rungs):
        raise bad("rungs", f"must be strictly increasing, got {rungs!r}")
    kw["rungs"] = tuple(float(v) for v in rungs)
    if "train" in raw:
        t = raw["train"]
        if not isinstance(t, list) or not t or not all(isinstance(s, str) and s for s in t):
            raise bad("train", f"must be a list of scenario names, got {t!r}")
        kw["train"] = tuple(t)
    for k, lo in (("seeds", 2), ("first_seed", 0)):
        if k in raw:
            v = raw[k]
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise bad(k, f"must be an integer >= {lo}, got {v!r}")
            kw[k] = v
    if seeds is not None:
        if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 2:
            raise BadInput(f"must be an integer >= 2 (a CI needs two seeds), got {seeds!r}", field="--seeds")
        kw["seeds"] = seeds
    if "hidden" in raw:
        h = raw["hidden"]
        h = [h] if isinstance(h, int) and not isinstance(h, bool) else h
        if not isinstance(h, list) or not h or any(isinstance(x, bool) or not isinstance(x, int) or x < 1 for x in h):
            raise bad("hidden", f"must be a positive integer or a list of them, got {raw['hidden']!r}")
        kw["hidden"] = tuple(h)
    if "duration" in raw:
        d = raw["duration"]
        if isinstance(d, bool) or not isinstance(d, (int, float)) or not d > 0:
            raise bad("duration", f"must be a positive number of seconds, got {d!r}")
        kw["duration"] = float(d)
    axes = kw.get("axes", "xy")
    if any(a not in "xyz" for a in axes) or len(set(axes)) != len(axes):
        raise bad("axes", f"must be letters of 'xyz', each once, got {axes!r}")
    if kw.get("ratio_axis", "x") not in ("x", "y", "z"):
        raise bad("ratio_axis", f"must be x, y or z, got {kw['ratio_axis']!r}")
    if kw.get("truth", "kinematic") not in TRUTH_MODES:
        raise bad("truth", f"must be one of {', '.join(TRUTH_MODES)}, got {kw['truth']!r}")
    for k in ("base", "temperature"):
        if k in raw and not isinstance(raw[k], dict):
            raise bad(k, f"must be a table, got {raw[k]!r}")
    kw["base"] = dict(raw.get("base", {}))
    temp = dict(raw.get("temperature", {}))
    for k, v in temp.items():
        if k not in _PROFILE:
            raise bad(f"temperature.{k}", f"unknown key (allowed: {', '.join(_PROFILE)})")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise bad(f"temperature.{k}", f"must be a number, got {v!r}")
    kw["temperature"] = temp
    spec = LadderSpec(source=where, **kw)
    _check_names(spec, bad)
    return spec


def _check_names(spec: LadderSpec, bad) -> None:
    """Every rung's sensor spec, the features and the profile are valid before anything is simulated."""

    if spec.vary.startswith("drive."):
        if spec.vary != "drive.temp_swing_c":
            raise bad("vary", f"the one drive key a ladder climbs is 'drive.temp_swing_c', got {spec.vary!r}")
    try:
        features = resolve(spec.features, tuple(spec.axes))
    except BadInput as exc:
        raise bad("features", str(exc)) from None
    for v in spec.rungs:
        over, prof = rung_inputs(spec, v)
        try:
            part = spec_file.load_spec(spec.sensor, over)
        except BadInput as exc:
            raise bad("base" if spec.vary.startswith("drive.") else "vary", f"rung {v:g}: {exc}") from None
        if prof is not None and not -60.0 <= prof.end_c <= 150.0:
            raise bad("rungs", f"rung {v:g} takes the drive to {prof.end_c:g} degC, outside [-60, 150]")
        try:   # the gyro's features on a part without one: refused before anything is simulated (issue 37)
            check_part(features, has_gyro=part.gyro.enabled, part=f"the {spec.sensor} preset (rung {v:g})",
                       field=None)
        except BadInput as exc:
            raise bad("features", str(exc)) from None


def rung_inputs(spec: LadderSpec, value: float):
    """(sensor overrides, TemperatureProfile or None) of one rung."""

    over = {**spec.base, **spec.sensor_overrides}
    prof = None
    if spec.temperature or spec.vary.startswith("drive."):
        t = {**{k: getattr(DEFAULT_TEMPERATURE, k) for k in _PROFILE}, **spec.temperature}
        prof = TemperatureProfile(**{k: float(v) for k, v in t.items()},
                                  end_c=float(t["start_c"]) + (value if spec.vary == "drive.temp_swing_c"
                                                               else DEFAULT_TEMPERATURE.end_c - DEFAULT_TEMPERATURE.start_c))
    if not spec.vary.startswith("drive."):
        over[spec.vary] = value
    return over, prof


def check_collisions(spec: LadderSpec, overrides: dict) -> None:
    """A ``--set`` key the ladder sets itself (the climbed ``vary`` key on every rung, a ``[base]`` key of
    its file) is refused, naming it: the rungs would overwrite it, or it would change the ladder's own part."""
    for key in overrides:
        if key == spec.vary:
            raise BadInput(f"{key!r} is the key this ladder climbs (vary in {spec.source}): its rungs set it",
                           field="--set")
        if key in spec.base:
            raise BadInput(f"{key!r} is set by this ladder's [base] ({spec.source}): change it there", field="--set")


def with_overrides(spec: LadderSpec, overrides: dict, presets: tuple[str, ...]) -> LadderSpec:
    """``spec`` with ``overrides`` on every rung (:func:`check_collisions` first), every rung of every preset
    checked with them before anything is simulated; BadInput names the preset, the rung and the key."""
    check_collisions(spec, overrides)
    if not overrides:
        return spec
    out = replace(spec, sensor_overrides=dict(overrides))
    for p in presets:
        for v in out.rungs:
            try:
                part = spec_file.load_spec(p, rung_inputs(out, v)[0])
                check_part(resolve(out.features, tuple(out.axes)), has_gyro=part.gyro.enabled,
                           part=f"the {p} preset (rung {v:g})", field=None)
            except BadInput as exc:
                raise BadInput(f"preset {p!r}, rung {v:g}: {exc}", field="--set") from None
    return out


# -- the nonlinear room -------------------------------------------------------------------------
def white_rms(unit, fs_out: float) -> np.ndarray:
    """RMS of the white noise at the output, per axis: two-sided density N at the ODR is
    ``N sqrt(fs)`` per sample, through the part's low-pass (noise gain ``sqrt(sum h_k^2)`` of its
    impulse response)."""
    spec = unit.spec
    gain = 1.0
    if spec.filter.enabled:
        sos = signal.butter(spec.filter.order, spec.filter.bandwidth_hz, fs=fs_out, output="sos")
        imp = np.zeros(8192)
        imp[0] = 1.0
        gain = float(np.sqrt(np.sum(signal.sosfilt(sos, imp) ** 2)))
    return np.asarray(unit.n2) * math.sqrt(fs_out) * gain


def nonlinear_room(drive, temperature_input: bool = False) -> dict:
    """The part of a drive's deterministic sensor error that no affine calibration can absorb.

    From the drive's own unit (``meta["sensor"]``) and band-limited truth: the noise-free output
    ``y = forward(C f_band, T)`` (:func:`accelcal.sim.sensor.chain._forward` with the die temperature
    and the hysteresis branch); per axis the least-squares fit of ``f_band`` on ``[1, y_x, y_y, y_z]``
    (and ``T`` when the calibrators read the temperature) as a calibrator fitting on the noisy output
    finds it (the white noise's variance on the regressors' diagonal); ``rms`` the RMS of its residual,
    ``white`` the white noise at the output (:func:`white_rms`), ``ratio = rms / white`` (m/s^2)."""

    unit = SensorUnit.from_dict(drive.meta["sensor"])
    f = drive.stack("f_band")
    temp = np.asarray(drive["temp_true"], dtype=float)
    dT = temp - unit.spec.temperature.reference_c
    u = unit.C @ f.T
    y = chain._forward(unit, u, dT, branch=chain.branch_of(unit, temp)).T
    cols = [np.ones(len(y)), y[:, 0], y[:, 1], y[:, 2]] + ([dT] if temperature_input else [])
    X = np.column_stack(cols)
    white = white_rms(unit, float(drive.meta["odr_hz"]))
    # A calibrator fits on the noisy output, not on this noise-free one: the expected normal equations
    # of least squares with noisy regressors carry the noise variance on the diagonal (errors in
    # variables: Fuller, *Measurement Error Models*, 1987, sec. 1.1). Without it a noise-free copy of
    # one axis leaking into another through a 1 % cross-axis term would absorb that axis's
    # nonlinearity, which no calibrator can do through 1 mg of noise.
    noise = np.zeros(X.shape[1])
    noise[1:4] = white ** 2
    A = X.T @ X + len(X) * np.diag(noise)
    beta = np.linalg.lstsq(A, X.T @ f, rcond=None)[0]
    rms = np.sqrt(np.mean((f - X @ beta) ** 2, axis=0))
    return {"rms": rms.tolist(), "white": white.tolist(),
            "ratio": [float(r / w) if w > 0 else None for r, w in zip(rms, white)]}


# -- the presets a ladder runs on -------------------------------------------------------------
def nonlinear_presets() -> tuple[str, ...]:
    """The shipped sensor presets with a nonlinear term: the scale section on and a quadratic or
    cubic term (mean or unit spread), a g^2 cross-coupling or a micro-nonlinearity not zero."""
    keys = ("quadratic_pct_fs", "quadratic_3sigma_pct_fs", "cubic_pct_fs", "cubic_3sigma_pct_fs",
            "cross_ip_ug_per_g2", "cross_ip_3sigma_ug_per_g2", "cross_io_ug_per_g2", "cross_io_3sigma_ug_per_g2",
            "micro_rms_ug")
    out = []
    for name in resources.presets("sensor"):
        sc = spec_file.load_spec(name).scale
        if sc.enabled and any(np.any(np.asarray(getattr(sc, k)) != 0) for k in keys):
            out.append(name)
    return tuple(out)


def resolve_presets(spec: LadderSpec, presets: str | None) -> tuple[str, ...]:
    """``--presets``: None, the spec's ``sensor``; ``all``, :func:`nonlinear_presets`; else a comma-
    separated list of presets (or sensor TOML paths), each checked on every rung before anything runs."""
    if presets is None:
        return (spec.sensor,)
    names = nonlinear_presets() if presets.strip() == "all" else tuple(n.strip() for n in presets.split(","))
    if not names or any(not n for n in names) or len(set(names)) != len(names):
        raise BadInput(f"must be 'all' or a comma-separated list of distinct presets, got {presets!r}",
                       field="--presets")
    for n in names:
        for v in spec.rungs:
            try:
                spec_file.load_spec(n, rung_inputs(spec, v)[0])
            except BadInput as exc:
                raise BadInput(f"preset {n!r}, rung {v:g}: {exc}", field="--presets") from None
    return names


# -- running ------------------------------------------------------------------------------------
def cell(spec: LadderSpec, value: float, s: int, cache=None) -> dict:
    """One rung and seed on ``spec.sensor``: LM and fir RMSE per axis on the test drive and its
    nonlinear room."""
    over, prof = rung_inputs(spec, value)
    kw = dict(sensor=spec.sensor, sensor_overrides=over, truth=spec.truth, unit_seed=s, duration=spec.duration,
              temperature=prof, cache=cache)
    before = torch.get_num_threads()
    torch.set_num_threads(1)      # bit-identical reductions whatever the worker count
    try:
        train = [generate_drive(sc, seed=10 * s + i, **kw) for i, sc in enumerate(spec.train)]
        test = [generate_drive(spec.test, seed=10 * s + 5, **kw)]
        rep = calibrate(train, test=test, trainers=("lm", "fir"), axes=spec.axes, features=spec.features,
                        hidden=spec.hidden, seed=s, drive_offsets=True, with_uncertainty=False)
    finally:
        torch.set_num_threads(before)
    rows = {(r["trainer"], r["axis"]): r for r in rep.rows}
    room = nonlinear_room(test[0], spec.temperature_input)
    temps = np.concatenate([np.asarray(d["temp_true"], dtype=float) for d in train + test])
    return {"sensor": spec.sensor, "rung": value, "seed": s, "room": room,
            "axes": [{"axis": a, "lm": rows["lm", a]["rmse"], "fir": rows["fir", a]["rmse"],
                      "unexcited": bool(rows["lm", a].get("unexcited"))} for a in spec.axes],
            "temp_span_c": float(np.ptp(np.asarray(test[0]["temp_true"]))),
            "temp_range_c": [float(temps.min()), float(temps.max())]}


def _cell_task(args):
    spec, value, s, cache_dir = args
    return cell(spec, value, s, Cache(cache_dir) if cache_dir else None)


def run_ladder(spec: LadderSpec, *, presets: tuple[str, ...] | None = None, workers: int = 1,
               cache_dir: str | None = None) -> dict:
    """Every preset x rung x seed (:func:`cell`; ``presets`` default the spec's ``sensor``),
    summarized (:func:`summarize`); the same numbers for any ``workers`` (each cell is seeded and runs
    torch on one thread): ``workers`` > 1 runs the cells on the campaigns' pool
    (:class:`accelcal.evaluate.pool.WorkerPool`, forked from its warm fork server)."""
    presets = tuple(presets or (spec.sensor,))
    tasks = [(replace(spec, sensor=p), v, s, cache_dir) for p in presets for v in spec.rungs
             for s in range(spec.first_seed, spec.first_seed + spec.seeds)]
    if workers <= 1:
        cells = [_cell_task(t) for t in progress(tasks, total=len(tasks), desc=f"ladder {spec.name}", unit="cell")]
    else:
        try:
            with WorkerPool(min(workers, len(tasks)), preload=(__name__,)) as pool:
                cells = list(progress(pool.map(_cell_task, tasks), total=len(tasks), desc=f"ladder {spec.name}",
                                      unit="cell"))
        except BrokenProcessPool:
            raise RuntimeError("a ladder worker process died (out of memory? a crash in native code?); rerun "
                               "with --workers 1") from None
    return summarize(spec, cells, presets)


def _rung_row(spec: LadderSpec, sensor: str, v: float, mine: list[dict], j: int) -> dict:
    per_seed, wins, rows = [], 0, 0
    for c in mine:
        keep = [a for a in c["axes"] if not a["unexcited"] and a["fir"]]
        if keep:
            per_seed.append(float(np.mean([a["lm"] / a["fir"] for a in keep])))
        wins += sum(a["lm"] < a["fir"] for a in keep)
        rows += len(keep)
    st = stat(per_seed)
    half = st["ci95"]
    ratio = [c["room"]["ratio"][j] for c in mine if c["room"]["ratio"][j] is not None]
    temps = [c["temp_range_c"] for c in mine if c.get("temp_range_c")]
    ds = rung_outside(sensor, rung_inputs(spec, v)[0], spec.vary,
                      (min(t[0] for t in temps), max(t[1] for t in temps)) if temps else None)
    test = paired_p_less(per_seed)
    return {"rung": v, "room": float(np.mean(ratio)) if ratio else None,
            "room_range": [float(min(ratio)), float(max(ratio))] if ratio else None,
            "lm_over_fir": st["mean"], "ci95": None if half is None else [st["mean"] - half, st["mean"] + half],
            "per_seed": per_seed, "wins": int(wins), "rows": int(rows),
            "lm_rmse": float(np.mean([a["lm"] for c in mine for a in c["axes"]])),
            "fir_rmse": float(np.mean([a["fir"] for c in mine for a in c["axes"]])),
            "temp_span_c": float(np.mean([c["temp_span_c"] for c in mine])),
            "log_mean": test["log_mean"], "log_ci95": test["log_ci95"], "p": test["p"],
            "p_wilcoxon": test["p_wilcoxon"], "outside_datasheet": ds["outside"], "datasheet": ds}


def summarize_preset(spec: LadderSpec, sensor: str, cells: list[dict]) -> dict:
    """One preset's rungs (:func:`_rung_row`: LM/fir per seed as the mean over the excited axes, its 95 %
    CI, wins, the room on ``ratio_axis``, the one-sided p and the datasheet flag), Holm over them, the
    corrected crossover and the trend (:mod:`accelcal.evaluate.ladder_stats`), and the uncorrected
    first rung whose CI lies below 1 (``first_ci_below_1``, the crossover before issue 37)."""
    j = "xyz".index(spec.ratio_axis)
    rungs = [_rung_row(spec, sensor, v, [c for c in cells if c["rung"] == v], j) for v in spec.rungs]
    h = holm([r["p"] for r in rungs])
    for r, rej, adj, thr in zip(rungs, h["reject"], h["p_adjusted"], h["thresholds"]):
        r.update(holm_reject=rej, p_holm=adj, holm_threshold=thr)
    k = corrected_crossover(h["reject"])
    below = [r for r in rungs if r["ci95"] is not None and r["ci95"][1] < 1.0]

    def brief(r):
        return None if r is None else {x: r[x] for x in ("rung", "room", "lm_over_fir", "ci95", "p", "p_holm",
                                                          "outside_datasheet")}
    ds = datasheet_range(sensor)
    tr = trend([r["rung"] for r in rungs], [[math.log(x) for x in r["per_seed"] if x > 0] for r in rungs])
    return {"sensor": sensor, "rungs": rungs, "crossover": brief(None if k is None else rungs[k]),
            "first_ci_below_1": brief(below[0] if below else None),
            "holm": {"alpha": h["alpha"], "m": h["m"], "rejected": [r["rung"] for r in rungs if r["holm_reject"]]},
            "trend": tr, "datasheet": {"nonlinearity_pct_fs": ds.nonlinearity_pct_fs, "basis": ds.basis,
                                       "source": ds.source, "operating_c": ds.operating_c}}


def summarize(spec: LadderSpec, cells: list[dict], presets: tuple[str, ...] | None = None) -> dict:
    """Every preset's :func:`summarize_preset` (``by_preset``, in ``presets``' order; a cell without
    ``sensor`` is the spec's part) and the cells."""
    presets = tuple(presets or dict.fromkeys(c.get("sensor", spec.sensor) for c in cells))
    by = {p: summarize_preset(spec, p, [c for c in cells if c.get("sensor", spec.sensor) == p]) for p in presets}
    return {"ladder": spec.name, "spec": spec.to_dict(), "sensor_overrides": dict(spec.sensor_overrides),
            "presets": list(presets), "by_preset": by, "cells": cells}


def plot_ladder(result: dict, path) -> None:
    """:func:`ladder_figure` written to ``path`` (atomic)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = ladder_figure(result)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)


def write_outputs(result: dict, out: Path) -> dict:
    """``ladder.json``, ``ladder.md`` and ``ladder.png`` in ``out`` (atomic writes)."""
    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": out / "ladder.json", "report": out / "ladder.md", "plot": out / "ladder.png"}
    write_text(paths["json"], json.dumps(result, indent=1, sort_keys=True) + "\n")
    write_text(paths["report"], report_markdown(result))
    plot_ladder(result, paths["plot"])
    return {k: str(v) for k, v in paths.items()}
