"""MAVLink links: the only module that reads and writes sockets and serial ports (picking a free
port for a child to listen on is :mod:`companion.mavlink.ports`).

Every link (:class:`BaseLink`) parses what it reads with a parser from an injectable factory,
checks signatures when given a :class:`~companion.mavlink.signing.Signing`, counts what happens
(:class:`LinkCounters`: frames in/out, bad CRC, refused signatures, sequence gaps per source
system/component = loss, send errors, refused and expired peers) and encodes the frames we originate with its
own encoder, so each link has its own advancing sequence number (pymavlink's ``pack()`` does not
advance it; only ``MAVLink.send`` does).

Kinds: :class:`Link` (any pymavlink connection string), :class:`DatagramLink` (a plain datagram
socket: the emulator's UDP port, and :func:`memory_pair` for tests).

A :class:`Link` opens a pymavlink connection string (``udpin:HOST:PORT``, ``udpout:HOST:PORT``,
``tcp:HOST:PORT``, ``tcpin:HOST:PORT``, ``DEVICE:BAUD`` / ``serial:DEVICE:BAUD``) with
``mavutil.mavlink_connection`` for the I/O, but reads **raw bytes** and parses them with its own
sans-I/O ``MAVLink`` parser (MAVLink 2 dialect ``ardupilotmega``, MAVLink 1 accepted), so every
frame comes out together with its exact bytes (``msg.get_msgbuf()``) and can be forwarded
unchanged.

A ``udpin`` link serves several peers at once (QGroundControl, MAVProxy, a script on one port):
each sender address is a :class:`Peer`; :meth:`Link.send` goes to one peer or to all of them.
Only an accepted frame (good CRC, and signature when the link signs) makes a sender a peer; a
link has at most :data:`MAX_PEERS`, forgets one silent for :data:`PEER_TIMEOUT_S`
(:meth:`BaseLink.expire`) and takes at most :data:`MAX_FRAMES_PER_DATAGRAM` frames from one
datagram. A ``udpout`` link is connected to its one peer and hears no one else.
"""

from __future__ import annotations

import errno
import os
import re
import socket
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy  # noqa: F401 - before pymavlink, whose mavextra imports it under a bare `except:` that swallowed a Ctrl-C
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companion.errors import LinkError
from companion.mavlink.signing import signed_frame

#: A socket address: (host, port), or (host, port, flowinfo, scope_id) for IPv6.
Address = tuple[Any, ...]

#: The dialect module every part of the companion uses (MAVLink 2 framing, ardupilotmega).
mavlink = mavlink2

_HOST_PORT = re.compile(r"^(?P<host>[A-Za-z0-9_.\-]+|\[[0-9a-fA-F:]+\]):(?P<port>\d{1,5})$")
_SERIAL = re.compile(r"^(?P<dev>(/dev/|COM)[^:,]+)(?:[:,](?P<baud>\d+))?$")

UDP_MAX = 65535
#: A link answers at most this many peers (UDP senders); a frame from one more is dropped and counted.
MAX_PEERS = 32
#: A learned peer not heard for this long (link clock, s) is forgotten (fixed peers never are).
PEER_TIMEOUT_S = 30.0
#: At most this many frames are taken from one datagram (a 65 KB datagram holds ~3000 small frames;
#: a sender packing an MTU holds ~70): the rest are dropped and counted, never forwarded.
MAX_FRAMES_PER_DATAGRAM = 64


@dataclass(frozen=True)
class Peer:
    """One remote end of a link: ``link`` name plus the peer's address (None: the link's only peer)."""

    link: str
    addr: Address | None = None

    def __str__(self) -> str:
        if self.addr is None:
            return self.link
        return f"{self.link}@{self.addr[0]}:{self.addr[1]}"


