"""``companion bench reliability``: mission upload + read-back through the seeded fault proxy.

Topology (loopback UDP): the companion's mission client on a :class:`Link` (udpout) ->
:class:`~companion.testing.faults.FaultProxy` (loss each way, a thread) -> the emulator process
(``python -m sitl`` at a speed-up; a crash is a non-zero count in the table). Each try uploads a 10-waypoint
mission with the companion's uploader (mavlink.io handshake, ArduPilot's deviations), downloads
it again and compares; a try counts as completed when the read-back equals what was sent.

Prints one row per loss rate: tries completed/attempted, datagrams dropped vs delivered by the
proxy, the client's link counters (sequence gaps = frames it saw lost), crashes (must be 0).
Link cuts (the autopilot link for 5 s, a GCS link for 8 s, mid-mission): one row per scenario,
and a SIGKILLed companion restarted (:mod:`companion.bench.link_cuts`). Not measured here yet: parameter fetch through the companion,
guided/adrc flights at 10 % loss and the one-hour soak.
"""

from __future__ import annotations

import argparse
import os
import queue
import select
import threading
import time
from dataclasses import dataclass

from companion.argtypes import non_negative_int, positive_float, positive_int


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("reliability", help="mission upload through a lossy link (seeded fault proxy), link cuts")
    p.add_argument("--tries", type=positive_int, default=100, help="uploads per loss rate (default 100)")
    p.add_argument("--loss", type=float, action="append", default=None, metavar="P",
                   help="loss rate each way, repeatable (default 0.2 and 0.3)")
    p.add_argument("--duplicate", type=float, default=0.02, help="duplicate rate each way (default 0.02)")
    p.add_argument("--reorder", type=float, default=0.02, help="reorder rate each way (default 0.02)")
    p.add_argument("--delay-ms", type=float, default=5.0, help="one-way delay (default 5 ms, plus 5 ms jitter)")
    p.add_argument("--timeout", type=positive_float, default=0.3, metavar="S",
                   help="uploader's wait before a retry (default 0.3 s; the protocol default is 1.5 s)")
    p.add_argument("--retries", type=positive_int, default=10, help="uploader retries per step (default 10)")
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument("--table", choices=("all", "uploads", "link-cuts"), default="all",
                   help="which tables to run (default all)")
    p.set_defaults(func=run)


@dataclass
class TrialResult:
    completed: int
    attempted: int
    failures: list[str]
    proxy: object
    client_counters: dict
    emulator_counters: dict
    seconds: float
    crashes: int


class _Client:
    """The companion's mission client on one link, as ``send``/``recv`` for :mod:`companion.mission.protocol`."""

    def __init__(self, conn: str) -> None:
        from companion.mavlink.link import Link

        self.link = Link("master", conn)
        self.link.set_source(1, 191)
        self.inbox: queue.SimpleQueue = queue.SimpleQueue()

    def send(self, msg) -> None:
        self.link.send(self.link.pack(msg))

    def recv(self, timeout_s: float):
        try:
            return self.inbox.get_nowait()
        except queue.Empty:
            pass
        fd = self.link.fileno()
        if fd is not None:
            ready, _, _ = select.select([fd], [], [], timeout_s)
            if ready:
                for _, msg, _, _ in self.link.read():
                    if msg.get_type().startswith("MISSION"):
                        self.inbox.put(msg)
        try:
            return self.inbox.get_nowait()
        except queue.Empty:
            return None

    def close(self) -> None:
        self.link.close()


def mission(n: int = 10):
    from companion.mission.items import mission_items

    class _Wp:
        def __init__(self, i: int) -> None:
            self.lat, self.lon, self.depth_m = 33.8103 + i * 2e-5, -118.3938 + (i % 3) * 2e-5, 1.0 + 0.1 * i

    return mission_items([_Wp(i) for i in range(n)], cruise_speed_m_s=0.8, acceptance_radius_m=0.5)


def _start_emulator(seed: int, speedup: float):
    """The emulator as its own process (as in a real deployment) on a free loopback port."""
    from companion.mavlink.link import free_udp_port
    from sitl.launch import EmulatorProcess

    port = free_udp_port()
    return EmulatorProcess("--seed", str(seed), port=port, speedup=speedup), port


def _stop_emulator(proc) -> tuple[dict, bool]:
    """(its JSON summary, crashed): crashed = it died by itself, wrote no summary or left a traceback."""
    crashed = not proc.alive()
    summary = proc.stop()
    return (dict(summary) if summary else {}), crashed or summary is None or "Traceback" in proc.stderr


