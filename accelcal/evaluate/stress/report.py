"""The sweep report: JSON summary, summary table, degradation curves, heatmap, summary.md.

Everything is computed from the folder alone (``sweep.json`` + ``results.jsonl``),
so a report can be rebuilt at any time, also while another machine still adds cells.
Rows are ordered by the cells' expansion order (``sweep.json`` ``cell_ids``) and the
spec's axis order, never by completion order, so two runs give identical output.
"""
from __future__ import annotations

import os
import statistics
from pathlib import Path

import numpy as np

from accelcal.core.atomic import atomic_path, write_text
from accelcal.core.errors import BadInput
from accelcal.core.vocab import AXES
from accelcal.evaluate.stats import fmt, summarize as summarize_values, win_rate
from accelcal.evaluate.stress.spec import format_value
from accelcal.evaluate.stress.store import load_sweep
from accelcal.sim.sensor.spec import SensorSpec
from accelcal.sim.sensor.spec_file import load_spec

JSON_ROW_KEYS = ("scenario", "sensor", "seed", "trainer", "protocol", "axis", "rmse", "raw_rmse",
                 "reduction_pct", "seconds")
#: Group medians of the summary table beside the trainers' reductions (m/s^2).
SCALE_KEYS = ("raw_rmse", "floor_static", "floor_filtered")


def _ordered(meta: dict, records: list[dict]) -> list[dict]:
    """The records in the spec's cell order, except that the variants of one preset sort by the
    swept values, the preset's own cell among them at its configured value and labelled with it
    (``automotive[noise.density_ug=80 (preset)]``: a bare ``automotive`` hides what it means)."""
    order = {cid: i for i, cid in enumerate(meta.get("cell_ids", []))}
    keys = [v["key"] for v in (meta.get("spec") or {}).get("vary", []) if v.get("key")]
    base = {p: preset_values(p, keys) for p in dict.fromkeys(r["sensor"] for r in records)} if keys else {}
    first = {}
    for r in sorted(records, key=lambda r: (order.get(r["cell"], len(order)), r["cell"])):
        first.setdefault((r["scenario"], r["sensor"]), len(first))
    out = []
    for r in records:
        params = r.get("params") or {}
        if keys and not params and base.get(r["sensor"]):
            shown = ",".join(f"{k}={format_value(v)}" for k, v in base[r["sensor"]].items())
            r = {**r, "label": f"{r['sensor']}[{shown} (preset)]"}
        value = tuple(_number(params.get(k, (base.get(r["sensor"]) or {}).get(k))) for k in keys)
        out.append((first[(r["scenario"], r["sensor"])], value, order.get(r["cell"], len(order)), r["cell"], r))
    return [x[-1] for x in sorted(out, key=lambda x: x[:4])]


