"""MAVLink edge of the companion: links (the only socket/serial code), the router, heartbeats."""
