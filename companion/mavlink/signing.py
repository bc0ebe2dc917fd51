"""MAVLink 2 message signing (mavlink.io "Message Signing", with ArduPilot's choices).

* The secret key is 32 bytes: a key file holds it as 64 hexadecimal characters (``openssl rand
  -hex 32``); a passphrase gives SHA-256(passphrase), as MAVProxy's ``signing setup`` does.
* Timestamps are 10 us units since 2015-01-01 UTC. Outgoing frames use max(last used + 1, now);
  an incoming signed frame must be newer than the last one of its (link id, sysid, compid)
  stream, and a new stream may be at most one minute behind our timestamp.
* Unsigned frames (and every MAVLink 1 frame) are refused, except RADIO_STATUS and RADIO, which
  telemetry radios inject unsigned (ArduPilot's accept list, the spec's suggestion).
* :class:`SigningState` keeps our timestamp and the per-stream timestamps in a small JSON file,
  so a frame recorded before a restart is still refused after it (replay).

Verification is done here rather than by pymavlink's parser because pymavlink records a
stream's timestamp *before* it checks the signature: one forged frame with a far-future
timestamp would lock the real sender out. Here only a correct signature advances a stream.
The key is never printed: :class:`SigningKey`'s repr hides it.
"""

from __future__ import annotations

import hashlib
import json
import os
import struct
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.errors import UsageError
from companion.mavlink.signing_args import default_state_path

EPOCH_2015_UNIX_S = 1420070400
ONE_MINUTE = 6_000_000  # in 10 us units
SIGNATURE_LEN = mavlink.MAVLINK_SIGNATURE_BLOCK_LEN  # 13: link id, 48-bit timestamp, 48-bit signature
#: Frames accepted unsigned on a signed link (telemetry radios do not sign).
UNSIGNED_ALLOWED = frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS, mavlink.MAVLINK_MSG_ID_RADIO})


def signing_timestamp(unix_s: float) -> int:
    """Unix time (s) -> MAVLink signing timestamp (10 us since 2015-01-01)."""
    return max(0, int((unix_s - EPOCH_2015_UNIX_S) * 1e5))


@dataclass(frozen=True)
class SigningKey:
    """A 32-byte secret key. ``repr``/``str`` never show it."""

    secret: bytes = field(repr=False)

    def __post_init__(self) -> None:
        if len(self.secret) != 32:
            raise UsageError(f"signing key must be 32 bytes, got {len(self.secret)}")

    def __str__(self) -> str:
        return "<signing key>"

    @property
    def disables(self) -> bool:
        """All-zero key: SETUP_SIGNING with it turns signing off (ArduPilot)."""
        return self.secret == bytes(32)

    @classmethod
    def from_passphrase(cls, passphrase: str) -> SigningKey:
        """SHA-256 of the passphrase (MAVProxy ``signing setup PASSPHRASE``)."""
        if not passphrase:
            raise UsageError("--signing-passphrase must not be empty")
        return cls(hashlib.sha256(passphrase.encode("utf-8")).digest())

    @classmethod
    def from_file(cls, path: str | Path) -> SigningKey:
        """A file holding 64 hexadecimal characters (whitespace ignored)."""
        p = Path(path)
        try:
            text = p.read_text(encoding="ascii").strip()
        except FileNotFoundError:
            raise UsageError(f"signing key file {p} not found") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise UsageError(f"cannot read signing key file {p}: {getattr(exc, 'strerror', None) or exc}") from None
        text = "".join(text.split())
        if len(text) != 64:
            raise UsageError(f"signing key file {p}: expected 64 hexadecimal characters (32 bytes, as "
                             f"'openssl rand -hex 32' prints), got {len(text)} characters")
        try:
            secret = bytes.fromhex(text)
        except ValueError:
            raise UsageError(f"signing key file {p}: not hexadecimal") from None
        return cls(secret)

    def save(self, path: str | Path) -> None:
        """Write the key as hex, readable by the owner only (atomic replace)."""
        p = Path(path)
        tmp = p.with_name(p.name + ".tmp")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "w", encoding="ascii") as f:
            f.write(self.secret.hex() + "\n")
        os.replace(tmp, p)


def load_key(key_file: str | Path | None, passphrase: str | None) -> SigningKey | None:
    """The key from ``--signing-key FILE`` or ``--signing-passphrase``; None when neither is given."""
    if key_file and passphrase:
        raise UsageError("give --signing-key FILE or --signing-passphrase, not both")
    if key_file:
        return SigningKey.from_file(key_file)
    if passphrase is not None:
        return SigningKey.from_passphrase(passphrase)
    return None


