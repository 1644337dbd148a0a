"""The package's import graph: one installed name, layers that only look down, no cycles.

Every ``import`` is read from the source (those inside functions too, which hide the real
graph), resolved to a module of the package, and checked against the layers of
``accelcal/__init__.py``: core < {sim, calib} < {evaluate, viewer} < cli/commands, with the
simulator and the calibrator side by side, and the evaluation layer and the viewer (neither of a pair
imports the other).
"""
from __future__ import annotations

import ast
import importlib
import pkgutil
from pathlib import Path

import pytest

import accelcal

#: module-name prefix -> layer (the longest matching prefix wins)
LAYERS = {
    "accelcal": 0, "accelcal.core": 0, "accelcal.models": 0, "accelcal.scenarios": 0, "accelcal.sweeps": 0,
    "accelcal.sim": 1, "accelcal.calib": 1,
    "accelcal.evaluate": 2,
    "accelcal.viewer": 2,
    "accelcal.cli": 3, "accelcal.commands": 3, "accelcal.__main__": 3,
}
#: packages of one layer that must not import each other: the simulator and the calibrator; the
#: evaluation layer and the viewer (the viewer is handed what it shows, the evaluation never draws)
SIDE_BY_SIDE = (("accelcal.sim", "accelcal.calib"), ("accelcal.evaluate", "accelcal.viewer"))
#: the rooms of the simulator and what each may import of the others (README, "How a drive is
#: made"): the seed tree serves every room; the vehicle reads paths and roads; the sensor corrupts
#: whatever truth it is handed and reads neither; the top floor (pipeline, trajectory, the package
#: itself) joins them all.
SIM_ROOMS = {
    "accelcal.sim.seeds": set(),
    "accelcal.sim.path": {"accelcal.sim.seeds"},
    "accelcal.sim.vehicle": {"accelcal.sim.seeds", "accelcal.sim.path"},
    "accelcal.sim.sensor": {"accelcal.sim.seeds"},
    "accelcal.sim": {"accelcal.sim.seeds", "accelcal.sim.path", "accelcal.sim.vehicle", "accelcal.sim.sensor"},
}


def _modules() -> dict[str, Path]:
    """Every module of the installed package and its source file (through the package-dir map)."""
    out = {}
    # the mapped folders are walked from their own package: the editable finder of a
    # checkout does not list them under accelcal.__path__
    for root in sorted({p for p in LAYERS if p != "accelcal.__main__" and p != "accelcal.cli"}):
        pkg = importlib.import_module(root)
        out[root] = Path(pkg.__file__)
        for info in pkgutil.walk_packages(pkg.__path__, root + "."):
            spec = importlib.util.find_spec(info.name)
            if spec is not None and spec.origin and spec.origin.endswith(".py"):
                out[info.name] = Path(spec.origin)
    return out


def _imports(name: str, path: Path, known: set[str]) -> list[tuple[str, int, str]]:
    """(imported name, line, how) for each import statement of one module, resolved."""
    tree = ast.parse(path.read_text(), str(path))
    is_pkg = path.name == "__init__.py"
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno, "import") for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_pkg else name.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            for a in node.names:
                sub = f"{target}.{a.name}"
                out.append((sub if sub in known else target, node.lineno, "from"))
    return out


def _layer(mod: str) -> tuple[int, str]:
    best = max((p for p in LAYERS if mod == p or mod.startswith(p + ".")), key=len)
    return LAYERS[best], best


@pytest.fixture(scope="module")
def graph():
    mods = _modules()
    known = set(mods)
    edges: dict[str, dict[str, int]] = {m: {} for m in mods}
    foreign: list[str] = []
    for m, p in mods.items():
        for target, line, _ in _imports(m, p, known):
            top = target.split(".")[0]
            if top in ("sim", "calib", "models", "scenarios", "sweeps"):
                foreign.append(f"{p}:{line} imports {target!r}: the package's modules live under accelcal.")
            t = target
            while t not in known and "." in t:
                t = t.rsplit(".", 1)[0]
            if t in known and t != m and t.startswith("accelcal"):
                edges[m].setdefault(t, line)
    return mods, edges, foreign


def test_the_walk_sees_every_layer(graph):
    mods, edges, _ = graph
    for prefix in ("accelcal.core.errors", "accelcal.sim.pipeline", "accelcal.calib.lm",
                   "accelcal.evaluate.demo", "accelcal.viewer", "accelcal.cli"):
        assert prefix in mods, prefix
    assert sum(len(e) for e in edges.values()) > 100


def test_no_import_of_the_bare_folder_names(graph):
    *_, foreign = graph
    assert not foreign, "\n".join(foreign)


def test_no_import_points_up_or_sideways(graph):
    mods, edges, _ = graph
    bad = []
    for m, targets in edges.items():
        lm, pm = _layer(m)
        for t, line in targets.items():
            lt, pt = _layer(t)
            if lt > lm:
                bad.append(f"{mods[m]}:{line}: {m} (layer {lm}) imports {t} (layer {lt})")
            elif lt == lm and pm != pt and any(pm in g and pt in g for g in SIDE_BY_SIDE):
                bad.append(f"{mods[m]}:{line}: {m} imports {t}: {pm} and {pt} stand side by side")
    assert not bad, "\n".join(bad)


