"""Every parameter and return value of the public API is annotated, and mypy passes.

The public objects are those of ``tests/test_docstrings.py``: the names in
``mk3s_control.__all__`` and in the ``__all__`` of every public module (no ``_`` in its
dotted name), with the public methods (and ``__init__`` / ``__call__``) of the public
classes, properties included.  For each one, ``inspect.signature`` must show an annotation
on every parameter but ``self`` / ``cls`` and on the return value.

The package ships ``py.typed`` (PEP 561), so its annotations are a promise to type
checkers; ``test_mypy_passes`` runs ``python -m mypy`` with the ``[tool.mypy]`` settings of
pyproject.toml and asserts a clean exit.

There is no allow-list: the one possible exception is ``PENDING`` (empty now), whole modules
left unannotated for a while, e.g. while another branch edits them.  A pending module is
checked by neither test until it leaves the set: mypy skips its errors through a matching
``ignore_errors`` override in pyproject.toml (held equal to ``PENDING`` here), and
``test_pending_modules_still_need_work`` fails as soon as a pending module is complete, so
that the entry is removed.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import inspect
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

import mk3s_control

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]

#: Modules left unannotated for a while (e.g. being edited on another branch), as
#: "mk3s_control.<module>"; each needs the matching ``ignore_errors`` override in
#: pyproject.toml.  Empty: every module is annotated and checked.
PENDING: frozenset[str] = frozenset()

_EMPTY = inspect.Parameter.empty
_METHODS = ("__init__", "__call__")


def _public_modules():
    names = ["mk3s_control"]
    for info in pkgutil.walk_packages(mk3s_control.__path__, "mk3s_control."):
        if not any(part.startswith("_") for part in info.name.split(".")):
            names.append(info.name)
    return [importlib.import_module(name) for name in sorted(names)]


def _own_callables(cls):
    """Yield (name, function) for the methods and property getters a class defines."""
    for name, attr in vars(cls).items():
        if name.startswith("_") and name not in _METHODS:
            continue
        if isinstance(attr, classmethod | staticmethod):
            yield name, attr.__func__
        elif isinstance(attr, property):
            yield name, attr.fget
        elif inspect.isfunction(attr):
            yield name, attr


def _public_callables():
    """Return {qualified name: (function, module that defines it)}."""
    found = {}
    for module in _public_modules():
        for name in getattr(module, "__all__", ()):
            obj = getattr(module, name)
            home = getattr(obj, "__module__", "") or ""
            if not home.startswith("mk3s_control"):
                continue
            if inspect.isfunction(inspect.unwrap(obj)):  # unwrap: e.g. an lru_cache
                func = inspect.unwrap(obj)
                found[f"{home}.{func.__qualname__}"] = (func, home)
            elif inspect.isclass(obj):
                for _, func in _own_callables(obj):
                    func = inspect.unwrap(func)
                    found[f"{home}.{func.__qualname__}"] = (func, home)
    return found


def missing_annotations(func) -> list[str]:
    """Return the parameters of ``func`` without an annotation (``return`` for the result)."""
    sig = inspect.signature(func)
    missing = [
        p.name
        for i, p in enumerate(sig.parameters.values())
        if p.annotation is _EMPTY and not (i == 0 and p.name in ("self", "cls"))
    ]
    if sig.return_annotation is _EMPTY:
        missing.append("return")
    return missing


PUBLIC = _public_callables()
CHECKED = sorted(q for q, (_, home) in PUBLIC.items() if home not in PENDING)


@pytest.mark.parametrize("qualname", CHECKED)
def test_every_parameter_and_result_is_annotated(qualname):
    func = PUBLIC[qualname][0]
    missing = missing_annotations(func)
    assert not missing, f"{qualname}: not annotated: {missing}"


def _defined_in(module):
    """Yield the public functions and methods a module defines, in __all__ or not."""
    for name, obj in vars(module).items():
        if name.startswith("_") or getattr(obj, "__module__", None) != module.__name__:
            continue
        if inspect.isfunction(inspect.unwrap(obj)):
            yield inspect.unwrap(obj)
        elif inspect.isclass(obj):
            yield from (inspect.unwrap(func) for _, func in _own_callables(obj))


def test_pending_modules_still_need_work():
    # a pending module whose public functions and methods are all annotated (those in its
    # __all__ and the helpers other modules import) leaves PENDING and the pyproject
    # override, so that its annotations and its mypy errors are checked
    done = []
    for name in sorted(PENDING):
        funcs = list(_defined_in(importlib.import_module(name)))
        if not any(missing_annotations(f) for f in funcs):
            done.append(name)
    assert not done, f"annotated completely; remove from PENDING and the mypy override: {done}"


def test_pending_matches_the_mypy_override():
    with open(ROOT / "pyproject.toml", "rb") as fh:
        mypy = tomllib.load(fh)["tool"]["mypy"]
    ignored = set()
    for override in mypy.get("overrides", []):
        if override.get("ignore_errors"):
            modules = override["module"]
            ignored.update([modules] if isinstance(modules, str) else modules)
    assert ignored == set(PENDING)
    for name in PENDING:
        importlib.import_module(name)  # a real module, spelled right


def test_the_checker_sees_missing_annotations():
    def bare(a, b: int, *args, c=1, **kwargs):
        pass

    def full(a: float, *args: int, **kwargs: str) -> None:
        pass

    class Thing:
        def method(self, x: float) -> float:
            return x

    assert missing_annotations(bare) == ["a", "args", "c", "kwargs", "return"]
    assert missing_annotations(full) == []
    assert missing_annotations(Thing.method) == []
    assert missing_annotations(Thing().method) == []


def test_the_walk_finds_the_public_api():
    # spot checks: a top-level function, a method, a classmethod, a property, a dataclass's
    # generated __init__, a nested package's module and a function behind an lru_cache
    for name in (
        "mk3s_control.models.kinematics.forward_kinematics",
        "mk3s_control.models.kinematics.Arm.of",
        "mk3s_control.trajectory.Trajectory.to_csv",
        "mk3s_control.trajectory.Trajectory.__init__",
        "mk3s_control.models.compensator.GotoCoefficients.num",
        "mk3s_control.planner.path.ObjectivePath.point_at",
        "mk3s_control.realarm.learning.learning_cutoff",
    ):
        assert name in CHECKED, name
    assert dataclasses.is_dataclass(mk3s_control.Trajectory)
    assert len(CHECKED) > 100


# slow: mypy over the whole package (~17 CPU s in a clean clone, which has no cache); a type
# check of part of it proves less, and the annotations' own tests above are the fast part
@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("mypy") is None, reason="no mypy (extra 'test')")
def test_mypy_passes():
    # [tool.mypy] in pyproject.toml names the files and the settings; ~10 s without mypy's
    # cache (.mypy_cache in the repository root), ~1 s with it
    proc = subprocess.run(
        [sys.executable, "-m", "mypy"], cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
