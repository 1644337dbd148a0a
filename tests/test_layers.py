"""The package's import graph: one installed name, layers that only look down, no cycles.

Every ``import`` is read from the source (those inside functions too, which hide the real
graph), resolved to a module of the package, and checked against the layers of
``accelcal/__init__.py``: core < {sim, calib} < {evaluate, viewer} < cli/commands, with the
simulator and the calibrator side by side, and the evaluation layer and the viewer (neither of a pair
imports the other). The walker and the rules live in :mod:`accelcal.core.layers`, which also prints
the README's "Architecture" section (checked here against the README).
"""
from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from accelcal.core import layers
from accelcal.core.layers import LAYERS, SIDE_BY_SIDE, SIM_ROOMS  # noqa: F401  (the rules, for the tests below)

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"

_modules = layers.modules
_imports = layers.imports
_layer = layers.layer
_room = layers.sim_room
_inner_imports = layers.inner_imports


@pytest.fixture(scope="module")
def graph():
    """(modules: name -> source file, edges: module -> {imported module: line}, bare-folder imports)."""
    g = layers.build_graph()
    return g.modules, g.edges, g.foreign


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
    bad = layers.layer_violations(layers.Graph(*graph))
    assert not bad, "\n".join(bad)


def test_the_simulator_rooms_import_only_what_they_may(graph):
    mods, edges, _ = graph
    rooms = {r for m in mods if (r := _room(m))}
    assert rooms == set(SIM_ROOMS), rooms   # every room is walked (a rename would leave one empty)
    bad = layers.room_violations(layers.Graph(*graph))
    assert not bad, "\n".join(bad)


def _made_up(tmp_path, sources: dict[str, str]) -> layers.Graph:
    """The graph of made-up modules (import name -> source text) written under ``tmp_path``."""
    mods = {}
    for name, text in sources.items():
        mods[name] = tmp_path / f"{name}.py"
        mods[name].write_text(text)
    return layers.build_graph(mods)


def test_the_room_rule_catches_a_sensor_that_reads_the_vehicle(tmp_path):
    """The rule itself, on made-up modules: the sensor reading the truth and the path reading the car
    are caught; the vehicle reading the road and the top floor joining the rooms are not."""
    g = _made_up(tmp_path, {
        "accelcal.sim.sensor.allan.nbk": "from accelcal.sim.vehicle.truth import kinematic\n",
        "accelcal.sim.path.road": "def f():\n    import accelcal.sim.vehicle.car\n",
        "accelcal.sim.vehicle.truth": "from accelcal.sim.path import road\nfrom accelcal.sim.seeds import spawn\n",
        "accelcal.sim.vehicle.car": "",
        "accelcal.sim.seeds": "",
        "accelcal.sim.pipeline": "from accelcal.sim.sensor.allan import nbk\nfrom accelcal.sim.vehicle import car\n",
    })
    bad = layers.room_violations(g)
    assert len(bad) == 2, bad
    assert "accelcal.sim.sensor.allan.nbk (accelcal.sim.sensor) imports accelcal.sim.vehicle.truth" in bad[0]
    assert "accelcal.sim.path.road (accelcal.sim.path) imports accelcal.sim.vehicle.car" in bad[1]


def test_no_import_cycle(graph):
    """Tarjan's strongly connected components over module edges; any component of more
    than one module is a cycle."""
    _, edges, _ = graph
    found = layers.cycles(edges)
    assert not found, found


#: Third-party modules that layers 0-2 may import inside a function, each for a start-up cost that
#: most commands need not pay. Measured as CPU seconds (user + sys) of ``python -c "import X"``, median
#: of 5, on the 2-core machine of 2026-12-25 while other jobs ran (its wall times were up to twice
#: these, so a wall figure depends on the day; CPU seconds less): matplotlib 0.24 s (only with
#: --plot), highway_env with gymnasium 0.9 s (only highway-env scenarios), ray (an optional extra).
#: The CLI's commands import their implementation inside ``run()``: cli.py imports every command to
#: build the parser, and ``accelcal --help`` (0.36 s, the interpreter included) does not pay torch
#: (1.7 s), scipy.signal (1.0 s), rerun (0.5 s) and the rest.
LAZY_ALLOWED = ("matplotlib", "highway_env", "gymnasium", "ray")
#: (module, imported module) pairs of the package with a measured reason to stay inside a function.
#: scipy.signal: 1.0 s of CPU at import (the figures above); quality.py is read by every drive load, and
#: only a downsampling ``import --resample`` needs the anti-alias filter.
LAZY_EDGES: set[tuple[str, str]] = {("accelcal.core.quality", "scipy.signal")}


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
    """The rules themselves, on made-up modules: the calibrator importing the viewer inside a function
    (an arrow up), the simulator importing the calibrator (sideways), and two calibrator modules that
    import each other (a cycle, one of them through a relative import) are each caught; a clean
    arrow down is not."""
    g = _made_up(tmp_path, {
        "accelcal.calib.m": "def f():\n    from accelcal.viewer import x\nfrom . import sibling\n",
        "accelcal.calib.sibling": "import accelcal.calib.m\nfrom accelcal.core.errors import BadInput\n",
        "accelcal.sim.s": "from accelcal.calib.sibling import y\n",
        "accelcal.viewer": "", "accelcal.core.errors": "",
    })
    assert g.edges["accelcal.calib.m"] == {"accelcal.viewer": 2, "accelcal.calib.sibling": 3}
    bad = layers.layer_violations(g)
    assert len(bad) == 2, bad
    assert "accelcal.calib.m (layer 1) imports accelcal.viewer (layer 2)" in bad[0]
    assert "accelcal.sim.s imports accelcal.calib.sibling: accelcal.sim and accelcal.calib stand side by side" in bad[1]
    assert layers.cycles(g.edges) == [["accelcal.calib.m", "accelcal.calib.sibling"]]
    del g.edges["accelcal.calib.sibling"]["accelcal.calib.m"]
    assert layers.cycles(g.edges) == []


