"""STATUSTEXT for long texts: MAVLink 2 chunks (``id``/``chunk_seq``) as QGroundControl reassembles."""

from __future__ import annotations

from companion.mavlink.link import mavlink


def statustext_chunks(severity: int, text: str, text_id: int) -> list[mavlink.MAVLink_statustext_message]:
    """STATUSTEXT frames for ``text``: one if it fits in 50 bytes, else MAVLink 2 chunks sharing
    ``text_id`` (1..65535) with rising ``chunk_seq``, the last one shorter than 50 bytes (a NUL
    ends it; an empty chunk when the text fills whole chunks), as QGroundControl reassembles."""
    raw = text.encode("utf-8", "replace")
    if len(raw) <= 50:
        return [mavlink.MAVLink_statustext_message(severity, raw)]
    parts = [raw[i:i + 50] for i in range(0, len(raw), 50)][:256]  # chunk_seq is one byte
    if len(parts[-1]) == 50 and len(parts) < 256:
        parts.append(b"")
    return [mavlink.MAVLink_statustext_message(severity, p, text_id, i) for i, p in enumerate(parts)]
