"""CLI sub-commands; each module defines ``register(subparsers)`` (see companion/cli.py)."""