def _readme_architecture(text: str) -> str:
    """The first fenced block of the README's "## Architecture" section."""
    m = re.search(r"^## Architecture\n(.*?)(?=^## |\Z)", text, re.S | re.M)
    assert m, "README.md has no '## Architecture' section"
    block = re.search(r"^```[^\n]*\n(.*?)^```", m.group(1), re.S | re.M)
    assert block, "README.md's Architecture section has no code block"
    return block.group(1)


def test_the_readme_architecture_is_what_the_code_prints(graph):
    """README's rooms and arrows are `python -m accelcal.core.layers` (`make architecture`), so they
    cannot drift from the imports; after an import between rooms changes, paste the new printout."""
    assert _readme_architecture(README.read_text()) == layers.architecture_text(layers.Graph(*graph))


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


#: What the calibrator may not name (issue 35): the truth part of a drive's record (accelcal.core.record:
#: the class, the list of truth metadata paths) and the metadata keys of the simulator's draws; calib/
#: receives drives through accelcal.core.record.calib_view, which strips them.
TRUTH_PART_NAMES = {"Truth", "TRUTH_META"}
TRUTH_META_KEYS = {"realized", "true_radius", "radius_error", "tracking", "rectification", "synthetic",
                   "turn_on_true", "start_c", "end_c"}


def _truth_reads(path) -> list[str]:
    """Each place in the module at ``path`` that reaches for a drive's truth part: an import of
    TRUTH_PART_NAMES, ``<x>.record.truth`` / ``<record>.truth``, or a TRUTH_META_KEYS string used as a key
    (a subscript, a ``.get``/``.pop``/``in`` argument)."""
    tree = ast.parse(path.read_text(), str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").endswith("core.record"):
            out += [f"{path}:{node.lineno}: imports {a.name}" for a in node.names if a.name in TRUTH_PART_NAMES]
        if isinstance(node, ast.Attribute) and node.attr in TRUTH_PART_NAMES:
            out.append(f"{path}:{node.lineno}: reads .{node.attr}")
        if isinstance(node, ast.Attribute) and node.attr == "truth" and (
                (isinstance(node.value, ast.Attribute) and node.value.attr == "record")
                or (isinstance(node.value, ast.Name) and "rec" in node.value.id)):
            out.append(f"{path}:{node.lineno}: reads the record's truth part")
        keys = []
        if isinstance(node, ast.Subscript):
            keys.append(node.slice)
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr in ("get", "pop"):
            keys += node.args[:1]
        elif isinstance(node, ast.Compare) and any(isinstance(op, (ast.In, ast.NotIn)) for op in node.ops):
            keys.append(node.left)
        out += [f"{path}:{node.lineno}: metadata key {k.value!r}" for k in keys
                if isinstance(k, ast.Constant) and k.value in TRUTH_META_KEYS]
    return out


def test_the_calibrator_cannot_reach_the_truth(graph, tmp_path):
    """calib/ reads no truth part of a drive (issue 35; tests/test_truth_poisoning.py shows it on the
    numbers): no import of the record's truth class, no ``record.truth``, no key of the simulator's draws.
    The rule first catches one made-up module of each kind."""
    bad_code = {"imp.py": "from accelcal.core.record import Truth\n",
                "attr.py": "def f(d):\n    return d.record.truth.turn_on()\n",
                "key.py": "def f(d):\n    return d.meta['sensor'].get('realized')\n",
                "sub.py": "def f(d):\n    return d.meta['encoder']['true_radius']\n"}
    for name, code in bad_code.items():
        (tmp_path / name).write_text(code)
        assert _truth_reads(tmp_path / name), name
    (tmp_path / "ok.py").write_text("def f(d, columns):\n    return d.record.sensor.name, columns.truth\n")
    assert not _truth_reads(tmp_path / "ok.py")
    mods, *_ = graph
    bad = [hit for m, p in mods.items() if m == "accelcal.calib" or m.startswith("accelcal.calib.")
           for hit in _truth_reads(p)]
    assert not bad, "\n".join(bad)
