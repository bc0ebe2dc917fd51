"""``python -m companion`` and the ``companion`` program (pyproject.toml's entry point).

The command line's modules are imported inside :func:`main`, so a Ctrl-C while they load (the
first tens of milliseconds) ends the program with one line and exit code 130, as a Ctrl-C later
does (:func:`companion.cli.main`), instead of a KeyboardInterrupt traceback.
"""

import sys


def main() -> int:
    try:
        from companion.cli import main as cli_main
    except KeyboardInterrupt:
        print("companion: interrupted", file=sys.stderr)
        return 130
    return cli_main()


if __name__ == "__main__":
    sys.exit(main())
