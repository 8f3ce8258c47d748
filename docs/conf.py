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


def _api_pages() -> None:
    """Write docs/api/<module>.md: each public module's own public names (no re-exports twice)."""
    import importlib
    import inspect
    import pkgutil
    import re

    out = DOCS / "api"
    if out.exists():
        shutil.rmtree(out)
    out.mkdir()
    names = []
    for info in pkgutil.walk_packages(mk3s_control.__path__, "mk3s_control."):
        if any(p.startswith("_") for p in info.name.split(".")):
            continue
        module = importlib.import_module(info.name)
        source = inspect.getsource(module)
        own = []
        for name in getattr(module, "__all__", ()):
            obj = getattr(module, name)
            if inspect.isfunction(obj) or inspect.isclass(obj):
                if obj.__module__ == info.name:
                    own.append(name)
            elif re.search(rf"^{re.escape(name)}\s*[:=]", source, re.M):
                own.append(name)  # a constant assigned here
        lines = [f"# `{info.name}`", "", "```{eval-rst}", f".. automodule:: {info.name}"]
        lines += [f"   :members: {', '.join(own)}" if own else "   :no-members:", "```", ""]
        (out / f"{info.name}.md").write_text("\n".join(lines), encoding="utf-8")
        names.append(info.name)
    (out / "index.md").write_text(
        "# API reference\n\nEvery public module; each page documents the names the module "
        "defines (a package's re-exports are documented where they are defined).\n\n"
        "```{toctree}\n:maxdepth: 1\n\n" + "\n".join(names) + "\n```\n",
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
