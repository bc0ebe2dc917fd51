"""The emulated Ping360 on a UDP port, as a Ping360 behind BlueOS's or Ping Viewer's UDP bridge.

:class:`SonarUdp` is one of the emulator's devices (:attr:`sitl.emulator.Emulator.devices`): after
every control period it reads the datagrams waiting on its socket (never blocking), hands them to
the device (:class:`~sitl.sonar.ping360.Ping360Device`) at the vehicle's time and sends what is
due to the client that spoke last. Pings are sensed on the vehicle's true pose at that moment and
the emulator's true world (the map's obstacles, hidden ones included, the unknown ones, the
seabed). Default port 12345 (BlueOS serves a Ping360 on 9092).
"""

from __future__ import annotations

import errno
import socket
import sys

import numpy as np

from sitl.sonar.physics import PingGeometry, SonarParams, ping_intensities
from sitl.sonar.ping360 import Ping360Device

DEFAULT_PORT = 12345
MAX_DATAGRAM = 65535


class SonarUdp:
    """A Ping360 served on ``address`` for ``emulator`` (seeded noise)."""

    def __init__(self, emulator, address: tuple[str, int] = ("127.0.0.1", DEFAULT_PORT), *,
                 params: SonarParams = SonarParams(), seed: int = 0) -> None:
        self.emu = emulator
        self.params = params
        self.rng = np.random.default_rng(seed)
        self.device = Ping360Device(self.sense)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind(address)
        except OSError as exc:
            self.sock.close()
            from companion.errors import LinkError

            raise LinkError(f"--sonar {address[0]}:{address[1]}: cannot listen there ({exc.strerror})") from None
        self.sock.setblocking(False)
        self.peer: tuple[str, int] | None = None
        self.sent = 0
        self.send_errors = 0

    @property
    def address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def sense(self, geometry: PingGeometry) -> np.ndarray:
        """One ping on the vehicle's true pose and the true world."""
        emu = self.emu
        sim = emu.sim
        n, e, d, _roll, _pitch, yaw = sim._eta
        world = sim.world
        occupied = None
        cell = 1.0
        if world is not None and world.grid is not None:
            occupied, cell = world.grid.occupied, world.grid.cell_size_m
        unknown = emu.unknown
        seabed = unknown.seabed_depth_m if unknown is not None else (lambda n_, e_: sim.env.seabed_depth_m)
        return ping_intensities(geometry, self.params, north_m=n, east_m=e, depth_m=d, yaw_rad=yaw, occupied=occupied,
                                cell_size_m=cell, unknown=unknown, seabed_depth_at=seabed, rng=self.rng)

    def step(self, emulator) -> None:
        """Read what waits (bounded), answer, send the pings that are due."""
        now = emulator.time_s
        dev = self.device
        for _ in range(16):
            try:
                data, peer = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # an ICMP error from a client that went away: keep serving
                continue
            self.peer = peer
            self._send(dev.receive(data, now))
        self._send(dev.poll(now))

    def _send(self, frames: list[bytes]) -> None:
        if not frames or self.peer is None:
            return
        for f in frames:
            try:
                self.sock.sendto(f, self.peer)
                self.sent += 1
            except OSError as exc:
                self.send_errors += 1
                if exc.errno not in (errno.ECONNREFUSED, errno.EAGAIN) and self.send_errors <= 3:
                    print(f"companion-sitl: sonar: cannot send to {self.peer}: {exc.strerror}", file=sys.stderr)

    def summary(self) -> dict:
        d = self.device
        return {"pings": d.pings, "requests": d.requests, "bad_frames": d.bad_frames, "nacks": d.nacks,
                "sent": self.sent}

    def close(self) -> None:
        self.sock.close()
