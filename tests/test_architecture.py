"""The import graph of luxsim: no circles, no import from a lower layer to a higher one.

Parsed with ``ast`` from the sources (so imports inside functions count too; imports under
``if TYPE_CHECKING:`` are type hints only and do not).  The layers, lowest first, are the
contract written in docs/architecture.md ("Layers").
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
PACKAGES = {"luxsim": REPO / "luxsim", "luxsim_cli": REPO / "cli", "luxsim_validation": REPO / "validation"}

#: (module-name prefix, layer); the longest matching prefix wins.
LAYERS: list[tuple[str, int]] = [
    ("luxsim._version", 0), ("luxsim.errors", 0),
    ("luxsim.scene", 1), ("luxsim.sampling", 1), ("luxsim.seeds", 1), ("luxsim.output_set", 1),
    ("luxsim.dask_client", 1),
    ("luxsim.spectral", 2), ("luxsim.photometry", 2), ("luxsim.quality", 2), ("luxsim.grids", 2), ("luxsim.floorplan", 2), ("luxsim.isolux", 2),
    ("luxsim.mesh", 2), ("luxsim.cluster", 2), ("luxsim.raycast", 2), ("luxsim.processes", 2), ("luxsim.render", 2), ("luxsim.error_budget", 2), ("luxsim.stat_intervals", 3),
    ("luxsim.shading", 2), ("luxsim.tonemap", 2), ("luxsim.camera", 2),
    ("luxsim.texture_sampling", 2), ("luxsim.patch_textures", 2),
    ("luxsim.usd", 3), ("luxsim.usd.stage_options", 3), ("luxsim.usd.shaping_attrs", 3),
    ("luxsim.usd.materials", 3), ("luxsim.usd.textures", 3),
    ("luxsim.luminaires", 3), ("luxsim.luminaires.shaping", 3), ("luxsim.luminaires.openings", 3), ("luxsim.transport", 3), ("luxsim.transport.light_culling", 3), ("luxsim.radiosity", 3), ("luxsim.hierarchy", 3),
    ("luxsim.observers", 2), ("luxsim.requirements", 2),
    ("luxsim.gather", 3), ("luxsim.scene_checks", 3),
    ("luxsim.prepared", 4), ("luxsim.regather", 4), ("luxsim.memory_guard", 4), ("luxsim.results", 4), ("luxsim.target", 4), ("luxsim.energy", 4), ("luxsim.report", 4),
    ("luxsim.glare", 4), ("luxsim.cylindrical", 4), ("luxsim.maintenance", 4), ("luxsim.room_surfaces", 4),
    ("luxsim.metrics", 4), ("luxsim.view", 4),
    ("luxsim.pipeline", 5),
    ("luxsim.calibration", 6), ("luxsim.export", 6), ("luxsim.tradeoff", 6), ("luxsim.batch", 6), ("luxsim.baking", 6), ("luxsim.plot_png", 2),
    ("luxsim.examples", 7), ("luxsim", 7),
    ("luxsim_validation", 8), ("luxsim_cli", 9),
]


def _module_name(pkg: str, root: Path, path: Path) -> str:
    rel = path.relative_to(root).with_suffix("")
    parts = [pkg] + list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or \
        (isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST, module: str, is_pkg: bool, modules: frozenset[str] = frozenset()) -> set[str]:
    """Absolute names of the modules imported anywhere in a module's tree.

    ``from pkg import name`` counts as an import of ``pkg.name`` when that is one of ``modules``
    (a submodule), else of ``pkg``.
    """
    out: set[str] = set()
    base = module.split(".") if is_pkg else module.split(".")[:-1]

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                head = base[:len(base) - (node.level - 1)]
                target = ".".join(head + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            subs = {f"{target}.{a.name}" for a in node.names} & modules  # "from . import spectral"
            out.update(subs)
            if len(subs) < len(node.names):
                out.add(target)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return out


def _graph() -> dict[str, set[str]]:
    files = {}
    for pkg, root in PACKAGES.items():
        for path in root.rglob("*.py"):
            if "reference" in path.parts or path.name.startswith("make_") or path.name == "build_usd.py":
                continue  # stand-alone generator scripts, not imported by the package
            files[_module_name(pkg, root, path)] = path
    graph = {}
    names = frozenset(files)
    for name, path in files.items():
        found = _imports(ast.parse(path.read_text()), name, path.name == "__init__.py", names)
        graph[name] = {m for m in found if m in files and m != name}
    return graph


def layer(module: str) -> int:
    best = max((p for p, _ in LAYERS if module == p or module.startswith(p + ".")), key=len, default=None)
    assert best is not None, f"{module} has no layer: add it to LAYERS and docs/architecture.md"
    return dict(LAYERS)[best]


GRAPH = _graph()


def test_every_module_has_a_layer():
    for m in GRAPH:
        layer(m)


def test_no_import_from_a_lower_layer_to_a_higher_one():
    bad = [f"{a} (layer {layer(a)}) imports {b} (layer {layer(b)})"
           for a, deps in GRAPH.items() for b in deps
           if layer(b) > layer(a) and not b.startswith(a + ".")]  # a package may import its own modules
    assert not bad, "\n".join(sorted(bad))


def test_no_import_cycles():
    """Depth-first search for a back edge (a package's own __init__ re-exporting its modules is
    not a cycle: the edge package -> submodule is dropped)."""
    g = {a: {b for b in deps if not b.startswith(a + ".")} for a, deps in GRAPH.items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def dfs(u: str) -> list[str] | None:
        state[u] = 1
        stack.append(u)
        for v in sorted(g.get(u, ())):
            if state.get(v) == 1:
                return stack[stack.index(v):] + [v]
            if v not in state:
                found = dfs(v)
                if found:
                    return found
        state[u] = 2
        stack.pop()
        return None

    for node in sorted(g):
        if node not in state:
            cycle = dfs(node)
            assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_only_luxsim_usd_imports_pxr_and_the_product_imports_neither_cli_nor_validation():
    for pkg, root in [("luxsim", PACKAGES["luxsim"])]:
        for path in root.rglob("*.py"):
            name = _module_name(pkg, root, path)
            mods = _imports(ast.parse(path.read_text()), name, path.name == "__init__.py")
            if not name.startswith(("luxsim.usd", "luxsim.examples")):
                assert not any(m == "pxr" or m.startswith("pxr.") for m in mods), f"{name} imports pxr"
            assert not any(m.startswith(("luxsim_cli", "luxsim_validation")) for m in mods), name


@pytest.mark.parametrize("edge", [("luxsim.transport.formfactors", "luxsim.transport.hemicube"),
                                  ("luxsim.gather", "luxsim.raycast")])
def test_graph_sees_known_edges(edge):
    """The parser is not vacuous: edges that must exist are found."""
    a, b = edge
    assert b in GRAPH[a]


def test_public_api_has_real_signatures():
    """luxsim.solve / prepare / read_stage / PreparedScene.evaluate take named parameters (no
    *args / **kwargs), and solve and prepare name every quality knob."""
    import dataclasses
    import inspect

    import luxsim
    from luxsim.quality import Quality
    knobs = {f.name for f in dataclasses.fields(Quality)} - {"name"}
    for fn in (luxsim.solve, luxsim.prepare, luxsim.read_stage, luxsim.PreparedScene.evaluate):
        kinds = {p.kind for p in inspect.signature(fn).parameters.values()}
        assert not kinds & {inspect.Parameter.VAR_POSITIONAL, inspect.Parameter.VAR_KEYWORD}, fn
    for fn in (luxsim.solve, luxsim.prepare):
        assert knobs <= set(inspect.signature(fn).parameters), knobs - set(inspect.signature(fn).parameters)
    assert luxsim.__version__ and set(luxsim.__all__) >= {"solve", "prepare", "PreparedScene", "read_stage"}