@dataclass(frozen=True, kw_only=True)
class Endpoint:
    """A parsed connection string: ``kind`` is udpin, udpout, tcp, tcpin or serial."""

    kind: str
    address: str  # host:port or serial device
    baud: int = 115200

    def pymavlink_device(self) -> str:
        if self.kind == "serial":
            return self.address
        return f"{self.kind}:{self.address}"

    def __str__(self) -> str:
        if self.kind == "serial":
            return f"{self.address}:{self.baud}"
        return f"{self.kind}:{self.address}"


CONNECTION_FORMS = "udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT or DEVICE:BAUD"


def parse_endpoint(conn: str) -> Endpoint:
    """Check a pymavlink connection string; raises :class:`LinkError` with a one-line reason."""
    if not isinstance(conn, str) or not conn.strip():
        raise LinkError(f"empty connection string (use {CONNECTION_FORMS})")
    conn = conn.strip()
    kind, sep, rest = conn.partition(":")
    typed = kind
    if kind == "udp":  # pymavlink's legacy spelling means "listen"
        kind = "udpin"
    if kind in ("udpin", "tcpin") and sep and rest.isdigit():
        rest = f"127.0.0.1:{rest}"  # a listening port with no host binds to loopback only
    if kind in ("udpin", "udpout", "tcp", "tcpin") and sep:
        m = _HOST_PORT.match(rest)
        if not m:
            raise LinkError(f"bad connection string {conn!r}: expected HOST:PORT after '{typed}:' "
                            f"(forms: {CONNECTION_FORMS})")
        port = int(m.group("port"))
        if not (0 < port < 65536):
            raise LinkError(f"bad connection string {conn!r}: port {port} is outside 1..65535")
        return Endpoint(kind=kind, address=rest)
    if kind == "serial" and sep:
        conn = rest
    m = _SERIAL.match(conn)
    if m:
        baud = int(m.group("baud") or 115200)
        if baud <= 0:
            raise LinkError(f"bad connection string {conn!r}: baud rate must be positive")
        return Endpoint(kind="serial", address=m.group("dev"), baud=baud)
    raise LinkError(f"bad connection string {conn!r}: use {CONNECTION_FORMS} (e.g. /dev/ttyACM0:115200)")


def port_in_use_message(what: str, addr: Address, exc: OSError) -> str:
    """One line for a failed bind of ``addr`` (host, port), naming the port."""
    if exc.errno == errno.EADDRINUSE:
        return (f"cannot listen on {addr[0]}:{addr[1]} ({what}): the port is in use by another program "
                "(another companion or companion-sitl?); choose another port or stop that program")
    return f"cannot listen on {addr[0]}:{addr[1]} ({what}): {exc.strerror or exc}"


def open_connection(name: str, conn: str | Endpoint, **kwargs: Any) -> Any:
    """Check ``conn`` (see :func:`parse_endpoint`) and open it with ``mavutil.mavlink_connection``.

    The one place every link of every command is opened (``companion run`` links, ``companion
    replay --to``): a malformed string, a missing serial device, an unknown host or an OS error
    raise :class:`LinkError` with one line naming the link and the reason.
    """
    ep = conn if isinstance(conn, Endpoint) else parse_endpoint(conn)
    if ep.kind == "serial" and not os.path.exists(ep.address):
        raise LinkError(f"cannot open {name} link {ep}: serial device {ep.address} does not exist")
    if ep.kind in ("udpout", "tcp"):
        host = ep.address.rsplit(":", 1)[0].strip("[]")
        try:
            socket.getaddrinfo(host, None)
        except socket.gaierror:
            raise LinkError(f"cannot open {name} link {ep}: unknown host {host!r}") from None
    if ep.kind == "serial":
        kwargs.setdefault("baud", ep.baud)
    try:
        return mavutil.mavlink_connection(ep.pymavlink_device(), **kwargs)
    except OSError as exc:
        raise LinkError(f"cannot open {name} link {ep}: {exc.strerror or exc}") from None
    except Exception as exc:  # pymavlink raises bare Exception/ValueError for bad devices
        raise LinkError(f"cannot open {name} link {ep}: {exc}") from None


