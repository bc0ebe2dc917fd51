"""The README's `make demo` / `make test` set-up, where it can be checked without installing."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.skipif(shutil.which("make") is None, reason="make is not installed")
def test_an_interpreter_older_than_requires_python_is_refused_in_one_line_before_any_venv(tmp_path):
    shutil.copy(REPO / "Makefile", tmp_path)
    (tmp_path / "setup.py").touch()
    pyproject = (REPO / "pyproject.toml").read_text()
    assert 'requires-python = ">=3.11"' in pyproject
    (tmp_path / "pyproject.toml").write_text(pyproject.replace('requires-python = ">=3.11"', 'requires-python = ">=3.99"'))
    proc = subprocess.run(["make", "demo", f"PYTHON={sys.executable}"], cwd=tmp_path, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode != 0
    version = "%d.%d" % sys.version_info[:2]
    assert f"make: {sys.executable} is Python {version}; uw-companion needs 3.99 or newer" in proc.stderr
    assert not (tmp_path / ".venv").exists()


def test_the_makefile_warms_every_part_of_the_demo_warm_up():
    """``make demo`` compiles the parts side by side, one process each: a part it left out would be
    compiled by the first demo instead."""
    from lab.commands.demo import WARM_UP_PARTS

    makefile = (REPO / "Makefile").read_text()
    assert sorted(re.findall(r"\$\(call WARM,(\w+)\)", makefile)) == sorted(WARM_UP_PARTS)
