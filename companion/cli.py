"""``companion`` command line: one sub-command per module in :mod:`companion.commands`.

Each module there defines ``register(subparsers)`` which adds its sub-parser and sets
``func(args) -> int`` as the default. Errors under :class:`CompanionError` become one line on
stderr and exit code 2 (no traceback); argparse reports bad arguments with exit code 2 too.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from companion import __version__
from companion.errors import CompanionError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="companion", description="Companion computer for ArduSub-style underwater vehicles.")
    parser.add_argument("--version", action="version", version=f"companion {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    import companion.commands as commands

    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"companion.commands.{info.name}")
        register = getattr(module, "register", None)
        if register is not None:
            register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args.func(args) or 0)
    except CompanionError as exc:
        print(f"companion: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("companion: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