def new_parser() -> mavlink2.MAVLink:
    """A sans-I/O parser: ``parse_buffer(bytes)`` -> messages, each with ``get_msgbuf()`` raw bytes."""
    mav = mavlink2.MAVLink(None, 0, 0)
    mav.robust_parsing = True
    return mav


ParserFactory = Callable[[], mavlink2.MAVLink]
Frame = tuple[Peer, mavlink2.MAVLink_message, bytes, float]
#: ``on_refused(link, peer, msg, reason)``: a CRC-valid frame dropped by the signing check.
RefusedHook = Callable[["BaseLink", Peer, mavlink2.MAVLink_message, str], None]


@dataclass
class LinkCounters:
    """What one link saw. ``lost`` = frames missing from sequence gaps, per "sysid/compid" source."""

    frames_in: int = 0
    frames_out: int = 0
    bad_crc: int = 0          # garbage, truncated frames, bad CRC or length (parser BAD_DATA)
    bad_signature: int = 0    # refused by the signing check (unsigned, wrong key, replayed)
    send_errors: int = 0
    peers_refused: int = 0    # frames from a new sender while the link had MAX_PEERS peers
    peers_expired: int = 0    # learned peers forgotten after PEER_TIMEOUT_S of silence
    datagrams_cut: int = 0    # datagrams whose frames beyond MAX_FRAMES_PER_DATAGRAM were dropped
    lost: int = 0
    lost_by_source: dict[str, int] = field(default_factory=dict)
    _last_seq: dict[tuple[int, int], int] = field(default_factory=dict, repr=False)
    _missing: dict[tuple[int, int], set[int]] = field(default_factory=dict, repr=False)

    def note_seq(self, sysid: int, compid: int, seq: int) -> int:
        """Record one frame's sequence number; returns the change in frames counted lost.

        A forward jump counts the skipped numbers as lost; a frame that arrives late (reordered)
        takes its number back out of the loss; a duplicate or an older frame changes nothing. Jumps of
        128 or more backwards are late/duplicate frames (or a restarted sender), not loss.
        """
        key = (sysid, compid)
        last = self._last_seq.get(key)
        if last is None:
            self._last_seq[key] = seq
            return 0
        gap = (seq - last - 1) & 0xFF
        name = f"{sysid}/{compid}"
        if gap >= 128:  # late or duplicate: the newest sequence number stays the reference
            missing = self._missing.get(key)
            if missing and seq in missing:
                missing.discard(seq)
                self.lost -= 1
                self.lost_by_source[name] -= 1
                return -1
            return 0
        self._last_seq[key] = seq
        if gap == 0:
            return 0
        missing = self._missing.setdefault(key, set())
        if len(missing) > 512:  # only recent numbers can still arrive late
            missing.clear()
        missing.update((last + 1 + i) & 0xFF for i in range(gap))
        missing.discard(seq)
        self.lost += gap
        self.lost_by_source[name] = self.lost_by_source.get(name, 0) + gap
        return gap

    def as_dict(self) -> dict[str, Any]:
        return {"frames_in": self.frames_in, "frames_out": self.frames_out, "bad_crc": self.bad_crc,
                "bad_signature": self.bad_signature, "send_errors": self.send_errors, "lost": self.lost,
                "peers_refused": self.peers_refused, "peers_expired": self.peers_expired,
                "datagrams_cut": self.datagrams_cut, "lost_by_source": dict(sorted(self.lost_by_source.items()))}


