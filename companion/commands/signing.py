"""``companion signing setup``: key the autopilot for MAVLink 2 signing in one step (see docs/security.md)."""

from __future__ import annotations

import argparse
import sys
import time

from companion.argtypes import positive_float
from companion.errors import CompanionError

DESCRIPTION = """\
Give the autopilot the signing key the companion will use, once, over the vehicle's own link
(--master, e.g. the autopilot's USB port /dev/ttyACM0:115200 or udpout:127.0.0.1:14551 to the
emulator): writes a new random key to --key FILE when the file does not exist (64 hex characters,
owner-only), sends SETUP_SIGNING with it (ArduPilot refuses it while armed), and checks that the
autopilot then signs its heartbeat with the key. Then start the companion with --signing-key FILE.

An autopilot that already signs with another key only takes a SETUP_SIGNING signed with that key
(--old-key FILE) or over its USB port (channel 0, which ArduPilot accepts unsigned).

Exit codes: 0 keyed and checked, 1 the autopilot did not confirm, 2 bad input.
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("signing", help="MAVLink 2 signing: key the autopilot (signing setup)",
                       description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    ss = p.add_subparsers(dest="signing_command", metavar="COMMAND", required=True)
    s = ss.add_parser("setup", help="give the autopilot the companion's key", description=DESCRIPTION,
                      formatter_class=argparse.RawDescriptionHelpFormatter)
    s.add_argument("--master", required=True, metavar="CONN", help="the autopilot's link (pymavlink connection string)")
    s.add_argument("--key", required=True, metavar="FILE", help="the key file (created with a random key if missing)")
    s.add_argument("--old-key", metavar="FILE", help="the key the autopilot signs with now, to sign the request")
    s.add_argument("--timeout", type=positive_float, default=10.0, metavar="S",
                   help="wait this long for the autopilot's heartbeat, and again for its signed one (default 10)")
    s.set_defaults(func=_setup)


def _key(path: str):
    """The key in ``path``, or a new random one written there (owner-only)."""
    import os
    import secrets

    from companion.mavlink.signing import SigningKey

    if os.path.exists(path):
        return SigningKey.from_file(path), False
    key = SigningKey(secrets.token_bytes(32))
    try:
        key.save(path)
    except OSError as exc:
        raise CompanionError(f"cannot write the key file {path}: {exc.strerror or exc}") from None
    return key, True


def _autopilot_heartbeat(conn, timeout_s: float, *, signed: bool = False):
    from companion.mavlink.heartbeat import is_autopilot_heartbeat

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        conn.mav.heartbeat_send(6, 8, 0, 0, 4)  # GCS, autopilot INVALID: a UDP autopilot learns our address
        msg = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        if msg is not None and is_autopilot_heartbeat(msg) and (not signed or msg.get_signed()):
            return msg
    return None


def _setup(args: argparse.Namespace) -> int:
    import os

    from companion.mavlink.link import open_connection
    from companion.mavlink.signing import SigningKey, signing_timestamp

    os.environ.setdefault("MAVLINK20", "1")
    key, created = _key(args.key)
    old = SigningKey.from_file(args.old_key) if args.old_key else None
    if key.disables:
        raise CompanionError(f"{args.key}: an all-zero key turns signing off; use a random key")
    conn = open_connection("master", args.master, source_system=255, source_component=190, dialect="ardupilotmega")
    try:
        if old is not None:
            conn.setup_signing(old.secret, sign_outgoing=True)
        hb = _autopilot_heartbeat(conn, args.timeout)
        if hb is None:
            print(f"companion: no autopilot heartbeat on {args.master} within {args.timeout:g} s "
                  "(check the connection string and that the autopilot runs)", file=sys.stderr)
            return 1
        sysid = hb.get_srcSystem()
        if hb.base_mode & 128:
            print(f"companion: autopilot {sysid} is armed: disarm it first (ArduPilot refuses SETUP_SIGNING "
                  "while armed)", file=sys.stderr)
            return 1
        conn.mav.setup_signing_send(sysid, hb.get_srcComponent(), list(key.secret), signing_timestamp(time.time()))
        conn.setup_signing(key.secret, sign_outgoing=True)
        signed = _autopilot_heartbeat(conn, args.timeout, signed=True)
        if signed is None or not conn.mav.signing.goodsig_count:
            print(f"companion: autopilot {sysid} did not start signing with the key within {args.timeout:g} s "
                  "(already keyed with another key? give it as --old-key FILE, or use its USB port)", file=sys.stderr)
            return 1
    finally:
        conn.close()
    print(f"autopilot {sysid} signs with the key in {args.key}" + (" (new key written)" if created else "")
          + f"; start the companion with --signing-key {args.key}")
    return 0
