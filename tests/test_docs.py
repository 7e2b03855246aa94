"""The documentation a clone carries: every relative link in the README and docs/ resolves to a file of the
repository, and nothing sends the reader to a file outside it."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
PAGES = [ROOT / "README.md", ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def _relative_links(text: str) -> list[str]:
    return [t for t in LINK.findall(text) if not re.match(r"^[a-z]+:|^#", t)]


@pytest.mark.parametrize("page", PAGES, ids=[str(p.relative_to(ROOT)) for p in PAGES])
def test_every_relative_link_resolves_to_a_file_of_the_repository(page):
    text = page.read_text(encoding="utf-8")
    broken = [t for t in _relative_links(text) if not (page.parent / t.split("#")[0]).resolve().is_file()]
    assert not broken, broken
    outside = [t for t in _relative_links(text) if ROOT not in (page.parent / t.split("#")[0]).resolve().parents]
    assert not outside, outside


def test_the_link_checker_sees_a_broken_link():
    assert _relative_links("see [a](docs/a.md), ![f](f.png), [web](https://x.org) and [here](#top)") == [
        "docs/a.md", "f.png"]


def test_no_page_or_module_cites_a_file_outside_the_repository():
    """The docs, the code and the written outputs cite docs/ or the thesis, never the brief's SPEC."""
    files = [*PAGES, *ROOT.glob("*/*.py"), *ROOT.glob("benchmarks/*.py"), *ROOT.glob("*/data/*.csv"),
             *ROOT.glob("*/data/*.md")]
    cites = [str(f.relative_to(ROOT)) for f in files if "tests" not in f.parts
             and re.search(r"\bSPEC\b|\.\./shared", f.read_text(encoding="utf-8"))]
    assert not cites, cites