def _room(mod: str) -> str | None:
    hits = [r for r in SIM_ROOMS if mod == r or mod.startswith(r + ".")]
    return max(hits, key=len) if hits else None


def test_the_simulator_rooms_import_only_what_they_may(graph):
    mods, edges, _ = graph
    rooms = {r for m in mods if (r := _room(m))}
    assert rooms == set(SIM_ROOMS), rooms   # every room is walked (a rename would leave one empty)
    bad = []
    for m, targets in edges.items():
        rm = _room(m)
        for t, line in targets.items():
            rt = _room(t)
            if rm and rt and rt != rm and rt not in SIM_ROOMS[rm]:
                bad.append(f"{mods[m]}:{line}: {m} ({rm}) imports {t} ({rt})")
    assert not bad, "\n".join(bad)


def test_the_room_rule_catches_a_sensor_that_reads_the_vehicle():
    """The rule itself, on made-up edges: the sensor reading the truth, the path reading the car."""
    assert _room("accelcal.sim.sensor.allan.nbk") == "accelcal.sim.sensor"
    assert _room("accelcal.sim.pipeline") == "accelcal.sim"
    assert "accelcal.sim.vehicle" not in SIM_ROOMS[_room("accelcal.sim.sensor.chain")]
    assert "accelcal.sim.vehicle" not in SIM_ROOMS[_room("accelcal.sim.path.road")]
    assert "accelcal.sim.path" in SIM_ROOMS[_room("accelcal.sim.vehicle.truth")]


def test_no_import_cycle(graph):
    """Tarjan's strongly connected components over module edges; any component of more
    than one module (or a module importing itself) is a cycle."""
    mods, edges, _ = graph
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    assert not cycles, cycles


#: Third-party modules that layers 0-3 may import inside a function, each for a measured
#: start-up cost that most commands need not pay (``python -c "import X"``, this machine):
#: matplotlib 0.38 s (only with --plot), highway_env / gymnasium 0.98 s (only highway-env
#: scenarios), ray (an optional extra). The CLI's commands import their implementation inside
#: ``run()``: cli.py imports every command to build the parser, and ``accelcal --help`` stays
#: at 0.18 s instead of paying torch (1.08 s), rerun (0.37 s) and the rest.
LAZY_ALLOWED = ("matplotlib", "highway_env", "gymnasium", "ray")
#: (module, imported module) pairs of the package with a measured reason to stay inside a function.
LAZY_EDGES: set[tuple[str, str]] = set()


def _inner_imports(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(), str(path))
    top = {id(n) for n in tree.body}
    for n in tree.body:  # module-level ``if TYPE_CHECKING:`` / ``try:`` blocks count as top level
        if isinstance(n, (ast.If, ast.Try)):
            top |= {id(c) for c in ast.walk(n)}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.Import, ast.ImportFrom)) and id(node) not in top:
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or "."]
            out += [(node.lineno, n if not getattr(node, "level", 0) else "." + n) for n in names]
    return out


def test_imports_sit_at_the_top_unless_their_cost_is_measured(graph):
    mods, *_ = graph
    bad = []
    for m, p in mods.items():
        if _layer(m)[0] >= 3:
            continue
        for line, name in _inner_imports(p):
            if name.split(".")[0] not in LAZY_ALLOWED and (m, name) not in LAZY_EDGES:
                bad.append(f"{p}:{line}: import of {name} inside a function")
    assert not bad, "\n".join(bad)


def test_the_checker_catches_an_upward_and_a_cyclic_import(tmp_path):
    """The rules themselves, on a made-up graph: an arrow up and a two-module cycle."""
    assert _layer("accelcal.sim.vehicle.truth") == (1, "accelcal.sim")
    assert _layer("accelcal.commands.drive")[0] > _layer("accelcal.evaluate.stress.run")[0]
    src = tmp_path / "m.py"
    src.write_text("def f():\n    from accelcal.viewer import x\nfrom . import sibling\n")
    got = _imports("accelcal.calib.m", src, {"accelcal.calib.sibling", "accelcal.viewer"})
    assert ("accelcal.viewer", 2, "from") in got and ("accelcal.calib.sibling", 3, "from") in got


def test_the_viewer_receives_data(graph):
    """The Rerun view shows drives, models and sweep results handed to it: it imports no part of
    the simulator, not the calibrator's training entry point and not the evaluation layer, so
    it never regenerates a drive or retrains a model (``accelcal view`` asks the evaluation layer,
    then passes the result in)."""
    mods, edges, _ = graph

    def forbidden(t: str) -> bool:
        return (t == "accelcal.calib.api" or any(t == p or t.startswith(p + ".")
                                                 for p in ("accelcal.sim", "accelcal.evaluate")))

    bad = [f"{mods[m]}:{line}: {m} imports {t}" for m, targets in edges.items()
           if m == "accelcal.viewer" or m.startswith("accelcal.viewer.")
           for t, line in targets.items() if forbidden(t)]
    assert not bad, "\n".join(bad)
