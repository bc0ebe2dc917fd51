"""The README and the user-facing docs pages show what a fresh clone has: the example mission is
the shipped file it names, the examples point at nothing outside the repository, the pictures are
small PNGs in it, and every link to another page or file resolves. (Their commands:
tests/test_docs.py.)"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PAGES = ["README.md", "docs/user-guide.md", "docs/configuration.md", "docs/results.md", "docs/blueos.md"]


def _text(page: str) -> str:
    return (REPO / page).read_text(encoding="utf-8")


def test_the_readme_is_short():
    assert len(_text("README.md").splitlines()) <= 160


def test_the_example_mission_is_the_shipped_simple_20():
    page = _text("docs/configuration.md")
    intro = page.index("The shipped `missions/simple-20.toml`")
    block = re.search(r"```toml\n(.*?)```", page[intro:], re.S)
    assert block is not None
    assert tomllib.loads(block.group(1)) == tomllib.loads((REPO / "missions" / "simple-20.toml").read_text())


@pytest.mark.parametrize("page", PAGES)
def test_the_examples_use_nothing_outside_a_fresh_clone(page):
    commands = [line for line in _text(page).splitlines() if line.startswith(("companion ", "make "))]
    assert not [line for line in commands if "../shared" in line]


def test_the_figures_shown_are_small_pngs_in_the_repository():
    images = [(page, rel) for page in PAGES for rel in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", _text(page))]
    assert images
    for page, rel in images:
        path = (REPO / page).parent / rel
        assert path.is_file(), (page, rel)
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size < 150_000, (page, rel)


def _anchors(path: Path) -> set[str]:
    """GitHub's anchors of a page's headings: lower case, punctuation dropped, spaces to dashes."""
    heads = re.findall(r"^#+ (.+)$", path.read_text(encoding="utf-8"), re.M)
    return {re.sub(r"[^\w\- ]", "", h.strip().lower()).replace(" ", "-") for h in heads}


@pytest.mark.parametrize("page", PAGES)
def test_every_link_to_a_page_a_file_or_a_heading_resolves(page):
    for target, anchor in re.findall(r"\]\(([^)#\s]*)(?:#([^)\s]*))?\)", _text(page)):
        if "://" in target:
            continue
        path = (REPO / page).parent / target if target else REPO / page
        assert path.exists(), (page, target)
        if anchor:
            assert anchor in _anchors(path), (page, target, anchor)


def test_the_readme_speaks_of_what_users_run_not_of_the_project_s_history():
    text = _text("README.md") + _text("docs/results.md")
    for phrase in ("issue's target", "fast state", "slow state", "target unmet", "another engineer", "helper "):
        assert phrase not in text, phrase