def _number(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("inf")


def preset_values(preset: str, keys) -> dict:
    """The configured value of each ``SECTION.KEY`` in ``preset`` (one number when the three axes
    agree); keys the preset does not have are left out."""
    try:
        spec = load_spec(preset)
    except BadInput:
        return {}
    out = {}
    for key in keys:
        sec, _, name = key.partition(".")
        v = getattr(getattr(spec, sec, None), name, None)
        if isinstance(v, (tuple, list)) and v and all(x == v[0] for x in v):
            v = v[0]
        if v is not None:
            out[key] = v
    return out


def key_label(key: str) -> str:
    """A swept key in words with its unit, from the spec's schema: ``white-noise density per axis
    [ug/rtHz] (noise.density_ug)``."""
    sec, _, name = key.partition(".")
    meta = SensorSpec.schema().get(sec, {}).get(name)
    if not meta:
        return key
    unit = f" [{meta['unit']}]" if meta.get("unit") not in (None, "", "1") else ""
    return f"{meta.get('doc') or name}{unit} ({key})"


def _label(rec: dict) -> str:
    return rec.get("label") or rec["sensor"]


def summary(out: str | os.PathLike) -> dict:
    """The ``--json`` result: ``{"cells", "finished", "failed", "rows": [...], "failures": [...]}``.

    ``finished`` counts cells with a record (ok or failed); ``cells - finished`` are pending.
    ``sensor`` in a row is the variant label, e.g. ``automotive[noise.density_ug=300]``.
    """
    meta, records = load_sweep(out)
    return summarize(meta, records)


def summarize(meta: dict, records: list[dict]) -> dict:
    axes = meta.get("spec", {}).get("axes", list(AXES))
    axis_order = {a: i for i, a in enumerate(axes)}
    rows, failures = [], []
    for rec in _ordered(meta, records):
        if rec["status"] != "ok":
            failures.append({"cell": rec["cell"], "scenario": rec["scenario"], "sensor": _label(rec),
                             "seed": rec["seed"], "trainer": rec["trainer"], "protocol": rec["protocol"],
                             "error": rec["error"]})
            continue
        for r in sorted(rec["rows"], key=lambda r: axis_order.get(r["axis"], len(axis_order))):
            rows.append({"scenario": rec["scenario"], "sensor": _label(rec), "seed": rec["seed"],
                         "trainer": rec["trainer"], "protocol": rec["protocol"], "axis": r["axis"],
                         "rmse": r["rmse"], "raw_rmse": r["raw_rmse"], "reduction_pct": r["reduction_pct"],
                         "seconds": r["seconds"]})
    trainers, groups = table(meta, records)
    return {"cells": int(meta.get("cells", len(records))), "finished": len(records), "failed": len(failures),
            "beats_floor": sum(g["beats_floor"] for g in groups),
            "rows": rows, "trainers": trainers, "groups": groups, "reference_trainer": reference_trainer(trainers),
            "failures": failures}


def reference_trainer(trainers: list[str]) -> str | None:
    """The trainer whose win rates the report gives against each other one: ``lm`` if swept."""
    return "lm" if "lm" in trainers else (trainers[0] if trainers else None)


def table(meta: dict, records: list[dict]) -> tuple[list[str], list[dict]]:
    """Per (scenario, sensor, protocol, axis) group: each trainer's RMSE and reduction % over the
    repeats (seeds) as :func:`accelcal.evaluate.stats.summarize` (n, mean, std, ci95, min, max), the
    reference trainer's win rates against each other trainer over the paired seeds
    (:func:`accelcal.evaluate.stats.win_rate`), medians of the raw RMSE and floors, and failures.

    A row that the evaluator flags ``unexcited`` (the axis's test truth varies less than the noise:
    any constant predictor scores well there) is left out of the statistics and counted."""
    spec = meta.get("spec", {})
    trainers = list(spec.get("trainers", [])) or sorted({r["trainer"] for r in records})
    axis_order = {a: i for i, a in enumerate(spec.get("axes", list(AXES)))}
    seed_order = {s: i for i, s in enumerate(spec.get("seeds", []))}
    groups: dict[tuple, dict] = {}
    ordered = _ordered(meta, records)
    axes_of = list(axis_order) or sorted({r["axis"] for rec in ordered for r in rec["rows"]})
    for rec in ordered:
        rec_axes = [r["axis"] for r in rec["rows"]] if rec["status"] == "ok" else axes_of
        for ax in sorted(set(rec_axes), key=lambda a: axis_order.get(a, len(axis_order))):
            g = groups.setdefault((rec["scenario"], _label(rec), rec["protocol"], ax),
                                  {"cells": set(), "failed": set(), "unexcited": 0, "beats_floor": 0, "by": {}})
            g["cells"].add(rec["cell"])
            if rec["status"] != "ok":
                g["failed"].add(rec["cell"])
        if rec["status"] != "ok":
            continue
        for r in rec["rows"]:
            g = groups[(rec["scenario"], _label(rec), rec["protocol"], r["axis"])]
            if r.get("unexcited"):
                g["unexcited"] += 1
                g.setdefault("unexcited_by", {}).setdefault(rec["trainer"], 0)
                g["unexcited_by"][rec["trainer"]] += 1
                continue
            g["by"].setdefault(rec["trainer"], {})[rec["seed"]] = r
            g["beats_floor"] += bool(r.get("beats_floor"))
            for k in SCALE_KEYS:
                if r.get(k) is not None:
                    g.setdefault(k, []).append(r[k])
            if r.get("scored_against"):
                g.setdefault("scored_against", set()).add(r["scored_against"])
    ref = reference_trainer(trainers)
    out = []
    for (scenario, sensor, protocol, ax), g in groups.items():   # first appearance in the spec's cell order
        row = {"scenario": scenario, "sensor": sensor, "protocol": protocol, "axis": ax,
               "cells": len(g["cells"]), "failed": len(g["failed"]), "unexcited": g["unexcited"],
               "beats_floor": g["beats_floor"]}
        for k in SCALE_KEYS:
            row[k] = statistics.median(g[k]) if g.get(k) else None
        row["scored_against"] = ", ".join(sorted(g.get("scored_against", ()))) or None
        seeds = sorted({s for by in g["by"].values() for s in by}, key=lambda s: (seed_order.get(s, len(seed_order)), s))
        for t in trainers:
            by = g["by"].get(t, {})
            row[t] = {"rmse": summarize_values([by[s]["rmse"] for s in seeds if s in by]),
                      "reduction_pct": summarize_values([by[s].get("reduction_pct") for s in seeds if s in by]),
                      "unexcited": g.get("unexcited_by", {}).get(t, 0)}
        wins = {}
        if ref in g["by"]:
            for t in trainers:
                if t != ref and t in g["by"]:
                    a, b = g["by"][ref], g["by"][t]
                    both = [s for s in seeds if s in a and s in b]
                    wins[t] = win_rate([a[s]["rmse"] for s in both], [b[s]["rmse"] for s in both])
        row["wins"] = wins
        out.append(row)
    return trainers, out


def _pct(x) -> str:
    return "-" if x is None else f"{x:.1f}"


def _spread(summ: dict, digits: int = 4) -> str:
    """``0.0185 +/- 0.0012 (sd 0.0020)``: mean +/- ci95 and the standard deviation; ``-`` without values."""
    text = fmt(summ, digits)
    return text if summ.get("std") is None else f"{text} (sd {summ['std']:.{digits}f})"


def _wins(w: dict | None) -> str:
    return "-" if not w or not w["n"] else f"{w['wins'] + 0.5 * w['ties']:g}/{w['n']}"


def _mps2(x) -> str:
    return "-" if x is None else f"{x:.4f}"


def _secs(records, key) -> str:
    return f"{sum(r.get(key) or 0.0 for r in records):.1f}"


def markdown(meta: dict, records: list[dict], plots: list[str]) -> str:
    spec = meta.get("spec", {})
    s = summarize(meta, records)
    trainers, rows = table(meta, records)
    ok = s["finished"] - s["failed"]
    lines = [f"# Stress sweep{': ' + spec['name'] if spec.get('name') else ''}", "",
             f"- spec hash `{meta.get('spec_hash', '?')[:16]}`, software {meta.get('software_version', '?')}, "
             f"evaluator `{spec.get('evaluator', '?')}`",
             f"- cells: {s['cells']}, finished: {s['finished']} (ok {ok}, failed {s['failed']}), "
             f"pending: {s['cells'] - s['finished']}",
             f"- scenarios: {', '.join(spec.get('scenarios', []))}; seeds: {len(spec.get('seeds', []))}; "
             f"trainers: {', '.join(trainers)}; protocols: {', '.join(spec.get('protocols', []))}; "
             f"truth: {spec.get('truth')}; duration: {spec.get('duration')} s; axes: {', '.join(spec.get('axes', []))}",
             f"- time summed over cells: simulation {_secs(records, 'sim_s')} s, training "
             f"{_secs(records, 'train_s')} s",
             "", "## RMSE (m/s^2) per trainer over the repeats (seeds): mean +/- 95 % CI (standard deviation)", "",
             "One row per scenario, sensor, protocol and axis. The interval is Student's t on the seeds' "
             "values (accelcal.evaluate.stats); one seed has no interval. 'wins': how often "
             f"{s['reference_trainer'] or '-'} has the lower RMSE than each other trainer on the same seed "
             "(ties count half). Rows whose test truth varies less than the noise ('unexcited') are left out "
             "and counted. Raw RMSE and the floors: medians over the group's test rows, against the truth named "
             "in 'truth' (f_band / a_band: the band-limited truth). Raw: before calibration. floor static: "
             "every deterministic error term undone with the true unit parameters, sample by sample. floor "
             "filtered: the best non-causal linear filter of that, fitted on the test rows themselves; no "
             "calibrator should go below it (accelcal.evaluate.oracle): 'below floor' counts the rows that do, "
             "where the calibrator learned the drive's signal (a manoeuvre's few acceleration levels), not the "
             f"sensor ({s['beats_floor']} rows in all; test such cells on a drive that excites more).", ""]
    ref = s["reference_trainer"]
    others = [t for t in trainers if t != ref]
    head = (["scenario", "sensor", "protocol", "axis"] + trainers + [f"{ref} wins vs {t}" for t in others]
            + ["raw RMSE", "floor static", "floor filtered", "truth", "n", "unexcited", "below floor", "failed"])
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "---|" * len(head))
    for r in rows:
        cells = [r["scenario"], f"`{r['sensor']}`", r["protocol"], r["axis"]]
        cells += [_spread(r[t]["rmse"]) for t in trainers]
        cells += [_wins(r["wins"].get(t)) for t in others]
        cells += [_mps2(r[k]) for k in SCALE_KEYS] + [r["scored_against"] or "-"]
        cells += [str(max((r[t]["rmse"]["n"] for t in trainers), default=0)), str(r["unexcited"]),
                  str(r["beats_floor"]), f"{r['failed']}/{r['cells']}"]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "## RMSE reduction (%) per trainer: mean +/- 95 % CI (standard deviation)", ""]
    head = ["scenario", "sensor", "protocol", "axis"] + trainers
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "---|" * len(head))
    for r in rows:
        cells = [r["scenario"], f"`{r['sensor']}`", r["protocol"], r["axis"]]
        cells += [_spread(r[t]["reduction_pct"], 1) for t in trainers]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "## Failures", ""]
    if s["failures"]:
        for f in s["failures"]:
            lines.append(f"- `{f['cell']}` {f['scenario']} `{f['sensor']}` seed {f['seed']} {f['trainer']} "
                         f"{f['protocol']}: {f['error']}")
    else:
        lines.append("none")
    lines += ["", "## Plots", ""]
    if plots:
        lines += [f"![{p}]({p})" for p in plots]
    else:
        lines.append("none (no finished cells)")
    return "\n".join(lines) + "\n"


