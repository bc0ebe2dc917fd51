"""Free UDP ports for children to listen on (kept apart from :mod:`companion.mavlink.link` so a
launcher can pick one before paying for pymavlink's import)."""

from __future__ import annotations

import socket


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port on ``host`` that nothing is bound to right now (for a child to listen on)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        port: int = s.getsockname()[1]
        return port
