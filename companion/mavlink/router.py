"""MAVLink routing between the autopilot (master link) and ground stations, like mavlink-router.

Rules (:func:`decide` is the pure decision, testable without sockets):

* every frame from the autopilot side goes to every GCS peer, every frame from a GCS goes to the
  autopilot side, as the **raw bytes received** (never re-encoded);
* a frame whose target is set goes only to peers where that system (and component, when known)
  was heard (a GCS frame for a system heard nowhere still goes to the autopilot side); target
  system 0 is broadcast and is never dropped;
* frames targeted at the companion's own component (vehicle sysid, compid 191) are handled
  locally and not forwarded.

:class:`Router` owns the links, the routing table and a select loop; the companion's own frames
are encoded here with its sysid/compid and routed by the same table.
"""

from __future__ import annotations

import select
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, Iterable

from companion.mavlink.link import Link, Peer, mavlink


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


def target_of(msg) -> tuple[int, int]:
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


FrameHook = Callable[[Peer, object, bytes, float, str], None]


class Router:
    """Routes frames between ``master`` and ``gcs_links`` and hands every frame to ``on_frame``.

    ``on_frame(peer, msg, raw, t, direction)`` is called for every frame read (direction "in")
    and ``on_sent`` for every frame written (direction "out") - the recorder's hook.
    ``on_message(peer, msg, from_master, decision)`` gets every decoded frame for the companion's
    own logic (telemetry, ACKs, commands to component 191).
    """

    def __init__(self, master: Link, gcs_links: list[Link], *, sysid: int = 1,
                 compid: int = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER,
                 clock: Callable[[], float] = time.time) -> None:
        self.master = master
        self.gcs_links = list(gcs_links)
        self.links = [master, *self.gcs_links]
        self.table = RoutingTable()
        self.clock = clock
        self.compid = compid
        self._mav = mavlink.MAVLink(None, sysid, compid)
        self._lock = threading.Lock()
        self.gcs_sysids: set[int] = set()
        self.on_message: Callable[[Peer, object, bool, Decision], None] | None = None
        self.on_frame: FrameHook | None = None
        self.forwarded = 0
        self.dropped = 0

    @property
    def sysid(self) -> int:
        return self._mav.srcSystem

    def set_sysid(self, sysid: int) -> None:
        """Adopt the vehicle's system id (learned from its heartbeat)."""
        with self._lock:
            self._mav.srcSystem = sysid

    @property
    def own(self) -> tuple[int, int]:
        return self._mav.srcSystem, self.compid

    def gcs_peers(self) -> list[Peer]:
        return [p for link in self.gcs_links for p in link.peers]

    def _link_of(self, peer: Peer) -> Link:
        for link in self.links:
            if link.name == peer.link:
                return link
        raise KeyError(peer.link)

    # -- one frame ---------------------------------------------------------------------------
    def route_frame(self, peer: Peer, msg, raw: bytes, t: float) -> Decision:
        from_master = peer.link == self.master.name
        self.table.learn(msg.get_srcSystem(), msg.get_srcComponent(), peer)
        if not from_master:
            self.gcs_sysids.add(msg.get_srcSystem())
        if self.on_frame is not None:
            self.on_frame(peer, msg, raw, t, "in")
        candidates = self.gcs_peers() if from_master else self.master.peers
        decision = decide(target=target_of(msg), candidates=(p for p in candidates if p != peer),
                          table=self.table, own=self.own, unknown_to_all=not from_master)
        for dest in decision.forward_to:
            self._link_of(dest).send(raw, dest if dest.addr is not None else None)
            if self.on_frame is not None:
                self.on_frame(dest, msg, raw, t, "out")
        if decision.forward_to:
            self.forwarded += 1
        elif not decision.local:
            self.dropped += 1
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
        return n

    # -- our own frames ----------------------------------------------------------------------
    def encode(self, msg) -> bytes:
        with self._lock:
            return bytes(msg.pack(self._mav))

    def send_own(self, msg, *, to: str = "master") -> None:
        """Encode ``msg`` as the companion and send it: ``to`` is "master", "gcs" or "both".

        Targeted frames for the GCS side go only to the peers where the target was heard.
        """
        raw = self.encode(msg)
        t = self.clock()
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
        for dest in dests:
            self._link_of(dest).send(raw, dest if dest.addr is not None else None)
            if self.on_frame is not None:
                self.on_frame(dest, msg, raw, t, "out")

    def close(self) -> None:
        for link in self.links:
            link.close()
