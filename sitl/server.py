"""MAVLink over UDP for the emulator: one :class:`~companion.mavlink.link.DatagramLink`.

``--listen HOST:PORT`` answers every peer that has sent to it (as ArduPilot's UDP input does);
``--out HOST:PORT`` adds fixed peers. Everything sent goes to every peer. MAVLink 2 out, MAVLink 1
and 2 in, system 1 component 1, ardupilotmega dialect. The link counts frames, bad CRCs, refused
signatures, sequence gaps and send errors, and every frame sent advances its sequence number.

Signing (``ServerConfig.signing``): unsigned and wrongly signed frames are dropped and counted;
SETUP_SIGNING is handled as ArduPilot's ``GCS_Signing.cpp`` does: refused while armed (a
warning STATUSTEXT), otherwise the key is stored (in ``signing_key_file`` when given) and used
at once; an all-zero key with timestamp 0 turns signing off. No reply is sent.

Time: the loop advances the emulator one control period at a time and paces it against an
injected clock: real time by default, ``speedup`` times faster, or as fast as possible
(``speedup = inf``, never sleeps). The physics step is fixed whatever the pacing. After a stall
longer than 0.1 s of wall clock vehicle time resumes where it was (:mod:`sitl.pacing`, as
ArduPilot's SITL), said on stderr from :data:`STALL_REPORT_S` on.
"""

from __future__ import annotations

import select
import socket
import sys
import time
import traceback
from dataclasses import dataclass
from typing import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.errors import LinkError
from companion.mavlink.link import DatagramLink
from companion.mavlink.signing import Signing, SigningKey, SigningState
from sitl.emulator import Emulator
from sitl.pacing import Pacer

Address = tuple[str, int]
MAX_DATAGRAM = 65535
#: A stall (wall seconds not replayed) this long is said on stderr; shorter ones are a busy machine's.
STALL_REPORT_S = 0.5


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
    signing: Signing | None = None
    signing_key_file: str | None = None  # where a key set by SETUP_SIGNING is saved


