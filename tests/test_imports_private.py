"""Meta-test: no module of mk3s_control uses another module's private names.

The rule (house style): no private name (``_x``) is imported from another
module, and no private submodule of another package is imported (e.g.
``mk3s_control.optimal`` must not import ``mk3s_control.planner._joint``);
a package may use its own private submodules.  Shared helpers are public
modules.  The check reads every file's syntax tree, so lazy imports inside
functions count too, and so does ``module._name`` on an imported module.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "mk3s_control"


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _module_name(path: Path, root: Path) -> str:
    rel = path.relative_to(root).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _package_of(path: Path, root: Path) -> str:
    """The package a file belongs to (itself for an __init__.py)."""
    mod = _module_name(path, root)
    return mod if path.name == "__init__.py" else mod.rpartition(".")[0]


def _is_local_module(dotted: str, root: Path) -> bool:
    base = root.joinpath(*dotted.split("."))
    return base.with_suffix(".py").is_file() or (base / "__init__.py").is_file()


def _resolve(node: ast.ImportFrom, path: Path, root: Path) -> str:
    if node.level == 0:
        return node.module or ""
    base = _package_of(path, root).split(".")
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _private_part(dotted: str, own_package: str):
    """The first private component of ``dotted`` that lies outside ``own_package``, or None."""
    parts = dotted.split(".")
    for i, part in enumerate(parts):
        if _private(part):
            parent = ".".join(parts[:i])
            if parent != own_package:
                return part
    return None


def violations(path: Path, root: Path = ROOT) -> list[str]:
    """Return one line per private import or access in the file at ``path``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    own = _package_of(path, root)
    out = []
    modules = set()  # local names bound to imported modules
    for node in ast.walk(tree):
        where = f"{path.relative_to(root)}:{getattr(node, 'lineno', 0)}"
        if isinstance(node, ast.Import):
            for alias in node.names:
                part = _private_part(alias.name, own)
                if part:
                    out.append(f"{where}: import {alias.name} (private {part!r})")
                modules.add(alias.asname or alias.name.split(".")[0])
        elif isinstance(node, ast.ImportFrom):
            source = _resolve(node, path, root)
            part = _private_part(source, own)
            if part:
                out.append(f"{where}: from {source} import ... (private module {part!r})")
            for alias in node.names:
                if alias.name == "*":
                    out.append(f"{where}: from {source} import *")
                    continue
                target = f"{source}.{alias.name}"
                local = source.startswith("mk3s_control")
                submodule = local and _is_local_module(target, root)
                if _private(alias.name) and not (submodule and source == own):
                    kind = "private submodule" if submodule else "private name"
                    out.append(f"{where}: from {source} import {alias.name} ({kind})")
                if submodule or not local:
                    modules.add(alias.asname or alias.name)
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Attribute)
            and isinstance(node.value, ast.Name)
            and node.value.id in modules
            and _private(node.attr)
        ):
            out.append(f"{path.relative_to(root)}:{node.lineno}: {node.value.id}.{node.attr}")
    return out


FILES = sorted(PACKAGE.rglob("*.py"))


def test_the_package_has_modules():
    assert len(FILES) > 20  # the walk found the package, not an empty folder


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_no_private_names_from_other_modules(path):
    assert violations(path) == []


# ------------------------------------------------------------------ the checker itself
CASES = [
    # (file inside the package, source, number of violations)
    ("mk3s_control/optimal/solver.py", "from ..planner._joint import f\n", 1),
    ("mk3s_control/optimal/solver.py", "from ..planner import _joint\n", 1),
    ("mk3s_control/optimal/solver.py", "from ..planner.proposed import _check\n", 1),
    ("mk3s_control/optimal/solver.py", "import mk3s_control.planner._joint as j\n", 1),
    ("mk3s_control/optimal/solver.py", "from ..kinematics import Arm, _jacobian_function\n", 1),
    (
        "mk3s_control/optimal/solver.py",
        "def f():\n    from .. import kinematics\n    return kinematics._jacobian_function()\n",
        1,
    ),
    ("mk3s_control/optimal/solver.py", "from scipy.linalg import _flapack\n", 1),
    ("mk3s_control/optimal/solver.py", "from .joint_path import PlanPath\n", 0),
    ("mk3s_control/optimal/solver.py", "from __future__ import annotations\n", 0),
    ("mk3s_control/optimal/solver.py", "from ..kinematics import Arm\nArm.__name__\n", 0),
    # a package's own private submodule is allowed (not used today, but the rule permits it)
    ("mk3s_control/planner/lines.py", "from ._helpers import f\n", 0),
    ("mk3s_control/planner/lines.py", "from . import _helpers\n", 0),
]


@pytest.mark.parametrize(("where", "source", "expected"), CASES)
def test_the_checker_finds_private_imports(tmp_path, where, source, expected):
    # a miniature package: the snippet is written where its file would live
    for pkg in ("mk3s_control", "mk3s_control/planner", "mk3s_control/optimal"):
        (tmp_path / pkg).mkdir(parents=True, exist_ok=True)
        (tmp_path / pkg / "__init__.py").write_text("")
    for mod in ("planner/_joint.py", "planner/_helpers.py", "kinematics.py"):
        (tmp_path / "mk3s_control" / mod).write_text("")
    fake = tmp_path / where
    fake.write_text(source)
    found = violations(fake, tmp_path)
    assert len(found) == expected, found
