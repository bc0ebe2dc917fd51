"""MAVLink over UDP for the emulator: one plain socket, pymavlink's parser/encoder used sans-I/O.

``--listen HOST:PORT`` answers every peer that has sent to it (as ArduPilot's UDP input does);
``--out HOST:PORT`` adds fixed peers. Everything sent goes to every peer. MAVLink 2 out, MAVLink 1
and 2 in, system 1 component 1, ardupilotmega dialect.

Time: the loop advances the emulator one control period at a time and paces it against an
injected clock: real time by default, ``speedup`` times faster, or as fast as possible
(``speedup = inf``, never sleeps). The physics step is fixed whatever the pacing.
"""

from __future__ import annotations

import errno
import math
import select
import socket
import sys
import time
import traceback
from dataclasses import dataclass
from typing import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.errors import LinkError
from sitl.emulator import Emulator

Address = tuple[str, int]
MAX_DATAGRAM = 65535


def parse_address(text: str, *, what: str = "address") -> Address:
    """'HOST:PORT' -> (host, port); raises LinkError naming the problem."""
    host, sep, port = text.rpartition(":")
    if not sep or not host:
        raise LinkError(f"{what} {text!r} must be HOST:PORT")
    try:
        p = int(port)
    except ValueError:
        raise LinkError(f"{what} {text!r}: port {port!r} is not a number") from None
    if not 0 < p < 65536:
        raise LinkError(f"{what} {text!r}: port {p} is outside 1..65535")
    return host, p


def _resolve(addr: Address) -> Address:
    """An ``--out`` peer as a numeric IPv4 address: checked once at start (an unknown host is an
    error there, not a crash at the first send) and never looked up again per datagram."""
    try:
        info = socket.getaddrinfo(addr[0], addr[1], socket.AF_INET, socket.SOCK_DGRAM)
    except (socket.gaierror, UnicodeError) as exc:
        raise LinkError(f"--out {addr[0]}:{addr[1]}: unknown host ({exc})") from None
    return info[0][4][0], addr[1]


@dataclass(frozen=True, kw_only=True)
class ServerConfig:
    """Socket and pacing. ``speedup``: 1 = real time, N = N x faster, inf = as fast as possible.
    ``duration_s``: stop after that much simulated time (None = run until stopped)."""

    listen: Address = ("127.0.0.1", 14551)
    outs: tuple[Address, ...] = ()
    speedup: float = 1.0
    duration_s: float | None = None


class UdpServer:
    """Runs an :class:`Emulator` behind a UDP socket. ``clock()`` returns seconds (monotonic)."""

    def __init__(self, emulator: Emulator, config: ServerConfig, *,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.emu = emulator
        self.config = config
        self.clock = clock
        self.stop_requested = False
        self.encoder = mavlink.MAVLink(None, srcSystem=emulator.ap.sysid, srcComponent=1)
        self.parsers: dict[Address, mavlink.MAVLink] = {}
        self.peers: list[Address] = [_resolve(a) for a in config.outs]
        self.sent = 0
        self.received = 0
        self.wall_s = 0.0   # wall-clock and CPU seconds spent in run()
        self.cpu_s = 0.0
        try:
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self.sock.bind(config.listen)
        except OSError as exc:
            raise LinkError(f"cannot listen on {config.listen[0]}:{config.listen[1]}: {exc.strerror}") from None
        except (socket.gaierror, OverflowError) as exc:
            raise LinkError(f"cannot listen on {config.listen[0]}:{config.listen[1]}: {exc}") from None
        self.sock.setblocking(False)

    @property
    def address(self) -> Address:
        return self.sock.getsockname()

    def close(self) -> None:
        self.sock.close()

    # -- I/O ------------------------------------------------------------------------------------------
    def send(self, messages: list) -> None:
        if not messages or not self.peers:
            return
        enc = self.encoder
        for msg in messages:
            try:
                buf = msg.pack(enc)
            except Exception:  # a message we built with a bad field: report, keep flying
                print(f"companion-sitl: cannot encode {msg.get_type()}:\n{traceback.format_exc()}", file=sys.stderr)
                continue
            enc.seq = (enc.seq + 1) % 256
            for peer in self.peers:
                try:
                    self.sock.sendto(buf, peer)
                except OSError as exc:
                    if exc.errno not in (errno.ECONNREFUSED, errno.EAGAIN, errno.ENOBUFS, errno.EHOSTUNREACH,
                                         errno.ENETUNREACH):
                        raise
            self.sent += 1

    def poll(self) -> None:
        """Read every pending datagram, decode, hand messages to the emulator, send the replies."""
        while True:
            try:
                data, addr = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return
            except ConnectionResetError:
                continue
            parser = self.parsers.get(addr)
            if parser is None:
                parser = mavlink.MAVLink(None)
                parser.robust_parsing = True
                self.parsers[addr] = parser
                if addr not in self.peers:
                    self.peers.append(addr)
            try:
                msgs = parser.parse_buffer(data) or []
            except mavlink.MAVError:
                continue
            for msg in msgs:
                if msg.get_type() == "BAD_DATA":
                    continue
                self.received += 1
                try:
                    replies = self.emu.handle(msg)
                except Exception:  # a bad message must not take the vehicle down; report it
                    print(f"companion-sitl: error handling {msg.get_type()} from {addr}:\n"
                          f"{traceback.format_exc()}", file=sys.stderr)
                    continue
                self.send(replies)

    # -- loop -------------------------------------------------------------------------------------------
    def run(self) -> None:
        """Until :attr:`stop_requested` or ``duration_s`` of simulated time."""
        emu, cfg = self.emu, self.config
        speedup = cfg.speedup
        paced = math.isfinite(speedup)
        wall0 = self.clock()
        cpu0 = time.process_time()
        sim0 = emu.time_s
        try:
            self._loop(wall0, sim0, speedup, paced)
        finally:
            self.wall_s = self.clock() - wall0
            self.cpu_s = time.process_time() - cpu0

    def _loop(self, wall0: float, sim0: float, speedup: float, paced: bool) -> None:
        emu, cfg = self.emu, self.config
        while not self.stop_requested:
            if cfg.duration_s is not None and emu.time_s >= cfg.duration_s - 1e-9:
                break
            self.poll()
            self.send(emu.step())
            if paced:
                target = wall0 + (emu.time_s - sim0) / speedup
                while not self.stop_requested:
                    wait = target - self.clock()
                    if wait <= 0:
                        break
                    # Sleep on the socket so commands are answered as soon as they arrive.
                    readable, _, _ = select.select([self.sock], [], [], wait)
                    if readable:
                        self.poll()
                    else:
                        break