class UdpServer:
    """Runs an :class:`Emulator` behind a UDP socket. ``clock()`` returns seconds (monotonic)."""

    def __init__(self, emulator: Emulator, config: ServerConfig, *,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.emu = emulator
        self.config = config
        self.clock = clock
        self.stop_requested = False
        self.sent = 0
        self.received = 0
        self.pacer = Pacer(config.speedup)  # vehicle time against ``clock``; a stall is not replayed
        self.wall_s = 0.0   # wall-clock and CPU seconds spent in run()
        self.cpu_s = 0.0
        outs = [_resolve(a) for a in config.outs]
        self.link = DatagramLink.udp("sitl", config.listen, fixed_peers=outs, signing=config.signing,
                                     source=(emulator.ap.sysid, 1))
        self.sock = self.link.sock
        self._poller = select.poll()
        self._poller.register(self.sock, select.POLLIN)
        self.link.on_refused = self._refused
        self._refusals_reported = 0
        self._expire_next_s = -float("inf")

    @property
    def address(self) -> Address:
        return self.link.address

    @property
    def counters(self):
        return self.link.counters

    def close(self) -> None:
        if self.link.signing is not None:
            self.link.signing.state.close()
        self.link.close()

    def _refused(self, link, peer, msg, reason: str) -> None:
        # One line per refusal for the first few, then every 100th: a flood must not flood stderr.
        self._refusals_reported += 1
        n = self._refusals_reported
        if n <= 5 or n % 100 == 0:
            print(f"companion-sitl: dropped {msg.get_type()} from {msg.get_srcSystem()}/{msg.get_srcComponent()} "
                  f"at {peer}: {reason} (refused so far: {link.counters.bad_signature})", file=sys.stderr, flush=True)

    def _setup_signing(self, msg) -> list:
        """SETUP_SIGNING as ArduPilot handles it (see module docstring)."""
        if msg.target_system not in (0, self.emu.ap.sysid) or msg.target_component not in (0, 1):
            return []  # not for us (ArduPilot's routing handles only what targets it)
        if self.emu.ap.armed:
            return [mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_WARNING,
                                                       b"ERROR: Won't setup signing when armed")]
        key = SigningKey(bytes(msg.secret_key))
        if key.disables and msg.initial_timestamp == 0:
            if self.link.signing is not None:
                self.link.signing.state.close()
            self.link.signing = None
            return []
        if self.config.signing_key_file:
            try:
                key.save(self.config.signing_key_file)
            except OSError:
                return [mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_WARNING,
                                                           b"ERROR: Failed to save signing key")]
        state = self.link.signing.state if self.link.signing is not None else SigningState()
        state.timestamp = max(state.timestamp, int(msg.initial_timestamp))
        self.link.signing = Signing(key, state, require=True)
        return []

    # -- I/O ------------------------------------------------------------------------------------------
    def send(self, messages: list) -> None:
        link = self.link
        if not messages or not link.peers:
            return
        for msg in messages:
            try:
                buf = link.pack(msg)
            except Exception:  # a message we built with a bad field: report, keep flying
                print(f"companion-sitl: cannot encode {msg.get_type()}:\n{traceback.format_exc()}", file=sys.stderr)
                continue
            link.send(buf)
            self.sent += 1

    def handle_frames(self, frames) -> None:
        """Hand decoded frames to the emulator and send the replies (a bad message is reported, never fatal)."""
        for peer, msg, _raw, _t in frames:
            self.received += 1
            try:
                if msg.get_type() == "SETUP_SIGNING":
                    replies = self._setup_signing(msg)
                else:
                    replies = self.emu.handle(msg)
            except Exception:  # a bad message must not take the vehicle down; report it
                print(f"companion-sitl: error handling {msg.get_type()} from {peer}:\n"
                      f"{traceback.format_exc()}", file=sys.stderr)
                continue
            self.send(replies)

    def poll(self) -> None:
        """Read every pending datagram, decode, hand messages to the emulator, send the replies."""
        # Ask the kernel first: most control steps have nothing waiting, and one zero-timeout poll
        # costs less than a recvfrom that fails with EAGAIN.
        for _ in range(8):  # bounded: a flood delays the next physics step, never stops it
            if not self._readable(0.0):
                break
            self.handle_frames(self.link.read())
        if self.link.signing is not None:
            self.link.signing.state.maybe_save()
        now = self.link.clock()
        if now >= self._expire_next_s:  # forget peers silent for PEER_TIMEOUT_S, once a second
            self._expire_next_s = now + 1.0
            self.link.expire(now)

    def _readable(self, timeout_s: float) -> bool:
        """A datagram is waiting, or arrives within ``timeout_s`` (s; 0: just look)."""
        return bool(self._poller.poll(timeout_s * 1000.0))

    # -- loop -------------------------------------------------------------------------------------------
    def wait_for_connection(self) -> bool:
        """Block until the first datagram arrives (left unread: the loop handles it), with the
        vehicle's clock held at boot, as ArduPilot SITL waits for its first connection. False when
        :attr:`stop_requested` was set first (checked every 0.2 s)."""
        while not self.stop_requested:
            if self._readable(0.2):
                return True
        return False

    def run(self) -> None:
        """Until :attr:`stop_requested` or ``duration_s`` of simulated time."""
        wall0 = self.clock()
        cpu0 = time.process_time()
        self.pacer.start(wall0, self.emu.time_s)
        try:
            self._loop()
        finally:
            self.wall_s = self.clock() - wall0
            self.cpu_s = time.process_time() - cpu0

    def _loop(self) -> None:
        emu, cfg, pacer = self.emu, self.config, self.pacer
        while not self.stop_requested:
            if cfg.duration_s is not None and emu.time_s >= cfg.duration_s - 1e-9:
                break
            self.poll()
            self.send(emu.step())
            if pacer.paced:
                while not self.stop_requested:
                    dropped = pacer.dropped_s
                    wait = pacer.wait_s(self.clock(), emu.time_s)
                    if pacer.dropped_s - dropped >= STALL_REPORT_S:
                        print(f"companion-sitl: the loop stalled {pacer.dropped_s - dropped:.1f} s (wall clock): "
                              "vehicle time resumes where it was", file=sys.stderr, flush=True)
                    if wait <= 0:
                        break
                    # Sleep on the socket so commands are answered as soon as they arrive.
                    if self._readable(wait):
                        self.poll()
                    else:
                        break
