"""The package's layers: no import cycle, no import from a higher layer (issue 18).

Every import of every module counts: at module level, inside a function,
and under ``if TYPE_CHECKING:``.  The layer order is read from the package
docstring ("Layers, bottom to top: ..."), so the documentation and this
test cannot disagree.
"""

import ast
import re
from pathlib import Path

import pytest

import mk3s_control

PKG = Path(mk3s_control.__file__).parent
#: The loose modules of the package (the base layer), at most 12 with __init__ and __main__.
MAX_LOOSE = 12


def _layers() -> list[str]:
    doc = " ".join((mk3s_control.__doc__ or "").split())
    m = re.search(r"Layers, bottom to top: ([a-z, ]+)\.", doc)
    assert m, "the package docstring states no layer order"
    return [name.strip() for name in m[1].split(",")]


def _modules() -> dict[str, tuple[Path, bool]]:
    out = {}
    for path in PKG.rglob("*.py"):
        parts = ["mk3s_control", *path.relative_to(PKG).with_suffix("").parts]
        is_pkg = parts[-1] == "__init__"
        if is_pkg:
            parts = parts[:-1]
        out[".".join(parts)] = (path, is_pkg)
    return out


MODULES = _modules()


def _targets(name: str, is_pkg: bool, node: ast.Import | ast.ImportFrom) -> list[str]:
    if isinstance(node, ast.Import):
        found = [a.name for a in node.names]
    else:
        if node.level:
            base = name.split(".") if is_pkg else name.split(".")[:-1]
            base = base[: len(base) - (node.level - 1)]
            mod = ".".join(base + ([node.module] if node.module else []))
        else:
            mod = node.module or ""
        found = []
        for alias in node.names:
            sub = f"{mod}.{alias.name}"
            found.append(sub if sub in MODULES else mod)
    out = []
    for target in found:
        if not (target == "mk3s_control" or target.startswith("mk3s_control.")):
            continue
        while target not in MODULES and "." in target:
            target = target.rsplit(".", 1)[0]
        out.append(target)
    return out


def _graph() -> dict[str, set[str]]:
    graph = {}
    for name, (path, is_pkg) in MODULES.items():
        deps = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                deps.update(t for t in _targets(name, is_pkg, node) if t != name)
        graph[name] = deps
    return graph


GRAPH = _graph()


def _layer(module: str, order: list[str]) -> int:
    if module in ("mk3s_control", "mk3s_control.__main__"):
        return len(order)  # the namespace itself, above every layer
    top = module.split(".")[1]
    return order.index(top) if top in order else order.index("base")


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_graph_parser_sees_every_kind_of_import(tmp_path):
    # the three kinds the rule covers, and a relative import, on a made-up module
    src = (
        "from typing import TYPE_CHECKING\n"
        "import mk3s_control.models.servo\n"
        "if TYPE_CHECKING:\n    from mk3s_control.config import Config\n"
        "def f():\n    from ..planner import lines\n"
    )
    deps = set()
    for node in ast.walk(ast.parse(src)):
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            deps.update(_targets("mk3s_control.closedloop.x", False, node))
    assert deps == {
        "mk3s_control.models.servo",
        "mk3s_control.config",
        "mk3s_control.planner.lines",
    }


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle():
    assert _cycles(GRAPH) == []


def test_every_module_is_in_a_stated_layer():
    order = _layers()
    subpackages = {p.name for p in PKG.iterdir() if (p / "__init__.py").exists()}
    assert subpackages == set(order) - {"base"}, "a subpackage is missing from the layer order"


@pytest.mark.parametrize("module", sorted(GRAPH))
def test_no_import_from_a_higher_layer(module):
    order = _layers()
    mine = _layer(module, order)
    higher = sorted(d for d in GRAPH[module] if _layer(d, order) > mine)
    assert not higher, f"{module} (layer {order[min(mine, len(order) - 1)]}) imports {higher}"


def test_at_most_twelve_loose_modules():
    loose = sorted(p.name for p in PKG.glob("*.py"))
    assert len(loose) <= MAX_LOOSE, loose


@pytest.mark.parametrize(
    "package", sorted(p.name for p in PKG.iterdir() if (p / "__init__.py").exists())
)
def test_every_subpackage_says_what_it_may_import(package):
    doc = ast.get_docstring(ast.parse((PKG / package / "__init__.py").read_text()))
    assert doc and "May import" in doc, package
    assert f"Layer {_layers().index(package)}." in doc, package
