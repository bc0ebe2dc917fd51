"""``companion bench NAME``: run a benchmark from :mod:`companion.bench` and print its figures."""

from __future__ import annotations

import argparse
import importlib
import pkgutil


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("bench", help="run a benchmark (planning, sitl, link, ...)")
    bench_sub = parser.add_subparsers(dest="bench", metavar="NAME", required=True)
    import companion.bench as bench

    for info in sorted(pkgutil.iter_modules(bench.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"companion.bench.{info.name}")
        reg = getattr(module, "register", None)
        if reg is not None:
            reg(bench_sub)
