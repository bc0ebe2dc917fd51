"""``companion`` command line: one sub-command per module in :mod:`companion.commands`, plus those
other installed packages register in the ``companion.commands`` entry-point group (the lab's
``bench`` and ``demo``).

Each module there defines ``register(subparsers)`` which adds its sub-parser and sets
``func(args) -> int`` as the default. Errors under :class:`CompanionError` and bad arguments become
one line ``companion: error: ...`` on stderr and exit code 2 (no traceback). The command modules
import only the standard library and light project modules at the top (heavy libraries such as
matplotlib, scipy, mcap and the pymavlink dialects load inside the commands that use them), so
``companion --help`` starts fast.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys

from companion import __version__
from companion.argtypes import OneLineParser
from companion.errors import CompanionError

#: Entry-point group through which installed packages add ``companion`` sub-commands.
COMMAND_GROUP = "companion.commands"


def build_parser() -> argparse.ArgumentParser:
    from importlib.metadata import entry_points  # ~40 ms of imports: here, inside main's Ctrl-C handling

    from companion.mission.shipped import mission_names

    parser = OneLineParser(prog="companion", description="Companion computer for ArduSub-style underwater vehicles.",
                           epilog=f"Shipped missions (give a name or a path): {', '.join(mission_names()) or 'none'}. "
                                  "'companion COMMAND --help' shows a command's options.")
    parser.add_argument("--version", action="version", version=f"companion {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    import companion.commands as commands

    registers = {}
    for info in pkgutil.iter_modules(commands.__path__):
        module = importlib.import_module(f"companion.commands.{info.name}")
        if getattr(module, "register", None) is not None:
            registers[info.name] = module.register
    # Commands of other installed packages (the lab's bench and demo, which start the emulator): the
    # vehicle package imports none of them, they register themselves in pyproject.toml.
    for entry in entry_points(group=COMMAND_GROUP):
        if entry.name not in registers:
            registers[entry.name] = entry.load()
    for name in sorted(registers):
        registers[name](sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if not getattr(args, "func", None):
            parser.print_help(sys.stderr)
            return 2
        code = int(args.func(args) or 0)
        sys.stdout.flush()  # a closed pipe (`companion plan ... | head`) surfaces here, not at exit
        return code
    except BrokenPipeError:
        # The reader went away: stop quietly, as `cat` and `grep` do. Point stdout at /dev/null so
        # the interpreter's final flush does not raise again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, what a shell reports for a tool killed by the closed pipe
    except CompanionError as exc:
        print(f"companion: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("companion: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
