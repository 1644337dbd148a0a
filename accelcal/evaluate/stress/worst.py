"""The finished cells of a sweep and its worst one, for a person to look at (``accelcal view DIR``).

:func:`load_results` reads ``DIR/results.jsonl`` (the format: :mod:`.store`) more leniently
than the sweep itself does, so that a hand-made or half-written store still opens: ids may be
strings or integers and a repeated cell is taken from its later line. :func:`pick_worst` scores
the cells, and :func:`worst_cell` brings back the worst cell's drive and trained model, so the
Rerun view (:mod:`accelcal.viewer`) receives them as data and simulates nothing itself.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

from accelcal.calib.api import calibrate
from accelcal.calib.report import NEGLIGIBLE
from accelcal.core.cache import Cache
from accelcal.core.drive import Drive
from accelcal.core.errors import BadInput
from accelcal.core.progress import log
from accelcal.core.vocab import AXES
from accelcal.evaluate.stress.calib_eval import split_params
from accelcal.evaluate.stress.store import RESULTS_FILE, spec_of_folder
from accelcal.sim.pipeline import generate_drive

#: How the worst cell is picked (``accelcal view --worst-by``); see :meth:`FinishedCell.score`.
WORST_BY = ("reduction_pct", "rmse", "excess")


def _num(v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return math.nan
    return float(v)


@dataclass
class FinishedCell:
    """One line of ``results.jsonl``: a cell that ran to the end, well or not."""

    index: int                    # position in reading order (see _sort_key): the view's "cell" timeline
    id: object                    # the store's cell id (str or int)
    status: str                   # "ok" or "failed"
    record: dict
    rows: dict[str, dict] = field(default_factory=dict)   # axis -> metrics

    def get(self, key, default=None):
        return self.record.get(key, default)

    def label(self) -> str:
        r = self.record
        return (f"cell {self.id}: scenario={r.get('scenario')} sensor={r.get('sensor')} seed={r.get('seed')} "
                f"trainer={r.get('trainer')} protocol={r.get('protocol')}")

    def score(self, by: str) -> float:
        """Badness of the cell (higher = worse); NaN when it cannot be scored.

        ``reduction_pct``: the smallest RMSE reduction over its axes (negated); ``rmse``: the
        largest calibrated RMSE; ``excess``: the largest ``rmse / floor_filtered`` (how far the
        calibrator is from the best linear filter given the true unit parameters,
        :mod:`accelcal.evaluate.oracle`).
        """
        vals = []
        for row in self.rows.values():
            if by == "reduction_pct":
                vals.append(-_num(row.get("reduction_pct")))
            elif by == "rmse":
                vals.append(_num(row.get("rmse")))
            elif by == "excess":
                o = _num(row.get("floor_filtered"))
                vals.append(_num(row.get("rmse")) / o if o > NEGLIGIBLE else math.nan)
            else:
                raise BadInput(f"--worst-by is {by!r}, expected one of {', '.join(WORST_BY)}", field="--worst-by")
        vals = [v for v in vals if math.isfinite(v)]
        return max(vals) if vals else math.nan


def _sortable(v):
    n = _num(v)
    return (0, n, "") if math.isfinite(n) else (1, 0.0, str(v))


def _sort_key(cell: FinishedCell):
    """Cells in a reading order: scenario, sensor, swept values (numerically), seed, trainer, protocol.

    Store ids are content hashes, so sorting by id would scatter neighbouring cells; this order
    puts a swept term's values next to each other, which is what scrubbing the view's timeline shows.
    """
    r = cell.record
    params = tuple((k, _sortable(v)) for k, v in sorted((r.get("params") or {}).items()))
    return (str(r.get("scenario")), str(r.get("label") or r.get("sensor")), params, _sortable(r.get("seed")),
            str(r.get("trainer")), str(r.get("protocol")), _sortable(cell.id))


def load_results(directory: str | Path) -> list[FinishedCell]:
    """Read and validate DIR/results.jsonl; raise :class:`BadInput` naming file, line and key."""
    directory = Path(directory)
    path = directory / RESULTS_FILE
    if not directory.is_dir():
        raise BadInput("is not a folder (expected a stress sweep output folder)", source=str(directory))
    if not path.exists():
        raise BadInput("no results.jsonl: not a stress sweep output folder (run `accelcal stress --out DIR`)",
                       source=str(directory))
    by_id: dict = {}
    pieces = path.read_bytes().split(b"\n")
    if pieces[-1].strip():  # the store's own rule: an unterminated last line is a torn write, ignored
        log(f"accelcal view: {path}: ignoring the unterminated last line (a write cut short)")
    for lineno, raw in enumerate(pieces[:-1], 1):
        line = raw.decode("utf-8", errors="replace")
        if not line.strip():
            continue
        where = f"{path}:{lineno}"
        try:
            rec = json.loads(line)
        except ValueError as exc:
            raise BadInput(f"line is not valid JSON ({exc})", source=where) from None
        if not isinstance(rec, dict):
            raise BadInput("line is not a JSON object", source=where)
        cid = rec.get("cell")
        if not isinstance(cid, (str, int)) or isinstance(cid, bool):
            raise BadInput(f"key 'cell' is {cid!r}, expected a string or integer id", source=where)
        status = rec.get("status")
        if status not in ("ok", "failed"):
            raise BadInput(f"key 'status' is {status!r}, expected 'ok' or 'failed'", source=where)
        rows = rec.get("rows") or []
        if not isinstance(rows, list):
            raise BadInput(f"key 'rows' is {type(rows).__name__}, expected a list", source=where)
        axes = {}
        for j, row in enumerate(rows):
            if not isinstance(row, dict) or row.get("axis") not in AXES:
                raise BadInput(f"key 'rows[{j}].axis' is {row.get('axis') if isinstance(row, dict) else row!r}, "
                               "expected 'x', 'y' or 'z'", source=where)
            if status == "ok" and not math.isfinite(_num(row.get("rmse"))):
                raise BadInput(f"key 'rows[{j}].rmse' is {row.get('rmse')!r}, expected a finite number",
                               source=where)
            axes[row["axis"]] = row
        if status == "ok" and not axes:
            raise BadInput("cell has status 'ok' but no rows", source=where)
        params = rec.get("params", {})
        if params is not None and not isinstance(params, dict):
            raise BadInput(f"key 'params' is {type(params).__name__}, expected an object", source=where)
        if cid in by_id:  # a resumed sweep must not duplicate; if it did, the later line wins
            log(f"accelcal view: {where}: cell {cid!r} appears again; using this later line")
        by_id[cid] = FinishedCell(index=-1, id=cid, status=status, record=rec, rows=axes)
    if not by_id:
        raise BadInput("results.jsonl holds no finished cells yet", source=str(path))
    cells = sorted(by_id.values(), key=_sort_key)
    for i, c in enumerate(cells):
        c.index = i
    return cells


def pick_worst(cells: list[FinishedCell], by: str = "reduction_pct") -> FinishedCell | None:
    """The finished cell with the highest :meth:`FinishedCell.score`; None if none can be scored."""
    best, score = None, -math.inf
    for c in cells:
        if c.status != "ok":
            continue
        s = c.score(by)
        if math.isfinite(s) and s > score:  # strict: the first of equals wins (stable)
            best, score = c, s
    return best


def cell_drive(directory: Path, cell: FinishedCell) -> tuple[Drive | None, dict, str]:
    """A cell's drive (and, when it can be rebuilt, the cell's trained model).

    Order: the record's ``drive`` key (a path relative to DIR) or ``DIR/drives/<cell>.parquet``
    if the sweep kept the drive; else the drive is rebuilt the way the sweep's ``calib``
    evaluator (:mod:`.calib_eval`) built it (``accelcal.sim.pipeline.generate_drive`` with the
    cell's scenario, sensor, seed and swept parameters and the spec's truth mode and duration from
    ``DIR/sweep.json``; deterministic by the seed contract, and cheap when the cache is warm), and
    for the ``same``/``cross-unit`` protocols the cell's trainer is retrained on the same
    chronological training block so the calibrated output can be shown; for ``cross-drive`` the
    drive is the cell's test drive and the trainer is retrained on its training drive. Returns (drive or None,
    models, how/why).
    """
    for rel in ([cell.get("drive")] if isinstance(cell.get("drive"), str) else []) + [f"drives/{cell.id}.parquet"]:
        p = directory / rel
        if p.exists():
            return Drive.load(p), {}, f"stored drive {p}"
    try:
        spec = spec_of_folder(directory)
    except BadInput as exc:
        return None, {}, f"the drive was not stored and the sweep spec is unreadable ({exc})"
    if spec.evaluator != "calib":
        return None, {}, f"the sweep used the {spec.evaluator!r} evaluator, which simulates no drive"
    st = spec.settings()
    seed = int(cell.get("seed"))
    cross_drive = cell.get("protocol") == "cross-drive"
    # cross-drive: the drive shown is the cell's test drive (seed + drive_offset, same unit)
    test_seed = seed + int(st.get("drive_offset", 1000)) if cross_drive else seed
    try:
        overrides, temperature = split_params(dict(cell.get("params") or {}))

        def build(s):
            return generate_drive(cell.get("scenario"), sensor=cell.get("sensor"), truth=st["truth"],
                                  duration=st["duration"], seed=s, unit_seed=seed,
                                  sensor_overrides=overrides or None, cache=Cache(), temperature=temperature)
        drive = build(test_seed)
    except Exception as exc:  # the sweep view must still open if one drive cannot be rebuilt
        return None, {}, f"rebuilding the drive failed ({type(exc).__name__}: {exc})"
    how = (f"rebuilt with accelcal.sim.pipeline.generate_drive({cell.get('scenario')!r}, sensor={cell.get('sensor')!r}, "
           f"seed={test_seed}, unit_seed={seed}, truth={st['truth']!r}, duration={st['duration']}, "
           f"overrides={overrides})")
    models = {}
    if cross_drive and cell.get("trainer"):
        try:
            rep = calibrate([build(seed)], trainers=(cell.get("trainer"),), reference=st["reference"],
                            features=st["features"], axes=tuple(st["axes"]), test=[drive], seed=seed)
            models = {str(cell.get("trainer")): rep.models[cell.get("trainer")]}
            how += f"; {cell.get('trainer')} retrained on the cell's training drive (seed {seed})"
        except Exception as exc:  # the drive alone is still worth showing
            how += f"; retraining {cell.get('trainer')} failed ({type(exc).__name__}: {exc})"
    elif cell.get("protocol") in ("same", "cross-unit") and cell.get("trainer"):
        try:
            k = int(round(st["train_fraction"] * drive.n))
            rep = calibrate([drive.slice(0, k)], trainers=(cell.get("trainer"),), reference=st["reference"],
                            features=st["features"], axes=tuple(st["axes"]), test=[drive.slice(k, drive.n)],
                            seed=int(cell.get("seed")))
            models = {str(cell.get("trainer")): rep.models[cell.get("trainer")]}
            how += f"; {cell.get('trainer')} retrained on its first {k} rows (the cell's training block)"
        except Exception as exc:  # the drive alone is still worth showing
            how += f"; retraining {cell.get('trainer')} failed ({type(exc).__name__}: {exc})"
    return drive, models, how


class Worst(NamedTuple):
    """The worst cell of a sweep and what the view shows of it."""

    cell: FinishedCell | None     # None when no finished cell can be scored
    drive: Drive | None           # None when not requested or not recoverable (``note`` says why)
    models: dict                  # trainer -> its model retrained on the cell's training block
    note: str                     # how the drive was obtained, or why there is none


def worst_cell(directory: str | Path, cells: list[FinishedCell], by: str = "reduction_pct", *,
               with_drive: bool = True) -> Worst:
    """Pick the worst of ``cells`` (read from ``directory``) by ``by`` and bring back its drive and model."""
    worst = pick_worst(cells, by)
    if worst is None:
        return Worst(None, None, {}, "")
    if not with_drive:
        return Worst(worst, None, {}, "worst-cell drive not requested (--no-worst-drive)")
    log(f"accelcal view: worst cell {worst.id!r}: loading its drive")
    drive, models, note = cell_drive(Path(directory), worst)
    log(f"accelcal view: worst cell {worst.id!r}: {note}")
    return Worst(worst, drive, models, note)
