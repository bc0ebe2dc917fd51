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


class PingUdp:
    """A Ping protocol device (``receive``/``poll``, sans-I/O) on a UDP port, stepped by the emulator."""

    flag = "--sonar"

    def __init__(self, emulator, address: tuple[str, int], device, *, seed: int = 0) -> None:
        self.emu = emulator
        self.rng = np.random.default_rng(seed)
        self.device = device
        self.peer: tuple[str, int] | None = None  # the client that spoke last: it gets the answers
        self.sent = 0
        self.send_errors = 0
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind(address)
        except OSError as exc:
            self.sock.close()
            from companion.errors import LinkError

            raise LinkError(f"{self.flag} {address[0]}:{address[1]}: cannot listen there ({exc.strerror})") from None
        self.sock.setblocking(False)

    @property
    def address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def step(self, emulator) -> None:
        """Read what waits (bounded), answer, send what is due."""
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
                    print(f"companion-sitl: {self.flag[2:]}: cannot send to {self.peer}: {exc.strerror}",
                          file=sys.stderr)

    def close(self) -> None:
        self.sock.close()


class SonarUdp(PingUdp):
    """A Ping360 served on ``address`` for ``emulator`` (seeded noise)."""

    def __init__(self, emulator, address: tuple[str, int] = ("127.0.0.1", DEFAULT_PORT), *,
                 params: SonarParams = SonarParams(), seed: int = 0) -> None:
        self.params = params
        super().__init__(emulator, address, Ping360Device(self.sense), seed=seed)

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

    def summary(self) -> dict:
        d = self.device
        return {"pings": d.pings, "requests": d.requests, "bad_frames": d.bad_frames, "nacks": d.nacks,
                "sent": self.sent}


ECHOSOUNDER_PORT = 12346
TRANSDUCER_BELOW_CENTRE_M = 0.13  # on the hull's underside: half a BlueROV2 Heavy's height below its centre


class EchosounderUdp(PingUdp):
    """A Ping2 echosounder looking down (``companion-sitl --echosounder``; 9090 on BlueOS): the
    seabed below the vehicle's true position, 1 % noise (seeded)."""

    flag = "--echosounder"

    def __init__(self, emulator, address: tuple[str, int] = ("127.0.0.1", ECHOSOUNDER_PORT), *, seed: int = 0) -> None:
        from sitl.sonar.ping1d import Ping1DDevice

        super().__init__(emulator, address, Ping1DDevice(self.altitude), seed=seed + 1)

    def altitude(self) -> float:
        """True distance (m) from the transducer down to the seabed, with the device's noise."""
        sim = self.emu.sim
        n, e, d = sim._eta[0], sim._eta[1], sim._eta[2]
        unknown = self.emu.unknown
        seabed = float(unknown.seabed_depth_m(n, e)) if unknown is not None else sim.env.seabed_depth_m
        alt = seabed - (d + TRANSDUCER_BELOW_CENTRE_M)
        return alt + float(self.rng.normal(0.0, 0.01 * max(alt, 0.0)))

    def summary(self) -> dict:
        return {"pings": self.device.ping_number, "sent": self.sent}