# -- plots ------------------------------------------------------------------------------
def _pyplot():
    import matplotlib  # 0.24 s CPU at start-up; only the report's plots need it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110, metadata={"Software": None})
    _pyplot().close(fig)


def heatmap(meta: dict, records: list[dict], path: Path) -> bool:
    """Scenario x sensor grid of the median reduction %, one panel per trainer (and protocol)."""
    recs = [r for r in _ordered(meta, records)]
    if not any(r["status"] == "ok" for r in recs):
        return False
    plt = _pyplot()
    scen = list(dict.fromkeys(r["scenario"] for r in recs))
    sens = list(dict.fromkeys(_label(r) for r in recs))
    panels = list(dict.fromkeys((r["trainer"], r["protocol"]) for r in recs))
    multi_protocol = len({p for _, p in panels}) > 1
    w = max(4.0, 0.9 * len(sens) + 2.0)
    fig, axs = plt.subplots(len(panels), 1, figsize=(w, 1.0 + (0.55 * len(scen) + 1.2) * len(panels)),
                            squeeze=False)
    for ax, (trainer, protocol) in zip(axs[:, 0], panels):
        grid = np.full((len(scen), len(sens)), np.nan)
        fails = np.zeros_like(grid)
        vals: dict[tuple, list] = {}
        for r in recs:
            if (r["trainer"], r["protocol"]) != (trainer, protocol):
                continue
            i, j = scen.index(r["scenario"]), sens.index(_label(r))
            if r["status"] != "ok":
                fails[i, j] += 1
                continue
            vals.setdefault((i, j), []).extend(x["reduction_pct"] for x in r["rows"]
                                               if x.get("reduction_pct") is not None)
        for (i, j), v in vals.items():
            if v:
                grid[i, j] = statistics.median(v)
        im = ax.imshow(grid, cmap="RdYlGn", vmin=-50, vmax=100, aspect="auto")
        for i in range(len(scen)):
            for j in range(len(sens)):
                txt = "" if np.isnan(grid[i, j]) else f"{grid[i, j]:.0f}"
                if fails[i, j]:
                    txt += f"\n{int(fails[i, j])} failed"
                ax.text(j, i, txt or "-", ha="center", va="center", fontsize=8)
        ax.set_xticks(range(len(sens)), sens, rotation=30, ha="right", fontsize=7)
        ax.set_yticks(range(len(scen)), scen, fontsize=8)
        ax.set_title(f"{trainer}" + (f" ({protocol})" if multi_protocol else "") + ": median RMSE reduction %",
                     fontsize=9)
        fig.colorbar(im, ax=ax, fraction=0.04)
    fig.tight_layout()
    _save(fig, path)
    return True


