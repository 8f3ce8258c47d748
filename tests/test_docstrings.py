"""Every parameter of every public function, class and method is documented (numpydoc).

After python-control's ``docstrings_test.py``: the public objects are the names in
``mk3s_control.__all__`` and in the ``__all__`` of every public module (no ``_`` in its
dotted name), with the public methods of the public classes.  For each one, every parameter
of its signature must be an entry of the docstring's ``Parameters`` section (a dataclass may
document its fields under ``Attributes`` instead: they are its constructor's parameters).
The section is parsed here, in the numpydoc layout ruff's pydocstyle checks: a ``Parameters``
line, a line of dashes, then entries ``name : type`` at the section's indentation
(``x, y : float`` documents both, ``*args`` / ``**kwargs`` with or without stars).
"""

import dataclasses
import importlib
import inspect
import pkgutil
import re

import pytest

import mk3s_control

#: Objects whose docstrings may still miss parameters, with the parameters they miss: none.
#: An entry is an expected failure (strict: fixing it makes the entry fail until removed).
UNDOCUMENTED_ALLOWED: dict[str, list[str]] = {}

_HEADER = re.compile(r"^\s*-{3,}\s*$")


def _public_modules():
    names = ["mk3s_control"]
    for info in pkgutil.walk_packages(mk3s_control.__path__, "mk3s_control."):
        if not any(part.startswith("_") for part in info.name.split(".")):
            names.append(info.name)
    return [importlib.import_module(name) for name in sorted(names)]


def _qualname(obj):
    return f"{obj.__module__}.{obj.__qualname__}"


def _own_methods(cls):
    for name, attr in vars(cls).items():
        if name.startswith("_"):
            continue
        if isinstance(attr, classmethod | staticmethod):
            yield name, attr.__func__, isinstance(attr, classmethod)
        elif inspect.isfunction(attr):
            yield name, attr, True


def _public_objects():
    """Return {qualified name: (callable, its parameter names, docstring, sections)}."""
    found = {}
    for module in _public_modules():
        for name in getattr(module, "__all__", ()):
            obj = getattr(module, name)
            if not (inspect.isfunction(obj) or inspect.isclass(obj)):
                continue  # constants
            if not getattr(obj, "__module__", "").startswith("mk3s_control"):
                continue
            if inspect.isfunction(obj):
                found[_qualname(obj)] = (obj, _params(obj), ("Parameters",))
                continue
            sections = (
                ("Parameters", "Attributes") if dataclasses.is_dataclass(obj) else ("Parameters",)
            )
            init = obj.__init__
            if inspect.isfunction(init) and init.__module__.startswith("mk3s_control"):
                found[_qualname(obj)] = (obj, _params(init, bound=True), sections)
            elif dataclasses.is_dataclass(obj):  # generated __init__: the fields
                found[_qualname(obj)] = (obj, _params(init, bound=True), sections)
            for _, func, bound in _own_methods(obj):
                found[_qualname(func)] = (func, _params(func, bound=bound), ("Parameters",))
    return found


def _params(func, *, bound=False):
    params = list(inspect.signature(func).parameters.values())
    if bound and params and params[0].name in ("self", "cls"):
        params = params[1:]
    # a leading underscore marks a private field (e.g. a cache), not part of the API
    return [p.name for p in params if not p.name.startswith("_")]


def documented(doc, sections=("Parameters",)):
    """Return the parameter names a numpydoc docstring documents in the given sections."""
    lines = (doc or "").splitlines()
    names = set()
    k = 0
    while k < len(lines) - 1:
        title = lines[k].strip()
        if title in sections and _HEADER.match(lines[k + 1]):
            body = []
            k += 2
            while k < len(lines) and not (k + 1 < len(lines) and _HEADER.match(lines[k + 1])):
                body.append(lines[k])
                k += 1
            indent = min((len(b) - len(b.lstrip()) for b in body if b.strip()), default=0)
            for b in body:
                if b.strip() and len(b) - len(b.lstrip()) == indent:
                    head = b.strip().split(" : ")[0].rstrip(":")
                    names.update(n.strip().lstrip("*") for n in head.split(","))
        else:
            k += 1
    return names


PUBLIC = _public_objects()


def _missing(qualname):
    obj, params, sections = PUBLIC[qualname]
    have = documented(inspect.getdoc(obj), sections)
    return [p for p in params if p not in have]


def _cases():
    for qualname in sorted(PUBLIC):
        marks = []
        if qualname in UNDOCUMENTED_ALLOWED:
            marks = [pytest.mark.xfail(strict=True, reason="in UNDOCUMENTED_ALLOWED")]
        yield pytest.param(qualname, marks=marks, id=qualname)


@pytest.mark.parametrize("qualname", list(_cases()))
def test_every_parameter_is_documented(qualname):
    obj = PUBLIC[qualname][0]
    assert inspect.getdoc(obj), f"{qualname} has no docstring"
    missing = _missing(qualname)
    assert not missing, f"{qualname}: parameters not in its docstring: {missing}"


def test_the_allow_list_names_what_is_still_missing():
    # an entry for an object that is gone, or whose list is not what is missing, is stale
    for qualname, params in UNDOCUMENTED_ALLOWED.items():
        assert qualname in PUBLIC, f"{qualname} is not a public object any more"
        assert sorted(_missing(qualname)) == sorted(params), qualname


def test_the_parser_reads_numpydoc_sections():
    doc = inspect.cleandoc(
        """Summary.

        Parameters
        ----------
        a : float
            Text with ``b : int`` inside, indented deeper.
        b, c : int
        *args
        **kwargs : dict

        Returns
        -------
        d : float
        """
    )
    assert documented(doc) == {"a", "b", "c", "args", "kwargs"}
    assert documented(doc, ("Returns",)) == {"d"}
    assert documented("No sections.") == set()


def test_the_walk_finds_the_public_api():
    # spot checks: top-level functions, a method, a dataclass, a nested package's module
    for name in (
        "mk3s_control.models.kinematics.forward_kinematics",
        "mk3s_control.trajectory.Trajectory",
        "mk3s_control.trajectory.Trajectory.to_csv",
        "mk3s_control.planner.path.ObjectivePath",
    ):
        assert name in PUBLIC, name
    assert not any("._" in name.removeprefix("mk3s_control.") for name in PUBLIC)
    assert len(PUBLIC) > 50
