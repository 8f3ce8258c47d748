"""docs/chapter.md stays in step with the code: its test names exist, its anchors resolve."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHAPTER = ROOT / "docs" / "chapter.md"
#: Where the repository's text lives (the folders a user reads).
SOURCES = ["README.md", "mk3s_control", "tests", "notebooks", "benchmarks", "docs", "examples"]
TEXT_SUFFIXES = {".py", ".md", ".ipynb", ".toml"}


def _files():
    for name in SOURCES:
        path = ROOT / name
        if path.is_file():
            yield path
        else:
            yield from (p for p in path.rglob("*") if p.suffix in TEXT_SUFFIXES)


def _anchors():
    return set(re.findall(r'<a id="([^"]+)"></a>', CHAPTER.read_text(encoding="utf-8")))


def test_every_cited_test_exists():
    text = CHAPTER.read_text(encoding="utf-8")
    cited = set(re.findall(r"`(test_\w+\.py)::(test_\w+)`", text))
    assert len(cited) > 30
    for module, name in sorted(cited):
        source = (ROOT / "tests" / module).read_text(encoding="utf-8")
        assert re.search(rf"^def {name}\(", source, re.M), f"{module}::{name} is not a test"


def test_every_anchor_link_resolves():
    anchors = _anchors()
    text = CHAPTER.read_text(encoding="utf-8")
    for target in re.findall(r"\]\(#([^)]+)\)", text):
        assert target in anchors, f"docs/chapter.md links #{target}, which it does not define"
    # references from the code, the tests and the notebooks to a section of the page
    for path in _files():
        for target in re.findall(r"docs/chapter\.md#([A-Za-z0-9-]+)", path.read_text("utf-8")):
            assert target in anchors, f"{path.relative_to(ROOT)} cites docs/chapter.md#{target}"


def test_readme_links_the_page_and_nothing_cites_the_private_notes():
    assert "(docs/chapter.md)" in (ROOT / "README.md").read_text(encoding="utf-8")
    private = "NOTES" + ".md"  # spelled in two pieces so that this file does not cite it either
    for path in _files():
        assert private not in path.read_text(encoding="utf-8"), path.relative_to(ROOT)