class BaseLink:
    """The link interface the router, the companion and the emulator use (see module docstring).

    Subclasses provide ``_recv_datagrams()`` -> ``[(bytes, addr or None)]``, ``_send_to(data, peer)``,
    ``fileno()``, ``close()``. ``read()`` and ``send()`` are common: parsing, signing, counters.

    Args:
        name: short name used in logs and routing ("master", "gcs", "gcs-listen").
        clock: receive-time source (seconds); injected for tests and logs.
        parser_factory: makes the link's parser (default :func:`new_parser`).
        signing: check incoming and sign outgoing frames (None: no signing).
        link_id: the MAVLink 2 signing link id of this link.
    """

    def __init__(self, name: str, *, clock: Callable[[], float] = time.time,
                 parser_factory: ParserFactory = new_parser, signing: Any = None, link_id: int = 0,
                 source: tuple[int, int] = (255, 0)) -> None:
        self.name = name
        self.clock = clock
        self.parser_factory = parser_factory
        self.signing = signing
        self.link_id = link_id
        self.counters = LinkCounters()
        self.encoder = mavlink2.MAVLink(None, *source)
        self.on_refused: RefusedHook | None = None
        self.datagrams = False  # True: every read is one whole datagram (UDP, socket pair)
        # One parser: a stream link has one peer, and a datagram holds whole frames (what is left
        # of one is dropped), so senders cannot interleave inside the parser.
        self._parser = parser_factory()
        self._peers: dict[Address | None, Peer] = {}
        self._heard_s: dict[Address | None, float] = {}  # learned peers -> last accepted frame (link clock)
        self._fixed: set[Address | None] = set()  # peers that never expire (the only one, --out peers)
        self.max_peers = MAX_PEERS
        self.peer_timeout_s = PEER_TIMEOUT_S

    # -- compatibility counters ------------------------------------------------------------------
    @property
    def frames_in(self) -> int:
        return self.counters.frames_in

    @property
    def frames_out(self) -> int:
        return self.counters.frames_out

    @property
    def bad_frames(self) -> int:
        return self.counters.bad_crc + self.counters.bad_signature

    @property
    def peers(self) -> list[Peer]:
        return list(self._peers.values())

    # -- encoding our own frames -----------------------------------------------------------------
    def set_source(self, sysid: int, compid: int) -> None:
        self.encoder.srcSystem, self.encoder.srcComponent = sysid, compid

    def pack(self, msg: Any, *, force_mavlink1: bool = False, encoder: mavlink2.MAVLink | None = None) -> bytes:
        """Encode ``msg`` as this link's source (or as ``encoder``'s, a second identity on the same
        link), advancing that source's sequence number, and sign it when the link signs."""
        enc = self.encoder if encoder is None else encoder
        raw = bytes(msg.pack(enc, force_mavlink1=force_mavlink1))
        enc.seq = (enc.seq + 1) % 256
        if self.signing is not None and not force_mavlink1:
            raw = self.signing.sign(raw, self.link_id)
        return raw

    # -- peers -----------------------------------------------------------------------------------
    def add_fixed_peer(self, addr: Address | None) -> Peer:
        """A peer that is always sent to and never expires (a connected link's only one, ``--out``)."""
        peer = self._peers.get(addr) or Peer(self.name, addr)
        self._peers[addr] = peer
        self._fixed.add(addr)
        self._heard_s.pop(addr, None)
        return peer

    def _admit(self, addr: Address | None, t: float) -> Peer | None:
        """A new peer for ``addr`` (its first accepted frame), or None when the link is full."""
        if len(self._peers) >= self.max_peers:
            self.expire(t)
            if len(self._peers) >= self.max_peers:
                return None
        peer = self._peers[addr] = Peer(self.name, addr)
        return peer

    def expire(self, now: float) -> list[Peer]:
        """Forget learned peers not heard for ``peer_timeout_s`` (link clock, s); returns them."""
        limit = now - self.peer_timeout_s
        gone = [a for a, heard in self._heard_s.items() if heard < limit]
        out = []
        for addr in gone:
            del self._heard_s[addr]
            out.append(self._peers.pop(addr))
        self.counters.peers_expired += len(out)
        return out

    # -- reading ---------------------------------------------------------------------------------
    def _parse(self, data: bytes) -> list[Any]:
        """The frames in ``data`` (BAD_DATA included), at most MAX_FRAMES_PER_DATAGRAM from a datagram."""
        parser = self._parser
        msgs = []
        m = parser.parse_char(data)
        while m is not None:
            msgs.append(m)
            if self.datagrams and len(msgs) >= MAX_FRAMES_PER_DATAGRAM:
                if parser.buf_len() >= mavlink2.HEADER_LEN_V1 + 2:
                    self.counters.datagrams_cut += 1  # at least one more frame (or its start) left unread
                break
            m = parser.parse_char(b"")
        if self.datagrams and parser.buf_len() > 0:
            # A MAVLink frame never spans UDP datagrams: a leftover is a truncated frame (or frames
            # beyond the limit). Drop it so it cannot swallow the start of the next datagram's frame.
            if len(msgs) < MAX_FRAMES_PER_DATAGRAM:
                self.counters.bad_crc += 1
            parser.buf = bytearray()
            parser.buf_index = 0
            parser.expected_length = mavlink2.HEADER_LEN_V1 + 2
        return msgs

    def ingest(self, data: bytes, addr: Address | None = None, t: float | None = None) -> list[Frame]:
        """Parse received bytes from ``addr``: good frames out, everything else counted. Only an
        accepted frame (CRC, and signature when the link signs) makes ``addr`` a peer."""
        t = self.clock() if t is None else t
        c = self.counters
        try:
            msgs = self._parse(data)
        except Exception:  # a corrupt frame must not kill routing
            c.bad_crc += 1
            return []
        peer = self._peers.get(addr)
        out: list[Frame] = []
        signing = self.signing
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                c.bad_crc += 1
                continue
            raw = bytes(msg.get_msgbuf())
            if signing is not None:
                reason = signing.check(raw, msg.get_msgId())
                if reason is not None:
                    c.bad_signature += 1
                    if self.on_refused is not None:
                        self.on_refused(self, peer or Peer(self.name, addr), msg, reason)
                    continue
            if peer is None:
                if signing is not None and signing.require and not signed_frame(raw):
                    # An unsigned frame the link lets through (RADIO_STATUS) makes no stranger a
                    # peer of a signing link: unsigned listeners get no telemetry.
                    c.bad_signature += 1
                    if self.on_refused is not None:
                        self.on_refused(self, Peer(self.name, addr), msg, "unsigned, from a sender not yet heard signed")
                    continue
                peer = self._admit(addr, t)
                if peer is None:
                    c.peers_refused += 1
                    return out
            c.frames_in += 1
            c.note_seq(msg.get_srcSystem(), msg.get_srcComponent(), msg.get_seq())
            out.append((peer, msg, raw, t))
        if out and addr not in self._fixed:
            self._heard_s[addr] = t
        return out

    def _recv_datagrams(self) -> list[tuple[bytes, Address | None]]:
        raise NotImplementedError

    def read(self) -> list[Frame]:
        """Read what is waiting (non-blocking) -> ``[(peer, msg, raw_frame, receive_time_s)]``."""
        out: list[Frame] = []
        for data, addr in self._recv_datagrams():
            out.extend(self.ingest(data, addr))
        return out

    # -- writing ---------------------------------------------------------------------------------
    def _send_to(self, data: bytes, peer: Peer) -> bool:
        raise NotImplementedError

    def send(self, data: bytes, peer: Peer | None = None) -> None:
        """Send raw frame bytes to ``peer`` (None: every peer of this link); failures are counted."""
        c = self.counters
        c.frames_out += 1
        targets = [peer] if peer is not None else list(self._peers.values())
        for p in targets:
            try:
                ok = self._send_to(data, p)
            except Exception:  # a vanished peer or a reconnecting serial port must not stop the others
                ok = False
            if not ok:
                c.send_errors += 1

    def fileno(self) -> int | None:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError


