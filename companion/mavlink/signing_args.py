"""The MAVLink 2 signing flags shared by ``companion run`` and ``companion-sitl`` (argparse only:
building a parser must not import pymavlink; :func:`companion.mavlink.signing.signing_from_options`
turns the values into a :class:`~companion.mavlink.signing.Signing`)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path


def add_signing_arguments(parser: argparse.ArgumentParser) -> None:
    """``--signing-key FILE``, ``--signing-passphrase TEXT``, ``--signing-state FILE``, ``--signing-allow-unsigned``."""
    g = parser.add_argument_group("MAVLink 2 signing")
    g.add_argument("--signing-key", metavar="FILE",
                   help="sign every frame and refuse unsigned or wrongly signed ones; FILE holds the 32-byte key "
                        "as 64 hex characters (openssl rand -hex 32)")
    g.add_argument("--signing-passphrase", metavar="TEXT",
                   help="the key is SHA-256(TEXT), as MAVProxy's 'signing setup TEXT'")
    g.add_argument("--signing-state", metavar="FILE",
                   help="where signing timestamps persist across restarts (default: KEYFILE.timestamps, or "
                        "$XDG_STATE_HOME/uw-companion/PROGRAM-signing.json with a passphrase)")
    g.add_argument("--signing-allow-unsigned", action="store_true", default=None,
                   help="accept unsigned frames too (signed ones are still checked)")


def default_state_path(key_file: str | None, program: str) -> Path:
    if key_file:
        return Path(str(key_file) + ".timestamps")
    base = os.environ.get("XDG_STATE_HOME") or os.path.join(os.path.expanduser("~"), ".local", "state")
    return Path(base) / "uw-companion" / f"{program}-signing.json"
