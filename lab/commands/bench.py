"""``companion bench NAME``: run a benchmark from :mod:`lab.bench` and print its figures.

The benchmark modules import their heavy dependencies at the top, so they are imported only when
one of them is run: ``companion --help`` and every other command stay fast to start.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import re
from pathlib import Path

from companion.argtypes import OneLineParser
from companion.errors import UsageError


def _names() -> list[str]:
    """The benchmarks: the modules of :mod:`lab.bench` that define ``register`` (others there are
    their helpers, e.g. ``control_id`` for ``control``). Read from the source, not imported, so
    listing them stays as fast as ``companion --help`` must be."""
    import lab.bench as bench

    names = []
    for info in pkgutil.iter_modules(bench.__path__):
        if info.name.startswith("_"):
            continue
        spec = info.module_finder.find_spec(info.name, None)
        origin = Path(spec.origin) if spec is not None and spec.origin else None
        if info.ispkg and origin is not None:
            origin = origin.parent / "__init__.py"
        try:
            source = origin.read_text(encoding="utf-8") if origin is not None else ""
        except OSError:
            source = ""
        if re.search(r"^def register\(", source, re.M):
            names.append(info.name)
    return sorted(names)


def register(sub: argparse._SubParsersAction) -> None:
    names = _names()
    parser = sub.add_parser("bench", help="run a benchmark (" + ", ".join(names) + ")",
                            description="Run a benchmark and print its figures. "
                                        "'companion bench NAME --help' shows its options.")
    parser.add_argument("bench", metavar="NAME", nargs="?", choices=names, help="one of: " + ", ".join(names))
    parser.add_argument("bench_args", nargs=argparse.REMAINDER, metavar="...", help="options of the benchmark")
    parser.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    if args.bench is None:
        raise UsageError(f"bench needs a benchmark NAME: {', '.join(_names())}")
    module = importlib.import_module(f"lab.bench.{args.bench}")
    parser = OneLineParser(prog="companion bench")
    module.register(parser.add_subparsers(dest="bench", metavar="NAME", required=True))
    inner = parser.parse_args([args.bench, *args.bench_args])
    return inner.func(inner)
