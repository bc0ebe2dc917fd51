"""Build glue that pyproject.toml cannot say alone (all metadata lives there).

The shipped missions stay in the repository's top-level ``missions/`` folder (a project rule) and
travel in the wheel as package data ``companion/shipped_missions`` (found by
:mod:`companion.mission.shipped`), so ``companion demo scene-2`` works after a plain
``pip install .`` from any folder.
"""

from setuptools import find_namespace_packages, setup

SHIPPED = "companion.shipped_missions"

setup(
    packages=[*find_namespace_packages(include=["companion*", "sitl*", "lab*"]), SHIPPED, f"{SHIPPED}.maps"],
    package_dir={SHIPPED: "missions", f"{SHIPPED}.maps": "missions/maps"},
    package_data={SHIPPED: ["*.toml"], f"{SHIPPED}.maps": ["*.txt", "*.map"]},
)