def upload_trials(tries: int, *, loss: float, duplicate: float = 0.0, reorder: float = 0.0, delay_s: float = 0.0,
                  jitter_s: float = 0.0, seed: int = 0, timeout_s: float = 0.3, retries: int = 10,
                  speedup: float = 5.0) -> TrialResult:
    """``tries`` upload-and-verify rounds through a fault proxy with ``loss`` each way (see module docstring)."""
    from companion.errors import MissionUploadError
    from companion.mavlink.heartbeat import companion_heartbeat
    from companion.mission.protocol import upload_and_verify
    from companion.testing.faults import FaultProxy, Faults

    proc, port = _start_emulator(seed, speedup)
    faults = Faults(drop=loss, duplicate=duplicate, reorder=reorder, delay_s=delay_s, jitter_s=jitter_s)
    proxy = FaultProxy(("127.0.0.1", port), up=faults, down=faults, seed=seed).start()
    client = _Client(f"udpout:127.0.0.1:{proxy.address[1]}")
    items = mission()
    failures: list[str] = []
    t0 = time.monotonic()
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and client.link.counters.frames_in == 0:  # the emulator is up
            client.send(companion_heartbeat())
            client.recv(0.2)
        for _ in range(tries):
            try:
                upload_and_verify(items, send=client.send, recv=client.recv, target_system=1, target_component=1,
                                  timeout_s=timeout_s, retries=retries)
            except MissionUploadError as exc:
                failures.append(str(exc))
            while client.recv(0.0) is not None:  # late answers of this try must not confuse the next
                pass
    finally:
        seconds = time.monotonic() - t0
        client.close()
        proxy.stop()
        summary, crashed = _stop_emulator(proc)
    return TrialResult(completed=tries - len(failures), attempted=tries, failures=failures, proxy=proxy.stats,
                       client_counters=client.link.counters.as_dict(), emulator_counters=summary.get("link", {}),
                       seconds=seconds, crashes=int(crashed))


def run(args: argparse.Namespace) -> int:
    bad = 0
    if args.table in ("all", "uploads"):
        bad += _upload_table(args)
    bad += _link_cut_table(args)
    return 1 if bad else 0


# -- link cuts (helper linkloss: companion/bench/link_cuts.py) -----------------------------------------
def _link_cut_table(args: argparse.Namespace) -> int:
    if args.table not in ("all", "link-cuts"):
        return 0
    from companion.bench.link_cuts import link_cut_rows, print_link_cut_table, print_restart_row

    print(f"load {' '.join(f'{v:.2f}' for v in os.getloadavg())}; link cuts (vehicle seconds; the companion's "
          "clock runs at the emulator's speed-up x)")
    crashes = print_link_cut_table(link_cut_rows(seed=max(1, args.seed)))
    crashes += print_restart_row(seed=max(1, args.seed))
    print(f"load {' '.join(f'{v:.2f}' for v in os.getloadavg())} at the end")
    return crashes
# -- end of link cuts ----------------------------------------------------------------------------------------


def _upload_table(args: argparse.Namespace) -> int:
    losses = args.loss or [0.2, 0.3]
    print(f"load {' '.join(f'{v:.2f}' for v in os.getloadavg())} (2-core machine, shared); {args.tries} tries per row; "
          f"uploader timeout {args.timeout:g} s, {args.retries} retries; duplicate {args.duplicate:g}, "
          f"reorder {args.reorder:g}, delay {args.delay_ms:g}+{args.delay_ms:g} ms each way; seed {args.seed}")
    print(f"{'fault':<22} {'rate':>5} {'completed':>11} {'proxy dropped/delivered':>24} {'client lost':>12} "
          f"{'emulator lost':>14} {'crashes':>8} {'s':>6}")
    bad = 0
    for loss in losses:
        r = upload_trials(args.tries, loss=loss, duplicate=args.duplicate, reorder=args.reorder,
                          delay_s=args.delay_ms / 1000, jitter_s=args.delay_ms / 1000, seed=args.seed,
                          timeout_s=args.timeout, retries=args.retries)
        st = r.proxy
        dropped = st.up.dropped + st.down.dropped
        delivered = st.up.delivered + st.down.delivered
        print(f"{'mission upload+verify':<22} {loss:>5.0%} {r.completed:>5}/{r.attempted:<5} "
              f"{dropped:>11}/{delivered:<12} {r.client_counters['lost']:>12} {r.emulator_counters.get('lost', '?'):>14} "
              f"{r.crashes:>8} {r.seconds:>6.1f}")
        for f in r.failures[:3]:
            print(f"    failed: {f}")
        bad += r.crashes
    return bad
