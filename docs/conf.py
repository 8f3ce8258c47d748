"""Sphinx configuration: ``python -m sphinx -W -b html docs <dir>`` (extra ``docs``).

The pages are Markdown (MyST); the API reference comes from the numpydoc
docstrings; ``configuration.md`` is generated from the schema (and held to it
by ``tests/test_config.py``); the notebooks are copied from ``notebooks/`` into
``docs/notebooks/`` (a build folder, not committed) and rendered with their
outputs by MyST-NB.

Notebook execution: if ``MK3S_EXECUTED_NOTEBOOKS`` names a folder holding the
notebooks as the test suite executed them (``tests/test_notebooks.py`` writes
them there when the variable is set, as ``.ci/run`` does), a copy whose source
is unchanged (same SHA-256) is used with its outputs and not run again; any
other notebook is executed here, cached in the output folder by jupyter-cache.
"""

import hashlib
import json
import os
import shutil
from pathlib import Path

import mk3s_control

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent

project = "mk3s_control"
author = "mk3s_control developers"
copyright = "mk3s_control developers"  # noqa: A001 - Sphinx's name
version = release = mk3s_control.__version__

extensions = [
    "myst_nb",
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "numpydoc",
]
source_suffix = {".md": "myst-nb", ".ipynb": "myst-nb", ".rst": "restructuredtext"}
exclude_patterns = ["_build", "**/.ipynb_checkpoints"]
myst_enable_extensions = ["dollarmath"]
myst_heading_anchors = 3

autodoc_default_options = {"members": True, "member-order": "bysource"}
# The numpydoc sections state the types (with shapes and units); the annotations, for type
# checkers, say the same and would repeat them, some naming types imported only under
# TYPE_CHECKING that autodoc could not resolve.
autodoc_typehints = "none"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

html_theme = "furo"
html_title = f"mk3s_control {release}"

nb_execution_mode = "cache"
nb_execution_timeout = 600
nb_execution_raise_on_error = True
nb_merge_streams = True


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _copy_notebooks() -> None:
    """Copy notebooks/*.ipynb to docs/notebooks/, executed copies where the tests made them."""
    out = DOCS / "notebooks"
    if out.exists():
        shutil.rmtree(out)
    out.mkdir()
    executed = os.environ.get("MK3S_EXECUTED_NOTEBOOKS")
    for src in sorted((ROOT / "notebooks").glob("*.ipynb")):
        digest = _sha256(src)
        nb = json.loads(src.read_text(encoding="utf-8"))
        if executed:
            done = Path(executed) / src.name
            if done.is_file():
                run = json.loads(done.read_text(encoding="utf-8"))
                if run.get("metadata", {}).get("mk3s_source_sha256") == digest:
                    nb = run
                    nb["metadata"]["mystnb"] = {"execution_mode": "off"}
        # links written for the repository (notebooks/ next to docs/) point into docs/ here
        text = json.dumps(nb, indent=1, ensure_ascii=False).replace("](../docs/", "](../")
        (out / src.name).write_text(text + "\n", encoding="utf-8")


_copy_notebooks()


def _own_names(module) -> list[str]:
    """Return the public names a module defines itself (re-exports are documented elsewhere)."""
    import inspect
    import re

    source = inspect.getsource(module)
    own = []
    for name in getattr(module, "__all__", ()):
        obj = getattr(module, name)
        if inspect.isfunction(obj) or inspect.isclass(obj):
            if obj.__module__ == module.__name__:
                own.append(name)
        elif re.search(rf"^{re.escape(name)}\s*[:=]", source, re.M):
            own.append(name)  # a constant assigned here
    return own


def _where(obj_name: str, module) -> str:
    """Return a cross-reference to a re-exported name, at the module that defines it."""
    import inspect

    obj = getattr(module, obj_name)
    if inspect.isclass(obj):
        return f"{{py:class}}`~{obj.__module__}.{obj_name}`"
    if inspect.isfunction(obj):
        return f"{{py:func}}`~{obj.__module__}.{obj_name}`"
    return f"`{obj_name}`"


def _automodule(name: str, own: list[str]) -> list[str]:
    members = f"   :members: {', '.join(own)}" if own else "   :no-members:"
    return ["```{eval-rst}", f".. automodule:: {name}", members, "```", ""]


def _api_pages() -> None:
    """Write docs/api/: a page for the namespace and one a layer, its modules in sections.

    The layers are the package docstring's ("Layers, bottom to top: ..."); each
    subpackage's page opens with its docstring and lists its public names first.
    The command line's internals (:mod:`mk3s_control.cli`) are left out: its
    reference is ``mk3s-control --help`` and docs/usage.md.
    """
    import importlib
    import pkgutil
    import re

    out = DOCS / "api"
    if out.exists():
        shutil.rmtree(out)
    out.mkdir()
    doc = " ".join((mk3s_control.__doc__ or "").split())
    layers = [
        s.strip() for s in re.search(r"Layers, bottom to top: ([a-z, ]+)\.", doc)[1].split(",")
    ]
    modules: dict[str, list[str]] = {layer: [] for layer in layers}
    for info in pkgutil.walk_packages(mk3s_control.__path__, "mk3s_control."):
        parts = info.name.split(".")
        if any(p.startswith("_") for p in parts):
            continue
        layer = parts[1] if parts[1] in modules else "base"
        if info.name != f"mk3s_control.{layer}":
            modules[layer].append(info.name)
    # the namespace: its docstring, then the names it re-exports, linked where defined
    lines = ["# `mk3s_control`", ""] + _automodule("mk3s_control", [])
    lines += ["## Public names", ""]
    lines += [f"- {_where(n, mk3s_control)}" for n in sorted(mk3s_control.__all__)] + [""]
    (out / "mk3s_control.md").write_text("\n".join(lines), encoding="utf-8")
    pages = ["mk3s_control"]
    for layer in layers:
        if layer == "cli":
            continue
        if layer == "base":
            lines = ["# Base modules", ""]
            lines += [
                "The loose modules of `mk3s_control`, the bottom layer: every other layer "
                "may import them, and they import nothing above them.",
                "",
            ]
        else:
            pkg = importlib.import_module(f"mk3s_control.{layer}")
            lines = [f"# `mk3s_control.{layer}`", ""] + _automodule(pkg.__name__, _own_names(pkg))
            reexported = [n for n in getattr(pkg, "__all__", ()) if n not in _own_names(pkg)]
            if reexported:
                lines += ["## Public names", ""]
                lines += [f"- {_where(n, pkg)}" for n in sorted(reexported)] + [""]
        for name in sorted(modules[layer]):
            module = importlib.import_module(name)
            lines += [f"## `{name}`", ""] + _automodule(name, _own_names(module))
        (out / f"{layer}.md").write_text("\n".join(lines), encoding="utf-8")
        pages.append(layer)
    (out / "index.md").write_text(
        "# API reference\n\nThe namespace `mk3s_control`, then one page a layer, bottom to top "
        "(each subpackage may import only the layers before it). A name is documented in the "
        "module that defines it; a package's re-exports link there.\n\n"
        "```{toctree}\n:maxdepth: 2\n\n" + "\n".join(pages) + "\n```\n",
        encoding="utf-8",
    )


_api_pages()


def _html_anchors_to_targets(app, docname, source):
    """Turn chapter.md's ``<a id="x"></a>`` anchors (for GitHub) into MyST targets ``(x)=``."""
    import re

    source[0] = re.sub(r'^<a id="([^"]+)"></a>$', r"(\1)=", source[0], flags=re.M)


def setup(app):
    """Register the anchor conversion."""
    app.connect("source-read", _html_anchors_to_targets)
