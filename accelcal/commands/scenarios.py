"""`accelcal scenarios`: list the driving scenarios (one TOML file each in scenarios/)."""
from __future__ import annotations

import re

HELP = "list the driving scenarios"
DESCRIPTION = (
    "List every scenario `accelcal drive --scenario` accepts: the scenario files in scenarios/ (or "
    "$ACCELCAL_SCENARIOS), highway-env scenarios with their environment id and ego policy and the canonical "
    "manoeuvres (env_id null), and the built-in manoeuvres no file names (path null, their default parameters). "
    "Add a scenario by dropping a TOML file there; a malformed file is reported with its key (exit 2).")


def add_arguments(p):
    pass  # --json is added by the CLI


def run(args):
    # numpy and the scenario schema stay out of `accelcal --help`: cli.py imports every command module
    from accelcal.sim.path import manoeuvres
    from accelcal.sim.path import scenario

    rows = [s.summary() for s in scenario.list_scenarios()]
    named = {r["name"] for r in rows}
    # drive also takes a manoeuvre by its own name (accelcal.sim.pipeline.resolve_reference)
    for kind in manoeuvres.KINDS:
        if kind not in named:
            rows.append({"name": kind, "env_id": None, "manoeuvre": kind, "path": None, "policy": None, "seed": 0,
                         "duration": manoeuvres.DEFAULTS.get(kind, {}).get("duration"),
                         "description": _manoeuvre_description(manoeuvres.__doc__ or "", kind)})
    return {"scenarios": sorted(rows, key=lambda r: r["name"])}


def _manoeuvre_description(doc: str, kind: str) -> str:
    """The manoeuvre's bullet in accelcal.sim.path.manoeuvres' docstring (``* ``kind`` -- text``), one line."""
    m = re.search(rf"\* ``{re.escape(kind)}`` -- (.*?)(?=\n\* |\n\n|$)", doc, re.S)
    text = " ".join(m.group(1).split()).replace("``", "") if m else "built-in manoeuvre"
    return f"{text[:1].upper()}{text[1:]} (built-in manoeuvre, no scenario file)"


def render(result) -> str:
    rows = result["scenarios"]
    if not rows:
        from accelcal.sim.path import scenario  # as in run() (which has loaded it already)

        return f"no scenarios in {scenario.scenario_dir()}"
    w = max(len(r["name"]) for r in rows)
    lines = []
    for r in rows:
        kind = r["env_id"] or f"manoeuvre:{r['manoeuvre']}"
        pol = f" [{r['policy']}]" if r.get("policy") else ""
        dur = f"{r['duration']:g} s" if r.get("duration") is not None else "duration from its parameters"
        lines.append(f"{r['name']:<{w}}  {kind}{pol}, {dur}\n{'':<{w}}  {r['description']}")
    return "\n".join(lines)
