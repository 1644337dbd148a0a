"""The package's rooms and the import arrows between them, read from the source.

One walker for two readers: ``tests/test_layers.py`` checks the arrows against the layering rules
below, and ``python -m accelcal.core.layers`` (``make architecture``) prints the rooms with the
folders they live in and the arrows between them, the text of the README's "Architecture" section
(a test compares the two, so the section cannot drift from the code).

Why a folder column: ``pyproject.toml``'s ``package-dir`` maps ``sim/`` to ``accelcal.sim`` and
``calib/`` to ``accelcal.calib``, so a reader (or a tool) who follows imports without that map
finds ``accelcal/`` holding neither; the printout names both.

Why here, on the floor: the walk imports nothing of the package but its top ``__init__`` (through
:func:`importlib.util.find_spec`, to learn where each mapped folder is installed) and parses every
other module with :mod:`ast`, so it reaches no layer above it, and it ships with the package
(``python -m`` works wherever accelcal is installed, without the tests or the benchmarks).
"""
from __future__ import annotations

import ast
import importlib.util
import sys
from dataclasses import dataclass
from pathlib import Path

#: module-name prefix -> layer (the longest matching prefix wins); ``accelcal/__init__.py`` states them
LAYERS = {
    "accelcal": 0, "accelcal.core": 0, "accelcal.models": 0, "accelcal.scenarios": 0, "accelcal.sweeps": 0,
    "accelcal.sim": 1, "accelcal.calib": 1,
    "accelcal.evaluate": 2,
    "accelcal.viewer": 2,
    "accelcal.real": 2,
    "accelcal.cli": 3, "accelcal.commands": 3, "accelcal.__main__": 3,
}
#: packages of one layer that must not import each other: the simulator and the calibrator; the
#: evaluation layer and the viewer (the viewer is handed what it shows, the evaluation never draws)
SIDE_BY_SIDE = (("accelcal.sim", "accelcal.calib"), ("accelcal.evaluate", "accelcal.viewer"),
                ("accelcal.real", "accelcal.viewer"))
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
#: the packages walked (each found through its own spec: the editable finder of a checkout does not
#: list the mapped folders under ``accelcal.__path__``)
ROOTS = tuple(sorted(p for p in LAYERS if p not in ("accelcal.__main__", "accelcal.cli")))
#: the rooms the printout shows, top layer first: (name, module prefixes); a module belongs to the
#: room of its longest matching prefix, so ``accelcal.sim.pipeline`` is in ``sim`` and
#: ``accelcal.sim.sensor.allan.nbk`` in ``sim/sensor``. Named by folder, as a reader finds them.
ROOMS = (
    ("cli", ("accelcal.cli", "accelcal.commands", "accelcal.__main__")),
    ("evaluate", ("accelcal.evaluate",)),
    ("evaluate/stress", ("accelcal.evaluate.stress",)),
    ("viewer", ("accelcal.viewer",)),
    ("real", ("accelcal.real",)),
    ("sim", ("accelcal.sim",)),
    ("sim/path", ("accelcal.sim.path",)),
    ("sim/vehicle", ("accelcal.sim.vehicle",)),
    ("sim/sensor", ("accelcal.sim.sensor",)),
    ("sim/seeds", ("accelcal.sim.seeds",)),
    ("calib", ("accelcal.calib",)),
    ("core", ("accelcal", "accelcal.core")),
    ("data", ("accelcal.models", "accelcal.scenarios", "accelcal.sweeps")),
)


@dataclass(frozen=True)
class Graph:
    """The package's modules (import name -> source file), their arrows (module -> {imported module:
    first line}) and the imports that name a bare folder (``import sim``) instead of ``accelcal.sim``."""

    modules: dict[str, Path]
    edges: dict[str, dict[str, int]]
    foreign: list[str]


def modules() -> dict[str, Path]:
    """Every module of the installed package and its source file, found on disk (through the
    package-dir map) without importing any of them."""
    out: dict[str, Path] = {}
    for root in ROOTS:
        spec = importlib.util.find_spec(root)
        for folder in spec.submodule_search_locations or ():
            _walk(Path(folder), root, out)
    return dict(sorted(out.items()))


def _walk(folder: Path, name: str, out: dict[str, Path]) -> None:
    """The package ``name`` in ``folder`` and, below it, every module and subpackage (a folder with an
    ``__init__.py``), as :func:`pkgutil.walk_packages` lists them."""
    if not (folder / "__init__.py").is_file():
        return
    out[name] = folder / "__init__.py"
    for p in sorted(folder.iterdir()):
        if p.is_dir():
            _walk(p, f"{name}.{p.name}", out)
        elif p.suffix == ".py" and p.name != "__init__.py" and p.stem.isidentifier():
            out[f"{name}.{p.stem}"] = p


def imports(name: str, path: Path, known: set[str]) -> list[tuple[str, int, str]]:
    """(imported name, line, how) for each import statement of one module, those inside functions
    too (they hide the real graph), relative imports resolved."""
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


def build_graph(mods: dict[str, Path] | None = None) -> Graph:
    """The module graph of ``mods`` (default: the whole package): an arrow per imported module of
    the package (an imported name resolves to the module that defines it)."""
    mods = modules() if mods is None else mods
    known = set(mods)
    edges: dict[str, dict[str, int]] = {m: {} for m in mods}
    foreign: list[str] = []
    for m, p in mods.items():
        for target, line, _ in imports(m, p, known):
            top = target.split(".")[0]
            if top in ("sim", "calib", "models", "scenarios", "sweeps"):
                foreign.append(f"{p}:{line} imports {target!r}: the package's modules live under accelcal.")
            t = target
            while t not in known and "." in t:
                t = t.rsplit(".", 1)[0]
            if t in known and t != m and t.startswith("accelcal"):
                edges[m].setdefault(t, line)
    return Graph(mods, edges, foreign)


