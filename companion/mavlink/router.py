"""MAVLink routing between the autopilot (master link) and ground stations, like mavlink-router.

Rules (:func:`decide` is the pure decision, testable without sockets):

* every frame from the autopilot side goes to every GCS peer, every frame from a GCS goes to the
  autopilot side, as the **raw bytes received** (never re-encoded);
* a frame whose target is set goes only to peers where that system (and component, when known)
  was heard (a GCS frame for a system heard nowhere still goes to the autopilot side); target
  system 0 is broadcast and is never dropped;
* frames targeted at the companion's own component (vehicle sysid, compid 191) are handled
  locally and not forwarded; commands among them from a system other than the configured ground
  station (``gcs_sysid``, default 255 as ArduPilot's ``SYSID_MYGCS``) are refused with
  COMMAND_ACK DENIED before the companion's logic sees them (:func:`command_allowed`).

:class:`Router` owns the links, the routing table and a select loop; the companion's own frames
are encoded here with its sysid/compid, by each destination link's own encoder (so every link's
sequence number advances, and signs when the link signs), and routed by the same table. The
recorder's hook (``on_frame``) never sees a signing key or a signature block
(:func:`companion.mavlink.signing.log_safe`).
"""

from __future__ import annotations

import select
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Mapping, Protocol

from companion.mavlink.link import BaseLink, Peer, mavlink
from companion.mavlink.signing import log_safe

#: Default ground station system id whose commands the companion obeys (ArduPilot SYSID_MYGCS).
DEFAULT_GCS_SYSID = 255
COMMAND_TYPES = frozenset({"COMMAND_LONG", "COMMAND_INT"})
#: A ground station's system id stays "in use" this long after its last GCS HEARTBEAT (s; the
#: autopilot's GCS failsafe timeout, FS_GCS_TIMEOUT, is 5 s).
GCS_SEEN_S = 5.0
MAX_GCS_SYSTEMS = 255


class CountersSink(Protocol):
    """Where :meth:`Router.shutdown` records the link counters: the part of the companion's
    recorder this layer needs (it may not import ``companion.recording``)."""

    def record_json(self, topic: str, payload: Mapping[str, Any], *, schema_name: str) -> None: ...


@dataclass(frozen=True, kw_only=True)
class Decision:
    """Where one frame goes: ``forward_to`` peers, and whether it is addressed to us (``local``)."""

    forward_to: tuple[Peer, ...] = ()
    local: bool = False


@dataclass
class RoutingTable:
    """Which (sysid, compid) were heard on which peer."""

    components: dict[tuple[int, int], set[Peer]] = field(default_factory=dict)
    systems: dict[int, set[Peer]] = field(default_factory=dict)

    def learn(self, sysid: int, compid: int, peer: Peer) -> None:
        self.components.setdefault((sysid, compid), set()).add(peer)
        self.systems.setdefault(sysid, set()).add(peer)

    def peers_for(self, sysid: int, compid: int) -> set[Peer]:
        """Peers that can reach (sysid, compid); component 0 = any component of the system.

        An unheard component of a heard system goes where the system was heard (a camera
        behind the autopilot's link is reachable through it before it speaks).
        """
        if compid != 0:
            exact = self.components.get((sysid, compid))
            if exact:
                return exact
        return self.systems.get(sysid, set())

    def forget_peer(self, peer: Peer) -> None:
        for peers in self.components.values():
            peers.discard(peer)
        for peers in self.systems.values():
            peers.discard(peer)


def target_of(msg: mavlink.MAVLink_message) -> tuple[int, int]:
    """(target_system, target_component) of a message; (0, 0) when it has no target fields."""
    return int(getattr(msg, "target_system", 0) or 0), int(getattr(msg, "target_component", 0) or 0)


def decide(*, target: tuple[int, int], candidates: Iterable[Peer], table: RoutingTable,
           own: tuple[int, int], unknown_to_all: bool = False) -> Decision:
    """Pure routing decision for one frame.

    Args:
        target: (target_system, target_component) of the frame, (0, 0) for untargeted.
        candidates: the peers on the other side (every GCS peer for an autopilot frame, the
            master peers for a GCS frame), already without the source peer.
        table: the routing table (source already learned).
        own: the companion's (sysid, compid).
        unknown_to_all: a target system heard nowhere goes to every candidate instead of nowhere
            (GCS -> autopilot: the vehicle side is the only place it can be, e.g. before the
            autopilot's first heartbeat).
    """
    ts, tc = target
    if (ts, tc) == own:
        return Decision(forward_to=(), local=True)
    local = ts in (0, own[0]) and tc in (0, own[1])
    cands = tuple(candidates)
    if ts == 0:
        return Decision(forward_to=cands, local=local)
    reach = table.peers_for(ts, tc)
    if not reach and unknown_to_all:
        return Decision(forward_to=cands, local=local)
    return Decision(forward_to=tuple(p for p in cands if p in reach), local=local)