_SOFT_SEND_ERRNOS = (errno.ECONNREFUSED, errno.EAGAIN, errno.EWOULDBLOCK, errno.ENOBUFS, errno.EHOSTUNREACH,
                     errno.ENETUNREACH)


class Link(BaseLink):
    """One pymavlink connection (see module docstring); extra keyword arguments go to :class:`BaseLink`."""

    def __init__(self, name: str, conn: str, *, clock: Callable[[], float] = time.time, **kwargs: Any) -> None:
        super().__init__(name, clock=clock, **kwargs)
        self.endpoint = parse_endpoint(conn)
        ep = self.endpoint
        self.conn = open_connection(name, ep, baud=ep.baud, autoreconnect=ep.kind in ("tcp", "serial"),
                                    retries=1 if ep.kind == "tcp" else 3, source_system=255, source_component=0)
        self._udp_server = ep.kind == "udpin"
        self._udp = ep.kind in ("udpin", "udpout")
        self.datagrams = self._udp
        self.peer_address: Address | None = None  # udpout: the one address it talks to and hears
        if ep.kind == "udpout":
            self._connect_udpout()
        elif ep.kind == "udpin":
            self._bind_udpin()
        if not self._udp_server:
            self.add_fixed_peer(None)

    def _bind_udpin(self) -> None:
        """Listen on a socket of our own without SO_REUSEADDR: pymavlink sets it, and on Linux two
        UDP sockets that both set it share the port (a second companion or emulator would take half
        the datagrams). A port in use is then one error naming it."""
        host, port = self.endpoint.address.rsplit(":", 1)
        addr = (host.strip("[]"), int(port))
        self.conn.port.close()
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind(addr)
        except OSError as exc:
            sock.close()
            raise LinkError(port_in_use_message(f"{self.name} link {self.endpoint}", addr, exc)) from None
        sock.setblocking(False)
        self.conn.port = sock
        self.conn.fd = sock.fileno()

    def _connect_udpout(self) -> None:
        """Connect the ``udpout`` socket to its peer: the kernel then binds it to the local address
        the route to the peer leaves from (not 0.0.0.0) and delivers only the peer's datagrams, so a
        host elsewhere cannot pose as the autopilot or a ground station (pymavlink leaves it unbound)."""
        host, port = self.conn.destination_addr
        try:
            addr = socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)[0][4]
            self.conn.port.connect(addr)
        except (OSError, IndexError) as exc:
            self.close()
            raise LinkError(f"cannot open {self.name} link {self.endpoint}: "
                            f"{getattr(exc, 'strerror', None) or exc}") from None
        self.conn.destination_addr = self.peer_address = (addr[0], addr[1])

    def fileno(self) -> int | None:
        """File descriptor to wait on with select (None when not open yet, e.g. a lost serial port)."""
        if self.endpoint.kind == "tcpin":
            port = getattr(self.conn, "port", None)
            return int(port.fileno() if port is not None else self.conn.listen.fileno())
        if self.endpoint.kind in ("udpin", "udpout", "tcp"):
            try:
                return int(self.conn.port.fileno())
            except (OSError, AttributeError):
                return None
        fd = self.conn.fd
        return None if fd is None else int(fd)

    def _recv_one(self) -> tuple[bytes, Address | None]:
        if self._udp:
            try:
                data, addr = self.conn.port.recvfrom(UDP_MAX)
            except (BlockingIOError, InterruptedError):
                return b"", None
            except OSError as exc:
                # ECONNREFUSED on udpout: nobody listens at the far end yet; keep going.
                if exc.errno in (errno.ECONNREFUSED, errno.EAGAIN, errno.EWOULDBLOCK):
                    return b"", None
                raise
            return data, (addr if self._udp_server else None)
        data = self.conn.recv(4096)
        return (bytes(data) if data else b""), None

    def _recv_datagrams(self) -> list[tuple[bytes, Address | None]]:
        out = []
        for _ in range(64):  # bounded so one busy link cannot starve the others
            try:
                data, addr = self._recv_one()
            except OSError:
                break
            if not data:
                break
            out.append((data, addr))
            if not self._udp:
                break
        return out

    def _send_to(self, data: bytes, peer: Peer) -> bool:
        if self._udp_server:
            self.conn.port.sendto(data, peer.addr)
        elif self._udp:
            try:
                self.conn.port.send(data)  # connected to its one peer
            except OSError as exc:
                if exc.errno in _SOFT_SEND_ERRNOS:
                    return False
                raise
        else:
            self.conn.write(data)  # tcp/serial: pymavlink reconnects on the next read (autoreconnect)
        return True

    def close(self) -> None:
        try:
            self.conn.close()
        except Exception:
            pass


