"""The README shows what a fresh clone has: its example mission is the shipped file it names, and
its examples point at nothing outside the repository."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text(encoding="utf-8")


def test_the_example_mission_is_the_shipped_simple_20():
    intro = README.index("The shipped `missions/simple-20.toml`")
    block = re.search(r"```toml\n(.*?)```", README[intro:], re.S)
    assert block is not None
    assert tomllib.loads(block.group(1)) == tomllib.loads((REPO / "missions" / "simple-20.toml").read_text())


def test_the_examples_use_nothing_outside_a_fresh_clone():
    commands = [line for line in README.splitlines() if line.startswith(("companion ", "make "))]
    assert commands and not [line for line in commands if "../shared" in line]


def test_the_figures_it_shows_are_small_pngs_in_the_repository():
    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", README)
    assert images
    for rel in images:
        path = REPO / rel
        assert path.is_file(), rel
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size < 150_000, rel