def command_allowed(src_sysid: int, gcs_sysid: int | None) -> bool:
    """May a command to the companion's component from ``src_sysid`` be obeyed?

    ``gcs_sysid`` None accepts every sender; otherwise only that ground station's system id
    (ArduPilot accepts pilot input only from SYSID_MYGCS in the same way). Pure, for any caller
    (the router applies it to COMMAND_LONG/COMMAND_INT addressed to component 191).
    """
    return gcs_sysid is None or src_sysid == gcs_sysid


FrameHook = Callable[[Peer, object, bytes, float, str], None]
COUNTERS_TOPIC = "/companion/link_counters"


def format_counters(counters: dict[str, Any]) -> list[str]:
    """One human line per link of :meth:`Router.counters` (also used by ``companion log info``)."""
    lines = []
    for name, c in counters.get("links", {}).items():
        worst = ", ".join(f"{src} {n}" for src, n in sorted(c.get("lost_by_source", {}).items(),
                                                             key=lambda kv: -kv[1])[:3])
        lines.append(f"link {name}: {c['frames_in']} in, {c['frames_out']} out, {c['lost']} lost"
                     + (f" ({worst})" if worst else "") + f", {c['bad_crc']} bad CRC, "
                     f"{c['bad_signature']} refused signature, {c['send_errors']} send errors")
    if "forwarded" in counters:
        lines.append(f"router: {counters['forwarded']} forwarded, {counters['dropped']} dropped, "
                     f"{counters.get('refused_commands', 0)} commands refused")
    return lines