def layer(mod: str) -> tuple[int, str]:
    """(layer, the prefix of :data:`LAYERS` that gives it) of a module."""
    best = max((p for p in LAYERS if mod == p or mod.startswith(p + ".")), key=len)
    return LAYERS[best], best


def sim_room(mod: str) -> str | None:
    """The simulator room (a key of :data:`SIM_ROOMS`) a module belongs to, None outside the simulator."""
    hits = [r for r in SIM_ROOMS if mod == r or mod.startswith(r + ".")]
    return max(hits, key=len) if hits else None


def layer_violations(g: Graph) -> list[str]:
    """Each arrow that points up a layer, or sideways between packages of :data:`SIDE_BY_SIDE`."""
    bad = []
    for m, targets in g.edges.items():
        lm, pm = layer(m)
        for t, line in targets.items():
            lt, pt = layer(t)
            if lt > lm:
                bad.append(f"{g.modules[m]}:{line}: {m} (layer {lm}) imports {t} (layer {lt})")
            elif lt == lm and pm != pt and any(pm in s and pt in s for s in SIDE_BY_SIDE):
                bad.append(f"{g.modules[m]}:{line}: {m} imports {t}: {pm} and {pt} stand side by side")
    return bad


def room_violations(g: Graph) -> list[str]:
    """Each arrow from one simulator room to another that :data:`SIM_ROOMS` does not allow."""
    bad = []
    for m, targets in g.edges.items():
        rm = sim_room(m)
        for t, line in targets.items():
            rt = sim_room(t)
            if rm and rt and rt != rm and rt not in SIM_ROOMS[rm]:
                bad.append(f"{g.modules[m]}:{line}: {m} ({rm}) imports {t} ({rt})")
    return bad


def cycles(edges: dict[str, dict[str, int]] | dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components of a graph; each of more than one node is a cycle
    (sorted names). A node that imports itself has no arrow here (:func:`build_graph` drops it)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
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
                found.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


def inner_imports(path: Path) -> list[tuple[int, str]]:
    """(line, imported name) of each import inside a function or class of one module (module-level
    ``if TYPE_CHECKING:`` / ``try:`` blocks count as top level); a relative one starts with ``.``."""
    tree = ast.parse(path.read_text(), str(path))
    top = {id(n) for n in tree.body}
    for n in tree.body:
        if isinstance(n, (ast.If, ast.Try)):
            top |= {id(c) for c in ast.walk(n)}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.Import, ast.ImportFrom)) and id(node) not in top:
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or "."]
            out += [(node.lineno, n if not getattr(node, "level", 0) else "." + n) for n in names]
    return out


# -- the printout ----------------------------------------------------------------
def room_of(mod: str) -> str:
    """The :data:`ROOMS` name of a module: the room of its longest matching prefix."""
    best = max(((len(p), name) for name, prefixes in ROOMS for p in prefixes
                if mod == p or mod.startswith(p + ".")), default=None)
    if best is None:
        raise KeyError(f"{mod} is in no room of accelcal.core.layers.ROOMS")
    return best[1]


def _where(prefix: str, g: Graph, root: Path) -> str:
    """The folder (``sim/sensor/``) or file (``sim/seeds.py``) of a room's prefix, from the repository
    (or site-packages) root; a package whose folder holds nothing of its room but its ``__init__.py``
    beside another room's files (``accelcal/`` beside ``cli.py``) is shown as that file."""
    p = g.modules[prefix]
    if p.name != "__init__.py":
        return p.relative_to(root).as_posix()
    beside = [m for m, f in g.modules.items() if f.parent == p.parent and f.name != "__init__.py"]
    if beside and all(room_of(m) != room_of(prefix) for m in beside):
        return p.relative_to(root).as_posix()
    return f"{p.parent.relative_to(root).as_posix()}/"


def room_arrows(g: Graph) -> dict[str, set[str]]:
    """room -> the other rooms its modules import."""
    out: dict[str, set[str]] = {name: set() for name, _ in ROOMS}
    for m, targets in g.edges.items():
        for t in targets:
            if room_of(t) != room_of(m):
                out[room_of(m)].add(room_of(t))
    return out


def architecture_text(g: Graph | None = None) -> str:
    """The rooms (layer, folder on disk, import name) and the arrows between them, as measured."""
    g = build_graph() if g is None else g
    root = Path(g.modules["accelcal"]).parent.parent
    order = [name for name, _ in ROOMS]
    w = max(map(len, order))
    lines = ["rooms, top layer first (a module is in the room of the deepest folder that holds it):",
             f"  {'room':<{w}}  layer  folder on disk (import name)"]
    for name, prefixes in ROOMS:
        lay = layer(prefixes[0])[0]
        where = ", ".join(f"{_where(p, g, root)} ({p})" for p in prefixes if p in g.modules)
        lines.append(f"  {name:<{w}}  {lay:>5}  {where}")
    lines += ["", "arrows (room -> the rooms it imports, every import statement read, those inside functions too):"]
    arrows = room_arrows(g)
    for name in order:
        if arrows[name]:
            lines.append(f"  {name:<{w}} -> {', '.join(sorted(arrows[name], key=order.index))}")
    return "\n".join(lines) + "\n"


def main() -> int:
    """``python -m accelcal.core.layers``: the printout on stdout."""
    sys.stdout.write(architecture_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