class SigningState:
    """Our timestamp and the last timestamp of every incoming stream, optionally kept in ``path``.

    Saved at most every ``save_every_s`` (mavlink.io: at least once a minute) and on :meth:`close`;
    the file is written atomically. On load our timestamp becomes the larger of the stored one and
    the clock (mavlink.io's rule). A file not closed cleanly (the process was killed) may be up to
    ``save_every_s`` behind what was accepted before the crash, so on load every timestamp is moved
    past that interval: each stored stream's, and ``floor`` (10 us units) = the newest of our stored
    timestamp and the save time + the interval, at or below which no frame is accepted, from a known
    stream or a new one. The timestamp must never go
    backwards; a frame recorded before the crash is not taken after it. The cost: after a crash a
    sender whose clock is behind the floor is refused until it passes it (at most ``save_every_s``).
    While running the file says "not closed" (``clean`` false) so a crash at any time is detected.
    """

    def __init__(self, path: str | Path | None = None, *, clock: Callable[[], float] = time.time,
                 save_every_s: float = 10.0) -> None:
        self.path = Path(path) if path is not None else None
        self.clock = clock
        self.save_every_s = save_every_s
        self.timestamp = signing_timestamp(clock())
        self.streams: dict[tuple[int, int, int], int] = {}
        self.floor = 0  # no signed frame at or below this timestamp is accepted (crash recovery)
        self.recovered = False  # the file was not closed cleanly: timestamps were moved on
        self._saved_at = clock()
        self._dirty = False
        if self.path is None:
            return
        if self.path.exists():
            try:
                data = json.loads(self.path.read_text(encoding="utf-8"))
                stored = max(int(data.get("timestamp", 0)), int(data.get("saved_at", 0)))
                for key, ts in data.get("streams", {}).items():
                    link_id, sysid, compid = (int(v) for v in key.split(","))
                    self.streams[(link_id, sysid, compid)] = int(ts)
                clean = data.get("clean", False) is True
            except (OSError, ValueError, AttributeError, TypeError) as exc:
                raise UsageError(f"signing state file {self.path}: unreadable ({exc}); delete it to start over") from None
            if not clean:
                margin = int(save_every_s * 1e5)
                self.recovered = True
                self.floor = stored = stored + margin
                self.streams = {k: v + margin for k, v in self.streams.items()}
            self.timestamp = max(self.timestamp, stored)
        self._dirty = True
        self.save(clean=False)  # from now on a crash is seen at the next start

    def next_timestamp(self) -> int:
        """Timestamp for the next outgoing frame: strictly increasing, never behind the clock."""
        self.timestamp = max(self.timestamp + 1, signing_timestamp(self.clock()))
        self._dirty = True
        return self.timestamp

    def accept_stream(self, stream: tuple[int, int, int], ts: int) -> bool:
        """Replay rule for a correctly signed frame; records it when accepted."""
        if ts <= self.floor:
            return False
        last = self.streams.get(stream)
        if last is not None:
            if ts <= last:
                return False
        elif ts + ONE_MINUTE < self.timestamp:
            return False
        self.streams[stream] = ts
        self.timestamp = max(self.timestamp, ts)
        self._dirty = True
        return True

    def maybe_save(self) -> None:
        if self._dirty and self.clock() - self._saved_at >= self.save_every_s:
            self.save()

    def close(self) -> None:
        """The last save of a clean shutdown: the next start needs no crash margin."""
        self._dirty = True
        self.save(clean=True)

    def save(self, *, clean: bool = False) -> None:
        """Write the file (when something changed); ``clean`` only from :meth:`close`."""
        if self.path is None or not self._dirty:
            return
        data = {"timestamp": self.timestamp, "saved_at": signing_timestamp(self.clock()), "clean": clean,
                "streams": {f"{k[0]},{k[1]},{k[2]}": v for k, v in sorted(self.streams.items())}}
        tmp = self.path.with_name(self.path.name + ".tmp")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            tmp.write_text(json.dumps(data), encoding="utf-8")
            os.replace(tmp, self.path)
        except OSError:
            return  # keep flying; the next save retries
        self._saved_at = self.clock()
        self._dirty = False


#: Why a frame was refused by :meth:`Signing.check` (None: accepted).
UNSIGNED, BAD_SIGNATURE, REPLAYED = "unsigned", "bad signature", "replayed or stale timestamp"