class DatagramLink(BaseLink):
    """A link over a plain datagram socket (UDP or a Unix socket pair).

    ``learn_peers``: every sender becomes a peer (a UDP server, as ArduPilot's UDP input answers
    whoever talks to it); ``fixed_peers``: addresses always sent to; a connected socket (a
    :func:`memory_pair` end) has the single peer ``None``.
    """

    def __init__(self, name: str, sock: socket.socket, *, fixed_peers: Iterable[Address] = (),
                 connected: bool = False, **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self.sock = sock
        self.sock.setblocking(False)
        self.datagrams = True
        self.connected = connected
        if connected:
            self.add_fixed_peer(None)
        for addr in fixed_peers:
            self.add_fixed_peer(tuple(addr))

    @classmethod
    def udp(cls, name: str, listen: tuple[str, int], **kwargs: Any) -> DatagramLink:
        """A UDP socket bound to ``listen``; raises :class:`LinkError` naming the address."""
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind(listen)  # no SO_REUSEADDR: on Linux it lets two UDP sockets share the port
        except OSError as exc:
            sock.close()
            raise LinkError(port_in_use_message(name, listen, exc)) from None
        except (OverflowError, TypeError) as exc:
            sock.close()
            raise LinkError(f"cannot listen on {listen[0]}:{listen[1]}: {exc}") from None
        return cls(name, sock, **kwargs)

    @property
    def address(self) -> Address:
        addr: Address = self.sock.getsockname()
        return addr

    def fileno(self) -> int | None:
        try:
            return self.sock.fileno()
        except OSError:
            return None

    def _recv_datagrams(self) -> list[tuple[bytes, Address | None]]:
        out = []
        for _ in range(256):  # bounded: a flood cannot starve the caller's loop
            try:
                data, addr = self.sock.recvfrom(UDP_MAX)
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionResetError:
                continue
            except OSError:
                break
            out.append((data, None if self.connected else addr))
        return out

    def _send_to(self, data: bytes, peer: Peer) -> bool:
        try:
            if peer.addr is None:
                self.sock.send(data)
            else:
                self.sock.sendto(data, peer.addr)
        except OSError as exc:
            if exc.errno in _SOFT_SEND_ERRNOS:
                return False
            raise
        return True

    def close(self) -> None:
        self.sock.close()


def memory_pair(name_a: str = "a", name_b: str = "b", **kwargs: Any) -> tuple[DatagramLink, DatagramLink]:
    """Two connected in-memory links (a Unix datagram socket pair): what one sends, the other reads.

    Selectable like a real link, so a :class:`~companion.mavlink.router.Router` polls it unchanged.
    ``kwargs`` go to both ends (e.g. ``clock``); give each end its own ``signing`` afterwards.
    """
    a, b = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
    for s in (a, b):
        s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    return DatagramLink(name_a, a, connected=True, **kwargs), DatagramLink(name_b, b, connected=True, **kwargs)