class Router:
    """Routes frames between ``master`` and ``gcs_links`` and hands every frame to ``on_frame``.

    ``on_frame(peer, msg, raw, t, direction)`` is called for every frame read (direction "in")
    and ``on_sent`` for every frame written (direction "out") - the recorder's hook.
    ``on_message(peer, msg, from_master, decision)`` gets every decoded frame for the companion's
    own logic (telemetry, ACKs, commands to component 191).
    """

    def __init__(self, master: BaseLink, gcs_links: list[BaseLink], *, sysid: int = 1,
                 compid: int = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER,
                 clock: Callable[[], float] = time.time, gcs_sysid: int | None = DEFAULT_GCS_SYSID) -> None:
        self.master = master
        self.gcs_links = list(gcs_links)
        self.links = [master, *self.gcs_links]
        for i, link in enumerate(self.links):
            link.set_source(sysid, compid)
            link.link_id = i  # signing link id = channel number, as ArduPilot does
        self.table = RoutingTable()
        self.clock = clock
        self.compid = compid
        self._mav = mavlink.MAVLink(None, sysid, compid)
        self._lock = threading.Lock()
        #: Systems heard on the autopilot link: the vehicle side, whatever a GCS-side frame claims.
        self.vehicle_sysids: set[int] = set()
        self._gcs_heard_s: dict[int, float] = {}  # sysid -> router clock of its last GCS HEARTBEAT
        self.on_message: Callable[[Peer, object, bool, Decision], None] | None = None
        self.on_frame: FrameHook | None = None
        self.forwarded = 0
        self.dropped = 0
        self.gcs_sysid = gcs_sysid
        self.refused_commands = 0
        self._expire_next_s = -float("inf")
        #: ``on_setup_signing(peer, msg, raw) -> bool``: forward a SETUP_SIGNING from the GCS side?
        #: (None: never.) Called before anything else sees the frame.
        self.on_setup_signing: Callable[[Peer, object, bytes], bool] | None = None
        #: ``on_refused_command(peer, msg)``: a command refused by :func:`command_allowed`.
        self.on_refused_command: Callable[[Peer, object], None] | None = None

    @property
    def sysid(self) -> int:
        return int(self._mav.srcSystem)

    def set_sysid(self, sysid: int) -> None:
        """Adopt the vehicle's system id (learned from its heartbeat)."""
        with self._lock:
            self._mav.srcSystem = sysid
            for link in self.links:
                link.set_source(sysid, self.compid)

    @property
    def gcs_sysids(self) -> frozenset[int]:
        """Systems that are ground stations now: a HEARTBEAT of type GCS heard on a ground-station
        link within the last :data:`GCS_SEEN_S`. Which side a system is on comes from the link it
        was heard on: any other frame from the GCS side (a RADIO_STATUS, which passes unsigned; an
        onboard component such as mavlink2rest under the vehicle's id) makes no system a GCS, and
        the autopilot is adopted from the master link whatever the GCS side said."""
        now = self.clock()
        return frozenset(s for s, t in self._gcs_heard_s.items() if now - t <= GCS_SEEN_S)

    @property
    def own(self) -> tuple[int, int]:
        return self._mav.srcSystem, self.compid

    def gcs_peers(self) -> list[Peer]:
        return [p for link in self.gcs_links for p in link.peers]

    def counters(self) -> dict[str, Any]:
        """Per-link counters plus the router's own, as plain data (for logs and ``log info``)."""
        return {"links": {link.name: link.counters.as_dict() for link in self.links},
                "forwarded": self.forwarded, "dropped": self.dropped, "refused_commands": self.refused_commands}

    def report_refusals(self, log: Callable[[str], None], *, first: int = 5, every: int = 100) -> None:
        """Send one line to ``log`` per refused frame or command: the first ``first``, then every ``every``-th
        (a flood of forged frames must not flood the log). Lines never contain key material."""
        seen = {"n": 0}

        def should(n: int) -> bool:
            return n <= first or n % every == 0

        def on_frame_refused(link: BaseLink, peer: Peer, msg: mavlink.MAVLink_message, reason: str) -> None:
            seen["n"] += 1
            if should(seen["n"]):
                log(f"dropped {msg.get_type()} from {msg.get_srcSystem()}/{msg.get_srcComponent()} on {peer}: "
                    f"{reason} ({link.counters.bad_signature} refused on {link.name} so far)")

        def on_command_refused(peer: Peer, msg: mavlink.MAVLink_message) -> None:
            if should(self.refused_commands):
                log(f"refused command {msg.command} from system {msg.get_srcSystem()} on {peer}: only the ground "
                    f"station system {self.gcs_sysid} may command the companion ({self.refused_commands} so far)")

        for link in self.links:
            link.on_refused = on_frame_refused
        self.on_refused_command = on_command_refused

    def shutdown(self, log: Callable[[str], None] | None = None,
                 recorder: CountersSink | None = None) -> None:
        """Log the counters (one line per link; a ``/companion/link_counters`` record), save the
        signing timestamps and close the links."""
        counters = self.counters()
        if log is not None:
            for line in format_counters(counters):
                log(line)
        if recorder is not None:
            try:
                recorder.record_json(COUNTERS_TOPIC, counters, schema_name="companion.LinkCounters")
            except Exception:  # a closed or failing recorder must not stop the shutdown
                pass
        for link in self.links:
            if link.signing is not None:
                link.signing.state.close()
        self.close()

    def _record(self, peer: Peer, msg: mavlink.MAVLink_message, raw: bytes, t: float, direction: str) -> None:
        """Hand one frame to ``on_frame`` (the recorder) without key material or signature block."""
        if self.on_frame is not None:
            msg, raw = log_safe(msg, raw)
            self.on_frame(peer, msg, raw, t, direction)

    def _link_of(self, peer: Peer) -> BaseLink:
        for link in self.links:
            if link.name == peer.link:
                return link
        raise KeyError(peer.link)

    # -- one frame ---------------------------------------------------------------------------
    def route_frame(self, peer: Peer, msg: mavlink.MAVLink_message, raw: bytes, t: float) -> Decision:
        from_master = peer.link == self.master.name
        src = msg.get_srcSystem()
        self.table.learn(src, msg.get_srcComponent(), peer)
        if from_master:
            self.vehicle_sysids.add(src)
        elif msg.get_msgId() == mavlink.MAVLINK_MSG_ID_HEARTBEAT and msg.type == mavlink.MAV_TYPE_GCS:
            heard = self._gcs_heard_s
            if src in heard or len(heard) < MAX_GCS_SYSTEMS:
                heard[src] = self.clock()
        if self.on_frame is not None:
            self._record(peer, msg, raw, t, "in")
        if not from_master and msg.get_msgId() == mavlink.MAVLINK_MSG_ID_SETUP_SIGNING:
            # A new key for the vehicle: forwarded only when the companion's policy says so (it is
            # then also the companion's key); by default never, as a key set on the autopilot alone
            # would lock the companion (and every other ground station) out.
            gate = self.on_setup_signing
            if gate is None or not gate(peer, msg, raw):
                self.dropped += 1
                return Decision()
        candidates = self.gcs_peers() if from_master else self.master.peers
        decision = decide(target=target_of(msg), candidates=(p for p in candidates if p != peer),
                          table=self.table, own=self.own, unknown_to_all=not from_master)
        for dest in decision.forward_to:
            self._link_of(dest).send(raw, dest if dest.addr is not None else None)
            if self.on_frame is not None:
                self._record(dest, msg, raw, t, "out")
        if decision.forward_to:
            self.forwarded += 1
        elif not decision.local:
            self.dropped += 1
        if (not from_master and decision.local and msg.get_type() in COMMAND_TYPES
                and target_of(msg)[1] == self.compid and not command_allowed(msg.get_srcSystem(), self.gcs_sysid)):
            self.refused_commands += 1
            ack = mavlink.MAVLink_command_ack_message(msg.command, mavlink.MAV_RESULT_DENIED, 0, 0,
                                                      msg.get_srcSystem(), msg.get_srcComponent())
            self._send_msg(ack, [peer])
            if self.on_refused_command is not None:
                self.on_refused_command(peer, msg)
            return decision
        if self.on_message is not None:
            self.on_message(peer, msg, from_master, decision)
        return decision

    def poll(self, timeout_s: float) -> int:
        """Wait up to ``timeout_s`` for frames on any link, route them; returns frames handled."""
        fds = {}
        for link in self.links:
            fd = link.fileno()
            if fd is not None:
                fds[fd] = link
        if not fds:
            time.sleep(timeout_s)
            return 0
        try:
            ready, _, _ = select.select(list(fds), [], [], timeout_s)
        except (OSError, ValueError):
            return 0
        n = 0
        for fd in ready:
            for peer, msg, raw, t in fds[fd].read():
                self.route_frame(peer, msg, raw, t)
                n += 1
        for link in self.links:
            if link.signing is not None:
                link.signing.state.maybe_save()
        now = self.clock()
        if now >= self._expire_next_s:
            self._expire_next_s = now + 1.0
            self.expire_peers()
        return n

    def expire_peers(self) -> list[Peer]:
        """Forget the peers each link forgot (silent for its ``peer_timeout_s``), routes included."""
        gone = [p for link in self.links for p in link.expire(link.clock())]
        for peer in gone:
            self.table.forget_peer(peer)
        return gone

    # -- our own frames ----------------------------------------------------------------------
    def encode(self, msg: mavlink.MAVLink_message) -> bytes:
        """``msg`` as the companion on the master link (advances that link's sequence number)."""
        with self._lock:
            return self.master.pack(msg)

    def _send_msg(self, msg: mavlink.MAVLink_message, dests: list[Peer], encoder: mavlink.MAVLink | None = None) -> None:
        """Encode ``msg`` once per destination link (own sequence number, own signature) and send;
        ``encoder``: another source identity than the companion's (see :meth:`send_as`)."""
        t = self.clock()
        by_link: dict[str, list[Peer]] = {}
        for dest in dests:
            by_link.setdefault(dest.link, []).append(dest)
        for peers in by_link.values():
            link = self._link_of(peers[0])
            with self._lock:
                raw = link.pack(msg, encoder=encoder)
            for dest in peers:
                link.send(raw, dest if dest.addr is not None else None)
                if self.on_frame is not None:
                    self._record(dest, msg, raw, t, "out")

    def send_own(self, msg: mavlink.MAVLink_message, *, to: str = "master") -> None:
        """Encode ``msg`` as the companion and send it: ``to`` is "master", "gcs" or "both".

        Targeted frames for the GCS side go only to the peers where the target was heard.
        """
        dests: list[Peer] = []
        if to in ("master", "both"):
            dests += self.master.peers
        if to in ("gcs", "both"):
            ts, tc = target_of(msg)
            peers = self.gcs_peers()
            if ts != 0:
                reach = self.table.peers_for(ts, tc)
                peers = [p for p in peers if p in reach]
            dests += peers
        self._send_msg(msg, dests)

    def send_as(self, msg: mavlink.MAVLink_message, encoder: mavlink.MAVLink) -> None:
        """Send ``msg`` to the autopilot under ``encoder``'s system/component id and sequence (the
        pilot-input identity, SYSID_MYGCS), signed and logged like the companion's own frames."""
        self._send_msg(msg, self.master.peers, encoder)

    def close(self) -> None:
        for link in self.links:
            link.close()
