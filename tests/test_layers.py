"""The package's layers depend one way, and no two modules import each other.

Read from the source itself (every ``import`` / ``from ... import`` statement, at any depth,
including those inside functions), so a new module or a lazy import cannot slip past:

    geometry  <  mission  <  mavlink  <  flight  <  commands  (<  cli, the package root)

``errors`` and ``progress`` sit below everything and import no layer.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "uavspline"
LAYERS = ["geometry", "mission", "mavlink", "flight", "commands"]
BASE = {"uavspline.errors", "uavspline.progress"}
TOP = {"uavspline", "uavspline.cli", "uavspline.__main__"}


def _module_name(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path, name: str) -> set[str]:
    tree = ast.parse(path.read_text(), str(path))
    pkg = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.split(".")[0] == "uavspline")
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[: len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.split(".")[0] != "uavspline":
                continue
            out.add(mod)
            for a in node.names:  # `from uavspline.mission import formats` imports a module
                out.add(f"{mod}.{a.name}")
    return out


def _graph() -> dict[str, set[str]]:
    files = {_module_name(p): p for p in PKG.rglob("*.py") if "__pycache__" not in p.parts}
    graph = {}
    for name, path in files.items():
        deps = set()
        for imp in _imports(path, name):
            # the longest known module the name starts with (a name may be a function)
            while imp and imp not in files:
                imp = imp.rpartition(".")[0]
            if imp and imp != name:
                deps.add(imp)
        graph[name] = deps
    return graph


def _layer(name: str) -> int | None:
    parts = name.split(".")
    if name in BASE:
        return -1
    if name in TOP:
        return len(LAYERS)
    if len(parts) > 1 and parts[1] in LAYERS:
        return LAYERS.index(parts[1])
    return None


def test_every_module_is_in_a_layer():
    stray = sorted(n for n in _graph() if _layer(n) is None)
    assert not stray, f"modules outside the layers {LAYERS}: {stray}"


def test_layers_depend_one_way():
    graph = _graph()
    bad = []
    for a, deps in graph.items():
        la = _layer(a)
        for b in deps:
            lb = _layer(b)
            if la is None or lb is None:
                continue
            # a package's __init__ may be imported by its own modules (it is their parent)
            if lb > la and not (a.startswith(b + ".")):
                bad.append(f"{a} -> {b}")
    assert not bad, "imports against the layers: " + "; ".join(sorted(bad))


def test_no_import_cycles():
    graph = _graph()
    index, low, stack, on, cycles = {}, {}, [], set(), []

    def visit(v):  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w.startswith(v + ".") or v.startswith(w + "."):
                continue  # a package and its own modules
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

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert not cycles, f"import cycles: {cycles}"


@pytest.mark.parametrize("old, new", [
    ("uavspline.transfer", "uavspline.mavlink.transfer"),
    ("uavspline.formats", "uavspline.mission.formats"),
    ("uavspline.formats.wpl", "uavspline.mission.formats.wpl"),
    ("uavspline.pipeline", "uavspline.mission.pipeline"),
    ("uavspline.smooth", "uavspline.geometry.smooth"),
    ("uavspline.score", "uavspline.flight.score"),
])
def test_old_module_paths_still_import_the_same_module(old, new):
    import importlib

    assert importlib.import_module(old) is importlib.import_module(new)
    assert importlib.import_module(new).__spec__.name == new


def test_the_checker_sees_a_forbidden_arrow(tmp_path):
    # the checker itself can fail: a geometry module importing the mission layer is caught
    fake = tmp_path / "uavspline"
    (fake / "geometry").mkdir(parents=True)
    (fake / "mission").mkdir()
    (fake / "__init__.py").write_text("")
    (fake / "geometry" / "__init__.py").write_text("")
    (fake / "mission" / "__init__.py").write_text("")
    (fake / "mission" / "model.py").write_text("")
    (fake / "geometry" / "bad.py").write_text("def f():\n    from uavspline.mission.model import X\n")
    globals()["PKG"] = fake  # the checker reads this module's PKG
    try:
        with pytest.raises(AssertionError, match="geometry.bad -> uavspline.mission"):
            test_layers_depend_one_way()
    finally:
        globals()["PKG"] = Path(__file__).resolve().parents[1] / "uavspline"