class Signing:
    """Signs outgoing frames and checks incoming ones with one key and one :class:`SigningState`.

    ``require``: refuse unsigned frames (except :data:`UNSIGNED_ALLOWED`). Without it, signed frames
    are still checked (a wrong signature is refused) and unsigned ones pass.
    """

    def __init__(self, key: SigningKey, state: SigningState | None = None, *, require: bool = True,
                 sign_outgoing: bool = True, key_file: str | Path | None = None) -> None:
        self.key = key
        self.state = state or SigningState()
        self.require = require
        self.sign_outgoing = sign_outgoing
        self.key_file = Path(key_file) if key_file else None  # where set_key()'s key is saved

    def __repr__(self) -> str:
        return f"Signing(require={self.require}, sign_outgoing={self.sign_outgoing})"

    def set_key(self, key: SigningKey) -> None:
        self.key = key

    def save_key(self) -> bool:
        """Write the current key to ``key_file`` (owner-only); False without a file or on an OS error."""
        if self.key_file is None:
            return False
        try:
            self.key.save(self.key_file)
        except OSError:
            return False
        return True

    # -- outgoing -----------------------------------------------------------------------------
    def sign(self, frame: bytes, link_id: int) -> bytes:
        """Sign an unsigned MAVLink 2 frame (sets the flag, fixes the CRC, appends the block)."""
        if not self.sign_outgoing or not frame or frame[0] != mavlink.PROTOCOL_MARKER_V2 or frame[2] & 1:
            return frame
        msg_id = frame[7] | frame[8] << 8 | frame[9] << 16
        crc_extra = _crc_extra(msg_id)
        if crc_extra is None:
            return frame
        body = bytearray(frame[:-2])
        body[2] |= mavlink.MAVLINK_IFLAG_SIGNED
        crc = mavlink.x25crc(body[1:])
        crc.accumulate(bytes([crc_extra]))
        body += struct.pack("<H", crc.crc)
        ts = self.state.next_timestamp()
        body += struct.pack("<BQ", link_id & 0xFF, ts)[:7]
        body += hashlib.sha256(self.key.secret + bytes(body)).digest()[:6]
        return bytes(body)

    # -- incoming -----------------------------------------------------------------------------
    def check(self, frame: bytes, msg_id: int) -> str | None:
        """None when ``frame`` (a CRC-checked frame) is acceptable, else the reason for refusing it."""
        if not signed_frame(frame):
            if not self.require or msg_id in UNSIGNED_ALLOWED:
                return None
            return UNSIGNED
        sig = hashlib.sha256(self.key.secret + frame[:-6]).digest()[:6]
        if sig != frame[-6:]:
            return None if msg_id in UNSIGNED_ALLOWED else BAD_SIGNATURE
        link_id = frame[-13]
        ts = int.from_bytes(frame[-12:-6], "little")
        if not self.state.accept_stream((link_id, frame[5], frame[6]), ts):
            return REPLAYED
        return None


def signed_frame(frame: bytes) -> bool:
    """True for a MAVLink 2 frame that carries a signature block."""
    return len(frame) > SIGNATURE_LEN + 12 and frame[0] == mavlink.PROTOCOL_MARKER_V2 and bool(frame[2] & 1)


def _crc_extra(msg_id: int) -> int | None:
    cls = mavlink.mavlink_map.get(msg_id)
    return None if cls is None else cls.crc_extra


def strip_signature(frame: bytes) -> bytes:
    """The frame without its signature block (flag cleared, CRC recomputed), for logs."""
    if len(frame) <= SIGNATURE_LEN + 12 or frame[0] != mavlink.PROTOCOL_MARKER_V2 or not frame[2] & 1:
        return frame
    crc_extra = _crc_extra(frame[7] | frame[8] << 8 | frame[9] << 16)
    if crc_extra is None:
        return frame
    body = bytearray(frame[:-(SIGNATURE_LEN + 2)])
    body[2] &= ~mavlink.MAVLINK_IFLAG_SIGNED & 0xFF
    crc = mavlink.x25crc(body[1:])
    crc.accumulate(bytes([crc_extra]))
    return bytes(body) + struct.pack("<H", crc.crc)


def redact_setup_signing(msg: Any, frame: bytes) -> tuple[object, bytes]:
    """SETUP_SIGNING with its key replaced by 32 0xFF bytes (mavlink.io: never log the secret)."""
    red = mavlink.MAVLink_setup_signing_message(msg.target_system, msg.target_component, [0xFF] * 32,
                                                msg.initial_timestamp)
    enc = mavlink.MAVLink(None, msg.get_srcSystem(), msg.get_srcComponent())
    enc.seq = msg.get_seq()
    raw = bytes(red.pack(enc))
    red._header = msg.get_header()
    return red, raw


def log_safe(msg: Any, frame: bytes) -> tuple[object, bytes]:
    """What may be written to a log for one frame: no signing secrets, no signature blocks."""
    if msg.get_type() == "SETUP_SIGNING":
        return redact_setup_signing(msg, frame)
    return msg, strip_signature(frame)


# -- command line: flags in companion.mavlink.signing_args (no heavy imports at parser build time) --
def signing_from_options(*, key_file: str | None, passphrase: str | None, state_file: str | None,
                         allow_unsigned: bool | None, program: str) -> Signing | None:
    """The :class:`Signing` the flags ask for (None without a key); bad input raises UsageError."""
    key = load_key(key_file, passphrase)
    if key is None:
        if state_file or allow_unsigned:
            raise UsageError("--signing-state / --signing-allow-unsigned need --signing-key FILE or --signing-passphrase")
        return None
    if key.disables:
        raise UsageError("the signing key is all zeros (that key means 'signing off'); use a random key")
    state = SigningState(state_file or default_state_path(key_file, program))
    return Signing(key, state, require=not allow_unsigned, key_file=key_file)
