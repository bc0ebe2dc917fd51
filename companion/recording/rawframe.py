"""How a raw MAVLink frame is stored on the ``mavlink_raw/{link}/{direction}`` channels.

Since this format, each frame is one JSON message (schema ``companion.MavlinkFrame``, encoding
``json``): ``frame`` holds the exact bytes as on the wire, base64-encoded (declared
``"contentEncoding": "base64"``, as Foxglove's own schemas declare bytes fields, so Foxglove shows
it as a byte array), beside plain fields read from the frame header (``sysid``, ``compid``,
``msgid``, ``seq``, the message ``name``) and where it was seen (``link``, ``direction``). MCAP's
well-known message encodings do not include MAVLink, so the earlier format (message encoding
``mavlink``, no schema, the message data = the frame) made Foxglove raise "Unsupported encoding"
on opening a log; :func:`frame_bytes` still reads it, so every tool reads old and new logs.
"""

from __future__ import annotations

import binascii
import json
from typing import Any

from companion.errors import LogFileError
from companion.recording.mavjson import MAVLINK_MAP
from companion.recording.schemas import JSON_SCHEMA_DRAFT

SCHEMA_NAME = "companion.MavlinkFrame"
ENCODING = "json"
LEGACY_ENCODING = "mavlink"
"""Message encoding of raw channels written before this format: the message data is the frame."""

SCHEMA: dict[str, Any] = {
    "$schema": JSON_SCHEMA_DRAFT,
    "title": SCHEMA_NAME,
    "description": "one MAVLink v1/v2 frame, the exact bytes seen on a link (for replay and tlog export)",
    "type": "object",
    "properties": {
        "frame": {"type": "string", "contentEncoding": "base64",
                  "description": "the frame's bytes as on the wire (header, payload, CRC, signature if kept)"},
        "sysid": {"type": "integer", "minimum": 0, "maximum": 255, "description": "from the header"},
        "compid": {"type": "integer", "minimum": 0, "maximum": 255, "description": "from the header"},
        "msgid": {"type": "integer", "minimum": 0, "maximum": 2**24 - 1, "description": "from the header"},
        "seq": {"type": "integer", "minimum": 0, "maximum": 255, "description": "packet sequence number"},
        "name": {"type": "string", "description": "message name in the ardupilotmega dialect; absent if unknown"},
        "link": {"type": "string", "description": "companion link name (e.g. master, gcs)"},
        "direction": {"type": "string", "enum": ["in", "out"],
                      "description": "in: received on the link, out: sent on it"},
    },
    "required": ["frame", "link", "direction"],
}
"""Header fields are absent when the bytes do not start with a MAVLink 1/2 header."""

_NAMES = {msgid: b',"name":"%s"' % cls.msgname.encode() for msgid, cls in MAVLINK_MAP.items()}
_b64 = binascii.b2a_base64


class ChannelEncoder:
    """Turns the frames of one raw channel into their JSON messages.

    The part of a message that only depends on the frame's source and message id (ids, name,
    link, direction) is made once per (sysid, compid, msgid) and kept (up to
    :attr:`MAX_CACHED` of them: frames with garbage headers must not grow it without bound), so a
    frame costs one base64 encoding and one ``%`` format (~0.7 us).
    """

    MAX_CACHED = 4096
    __slots__ = ("tail", "_suffixes")

    def __init__(self, link: str, direction: str) -> None:
        self.tail = f',"link":{json.dumps(link)},"direction":{json.dumps(direction)}}}'.encode()
        self._suffixes: dict[bytes, bytes] = {}

    def _suffix(self, key: bytes) -> bytes:
        if len(key) == 5:  # MAVLink 2: sysid, compid, 24-bit msgid
            sysid, compid, msgid = key[0], key[1], key[2] | key[3] << 8 | key[4] << 16
        else:
            sysid, compid, msgid = key
        suffix = b',"sysid":%d,"compid":%d,"msgid":%d' % (sysid, compid, msgid) + _NAMES.get(msgid, b"") + self.tail
        if len(self._suffixes) < self.MAX_CACHED:
            self._suffixes[key] = suffix
        return suffix

    def __call__(self, raw: bytes) -> bytes:
        """The JSON message of one frame (``raw``: the exact bytes)."""
        n = len(raw)
        if n >= 10 and raw[0] == 0xFD:
            key, seq = raw[5:10], raw[4]
        elif n >= 6 and raw[0] == 0xFE:
            key, seq = raw[3:6], raw[2]
        else:  # no MAVLink header: the bytes alone
            return b'{"frame":"' + _b64(raw, newline=False) + b'"' + self.tail
        suffix = self._suffixes.get(key)
        if suffix is None:
            suffix = self._suffix(key)
        return b'{"frame":"%s","seq":%d%s' % (_b64(raw, newline=False), seq, suffix)


def frame_bytes(data: bytes, encoding: str, *, where: str = "") -> bytes:
    """The frame stored in one raw-channel message, in either format (``encoding`` is the channel's
    message encoding). Raises :class:`LogFileError` for a message that holds no frame."""
    if encoding == LEGACY_ENCODING:
        return bytes(data)
    if encoding == ENCODING:
        try:
            return binascii.a2b_base64(json.loads(data)["frame"], strict_mode=True)
        except (ValueError, KeyError, TypeError, binascii.Error) as exc:
            raise LogFileError(f"{where or 'raw channel'}: a message holds no base64 'frame' "
                               f"({type(exc).__name__}: {exc})") from None
    raise LogFileError(f"{where or 'raw channel'}: unknown raw frame encoding {encoding!r} "
                       f"(expected {ENCODING!r} or {LEGACY_ENCODING!r})")