def degradation(meta: dict, records: list[dict], key: str, spacing: str, path: Path) -> bool:
    """RMSE after calibration vs one swept error term (median, min-max band), raw and floor_filtered
    for scale; each preset's own cell sits at its configured value (a vertical line marks it)."""
    base = {p: preset_values(p, [key]).get(key) for p in dict.fromkeys(r["sensor"] for r in records)}
    ok = []
    for r in _ordered(meta, records):
        params = r.get("params") or {}
        if r["status"] != "ok":
            continue
        if key in params:
            ok.append(r)
        elif not params and isinstance(base.get(r["sensor"]), (int, float)):
            ok.append({**r, "params": {key: base[r["sensor"]]}})
    if not ok:
        return False
    plt = _pyplot()
    multi_protocol = len({r["protocol"] for r in ok}) > 1
    series: dict[tuple, dict[float, list]] = {}
    raw: dict[str, dict[float, list]] = {}
    floor: dict[str, dict[float, list]] = {}
    for r in ok:
        x = float(r["params"][key])
        s = series.setdefault((r["sensor"], r["trainer"], r["protocol"]), {})
        for row in r["rows"]:
            if row.get("rmse") is not None:
                s.setdefault(x, []).append(row["rmse"])
            if row.get("raw_rmse") is not None:
                raw.setdefault(r["sensor"], {}).setdefault(x, []).append(row["raw_rmse"])
            if row.get("floor_filtered") is not None:
                floor.setdefault(r["sensor"], {}).setdefault(x, []).append(row["floor_filtered"])
    fig, ax = plt.subplots(figsize=(8.6, 4.2))   # the legend sits right of the axes, off the data
    markers = "os^vDP*X"
    sensors = list(dict.fromkeys(k[0] for k in series))
    trainers = list(dict.fromkeys((k[1], k[2]) for k in series))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    # colour = trainer (and protocol), marker = sensor preset; raw/floor in grey, marker = sensor
    for (sensor, trainer, protocol), pts in series.items():
        xs = sorted(pts)
        med = [statistics.median(pts[x]) for x in xs]
        color = colors[trainers.index((trainer, protocol)) % len(colors)]
        mk = markers[sensors.index(sensor) % len(markers)]
        ax.plot(xs, med, marker=mk, color=color, label=f"{sensor} {trainer}" + (f" {protocol}" if multi_protocol else ""))
        ax.fill_between(xs, [min(pts[x]) for x in xs], [max(pts[x]) for x in xs], color=color, alpha=0.15, lw=0,
                        label="band: min to max over seeds and axes" if (sensor, trainer, protocol) == next(iter(series))
                        else None)
    for sensor, pts in raw.items():
        xs = sorted(pts)
        ax.plot(xs, [statistics.median(pts[x]) for x in xs], "--", color="0.35", lw=1,
                marker=markers[sensors.index(sensor) % len(markers)], mfc="none", label=f"{sensor} raw")
    for sensor, pts in floor.items():
        xs = sorted(pts)
        ax.plot(xs, [statistics.median(pts[x]) for x in xs], ":", color="0.35", lw=1,
                marker=markers[sensors.index(sensor) % len(markers)], mfc="none",
                label=f"{sensor} floor (filtered)")
    for sensor, v in base.items():
        if isinstance(v, (int, float)) and sensor in sensors:
            ax.axvline(v, color="0.6", lw=0.8, ls="-.", label=f"{sensor} preset: {format_value(v)}")
    if spacing == "log":
        ax.set_xscale("log")
    ax.set_xlabel(key_label(key))
    ax.set_ylabel("RMSE after calibration [m/s^2] (median)")
    ax.set_title(f"RMSE vs {key_label(key).split(' (')[0]}", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    fig.tight_layout()
    _save(fig, path)
    return True


def _safe(key: str) -> str:
    return "".join(c if c.isalnum() or c in "._-" else "_" for c in key)


def write_report(out: str | os.PathLike) -> dict:
    """Write ``summary.md``, ``heatmap.png`` and ``degradation_<key>.png`` into ``out``; return paths."""
    out = Path(out)
    meta, records = load_sweep(out)
    plots = []
    if heatmap(meta, records, out / "heatmap.png"):
        plots.append("heatmap.png")
    for v in meta.get("spec", {}).get("vary", []):
        name = f"degradation_{_safe(v['key'])}.png"
        if degradation(meta, records, v["key"], v.get("spacing", "linear"), out / name):
            plots.append(name)
    write_text(out / "summary.md", markdown(meta, records, plots))
    return {"summary": str(out / "summary.md"), "plots": [str(out / p) for p in plots]}


def render(result: dict) -> str:
    """Human form of :func:`summary` (CLI): one aligned line per group and trainer, RMSE mean +/- 95 %
    CI over the seeds, its standard deviation, the mean reduction and the reference trainer's wins."""
    lines = [f"cells {result['cells']}, finished {result['finished']}, failed {result['failed']}"]
    ref = result.get("reference_trainer")
    head = ("scenario", "sensor", "protocol", "axis", "trainer", "rmse (m/s^2) mean +/- ci95", "sd",
            "reduction %", "n", "unexcited", f"{ref} wins" if ref else "wins")
    body = []
    for g in result.get("groups", []):
        for t in result.get("trainers", []):
            rm, red = g[t]["rmse"], g[t]["reduction_pct"]
            if not rm["n"] and not g["failed"] and not g[t]["unexcited"]:
                continue
            w = g["wins"].get(t)
            body.append((g["scenario"], g["sensor"], g["protocol"], g["axis"], t, fmt(rm),
                         "-" if rm.get("std") is None else f"{rm['std']:.4f}", fmt(red, 1), str(rm["n"]),
                         str(g[t]["unexcited"]), "" if t == ref else _wins(w)))
    if body:
        width = [max(len(r[i]) for r in (head, *body)) for i in range(len(head))]
        for r in (head, *body):
            lines.append("  " + "  ".join(c.ljust(w) for c, w in zip(r, width)).rstrip())
    for f in result.get("failures", []):
        lines.append(f"  FAILED {f['scenario']} {f['sensor']} seed {f['seed']} {f['trainer']} {f['protocol']}: "
                     f"{f['error']}")
    if result.get("report"):
        lines.append(f"report: {result['report']}")
    return "\n".join(lines)


__all__ = ["summary", "summarize", "table", "markdown", "heatmap", "degradation", "write_report", "render"]
