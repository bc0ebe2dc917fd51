"""``companion bench link``: routed frames/s GCS<->autopilot and added latency per frame.

Topology (all loopback UDP): a fake autopilot socket <- router master link (udpout) and a fake GCS
socket <- router GCS link (udpout), the router being ``companion run`` in its own process (one
core), with logging off, then on (MCAP to a temporary folder), then MAVProxy
(``mavproxy.py --master udpout:... --out udpout:... --non-interactive``) as the reference.

* throughput: ATTITUDE frames in both directions with a bounded number in flight (so the kernel's
  UDP buffers never overflow and drop), frames delivered per second of wall time;
* latency: one frame at a time, send -> arrival at the far socket, minus the same through a direct
  socket-to-socket hop: the median added per frame, in milliseconds.
"""

from __future__ import annotations

import argparse
import os
import select
import shutil
import socket
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from companion.argtypes import positive_float, positive_int
from companion.mavlink.link import mavlink
from lab.errors import HarnessError
from lab.processes import stop_process

REPO = Path(__file__).resolve().parents[2]
ATTITUDE_ID = mavlink.MAVLINK_MSG_ID_ATTITUDE


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("link", help="routing throughput and added latency, companion vs MAVProxy")
    p.add_argument("--seconds", type=positive_float, default=3.0, help="throughput phase length per router (default 3)")
    p.add_argument("--latency-samples", type=positive_int, default=300, help="frames for the latency phase (default 300)")
    p.add_argument("--window", type=positive_int, default=64, help="frames in flight per direction (default 64)")
    p.add_argument("--no-mavproxy", action="store_true", help="skip the MAVProxy reference")
    p.set_defaults(func=run)


def _sock() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
    s.setblocking(False)
    return s


def _frames(sysid: int, compid: int, n: int) -> list[bytes]:
    mav = mavlink.MAVLink(None, sysid, compid)
    return [bytes(mavlink.MAVLink_attitude_message(i + 1, 0.1, 0.2, 0.3, 0.01, 0.02, 0.03).pack(mav)) for i in range(n)]


def _bench_index(data: bytes) -> int | None:
    """ATTITUDE frame's time_boot_ms (our sequence number), None for anything else."""
    if len(data) >= 14 and data[0] == 0xFD and int.from_bytes(data[7:10], "little") == ATTITUDE_ID:
        return struct.unpack_from("<I", data, 10)[0]
    if len(data) >= 10 and data[0] == 0xFE and data[5] == ATTITUDE_ID:
        return struct.unpack_from("<I", data, 6)[0]
    return None


class _Rig:
    """Fake autopilot and GCS sockets; learns the router's addresses from what it sends."""

    def __init__(self) -> None:
        self.ap = _sock()
        self.gcs = _sock()
        self.ap_peer = None  # router's master-side address
        self.gcs_peer = None  # router's gcs-side address

    @property
    def ap_port(self) -> int:
        return self.ap.getsockname()[1]

    @property
    def gcs_port(self) -> int:
        return self.gcs.getsockname()[1]

    def handshake(self, timeout_s: float = 20.0) -> None:
        """Wait until the router has sent to both sides, and the GCS side has been heard by it."""
        hb = mavlink.MAVLink(None, 1, 1)
        gcs_hb = mavlink.MAVLink(None, 255, 190)
        deadline = time.monotonic() + timeout_s
        while (self.ap_peer is None or self.gcs_peer is None) and time.monotonic() < deadline:
            r, _, _ = select.select([self.ap, self.gcs], [], [], 0.2)
            for s in r:
                try:
                    _, addr = s.recvfrom(65535)
                except BlockingIOError:
                    continue
                if s is self.ap:
                    self.ap_peer = addr
                else:
                    self.gcs_peer = addr
            if self.ap_peer:
                self.ap.sendto(bytes(mavlink.MAVLink_heartbeat_message(12, 3, 81, 19, 3, 3).pack(hb)), self.ap_peer)
        if self.ap_peer is None:
            raise HarnessError("router never sent to the autopilot side")
        if self.gcs_peer is None:
            # MAVProxy --out udpout only speaks once the master is heard; the heartbeat above did it.
            raise HarnessError("router never sent to the GCS side")
        self.gcs.sendto(bytes(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(gcs_hb)), self.gcs_peer)
        time.sleep(0.3)
        self.drain()

    def drain(self) -> None:
        for s in (self.ap, self.gcs):
            while True:
                try:
                    s.recvfrom(65535)
                except BlockingIOError:
                    break

    def throughput(self, seconds: float, window: int) -> float:
        """Frames/s delivered, both directions together, with ``window`` in flight per direction."""
        down = _frames(1, 1, 4096)  # autopilot -> GCS
        up = _frames(255, 190, 4096)  # GCS -> autopilot
        sent = {"down": 0, "up": 0}
        got = {"down": 0, "up": 0}
        t0 = time.perf_counter()
        t_end = t0 + seconds
        last_progress = t0
        while True:
            now = time.perf_counter()
            if now >= t_end:
                break
            for d, sock, peer, frames in (("down", self.ap, self.ap_peer, down), ("up", self.gcs, self.gcs_peer, up)):
                while sent[d] - got[d] < window:
                    sock.sendto(frames[sent[d] % len(frames)], peer)
                    sent[d] += 1
            r, _, _ = select.select([self.ap, self.gcs], [], [], 0.05)
            for s in r:
                while True:
                    try:
                        data, _ = s.recvfrom(65535)
                    except BlockingIOError:
                        break
                    if _bench_index(data) is not None:
                        got["up" if s is self.ap else "down"] += 1
                        last_progress = now
            if now - last_progress > 0.5:
                # Frames were lost (router busy, buffers): refill the window rather than stall.
                for d in sent:
                    sent[d] = got[d]
                last_progress = now
        elapsed = time.perf_counter() - t0
        time.sleep(0.2)
        self.drain()
        return (got["down"] + got["up"]) / elapsed

    def latency_ms(self, samples: int) -> list[float]:
        """Send -> arrival time of single frames through the router, ms (autopilot -> GCS)."""
        frames = _frames(1, 1, samples)
        out = []
        for f in frames:
            t0 = time.perf_counter()
            self.ap.sendto(f, self.ap_peer)
            deadline = t0 + 0.5
            while time.perf_counter() < deadline:
                r, _, _ = select.select([self.gcs], [], [], 0.05)
                if not r:
                    continue
                data, _ = self.gcs.recvfrom(65535)
                if data == f:
                    out.append((time.perf_counter() - t0) * 1e3)
                    break
        return out

    def close(self) -> None:
        self.ap.close()
        self.gcs.close()


def direct_latency_ms(samples: int) -> list[float]:
    a, b = _sock(), _sock()
    frames = _frames(1, 1, samples)
    out = []
    for f in frames:
        t0 = time.perf_counter()
        a.sendto(f, b.getsockname())
        select.select([b], [], [], 0.5)
        b.recvfrom(65535)
        out.append((time.perf_counter() - t0) * 1e3)
    a.close()
    b.close()
    return out


def _start(cmd: list[str], cwd: str | None = None) -> subprocess.Popen:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, cwd=cwd)


def _stop(proc: subprocess.Popen) -> None:
    stop_process(proc)


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of one process (Linux /proc; 0 where unavailable)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return 0.0


def _descendants(pid: int) -> list[int]:
    out: list[int] = []
    todo = [pid]
    while todo:
        p = todo.pop()
        try:
            for task in Path(f"/proc/{p}/task").iterdir():
                kids = [int(k) for k in (task / "children").read_text().split()]
                out += kids
                todo += kids
        except (OSError, ValueError):
            pass
    return out


def _cpu_split(pid: int) -> tuple[float, float]:
    """(CPU s of the router process itself, CPU s of its children such as the log writer)."""
    return _cpu_s(pid), sum(_cpu_s(k) for k in _descendants(pid))


def measure(kind: str, args, tmp: str) -> dict:
    rig = _Rig()
    master, gcs = f"udpout:127.0.0.1:{rig.ap_port}", f"udpout:127.0.0.1:{rig.gcs_port}"
    if kind == "mavproxy":
        exe = shutil.which("mavproxy.py") or str(Path(sys.executable).with_name("mavproxy.py"))
        cmd = [sys.executable, exe, f"--master={master}", f"--out={gcs}", "--non-interactive", "--nowait",
               "--no-state", "--streamrate=-1"]
    else:
        cmd = [sys.executable, "-m", "companion", "run", "--master", master, "--gcs", gcs]
        cmd += ["--log-dir", os.path.join(tmp, "logs")] if kind == "companion+log" else ["--no-log"]
    proc = _start(cmd, cwd=tmp)
    try:
        rig.handshake()
        cpu0 = _cpu_split(proc.pid)
        t0 = time.perf_counter()
        fps = rig.throughput(args.seconds, args.window)
        frames = fps * (time.perf_counter() - t0)
        cpu1 = _cpu_split(proc.pid)
        lat = rig.latency_ms(args.latency_samples)
    finally:
        _stop(proc)
        rig.close()

    def per(a: float, b: float) -> float:
        return (b - a) / frames * 1e6 if frames else float("nan")

    return {"fps": fps, "lat": lat, "cpu_us": per(cpu0[0], cpu1[0]), "child_cpu_us": per(cpu0[1], cpu1[1])}


def run(args: argparse.Namespace) -> int:
    base = direct_latency_ms(args.latency_samples)
    base_med = statistics.median(base)
    kinds = ["companion"]
    try:
        import companion.recording.recorder  # noqa: F401

        kinds.append("companion+log")
    except ImportError:
        print("recorder not available: skipping the logging-on run")
    have_mavproxy = not args.no_mavproxy and (shutil.which("mavproxy.py") or
                                              Path(sys.executable).with_name("mavproxy.py").exists())
    if have_mavproxy:
        kinds.append("mavproxy")
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for kind in kinds:
            try:
                results[kind] = measure(kind, args, tmp)
            except RuntimeError as exc:
                print(f"{kind}: failed: {exc}")
    print(f"direct loopback hop: median {base_med:.3f} ms")
    print(f"{'router':<15} {'frames/s':>10} {'added latency median ms':>24} {'p90 ms':>8}")
    for kind, r in results.items():
        lat = r["lat"]
        if lat:
            added = [v - base_med for v in lat]
            med = statistics.median(added)
            p90 = sorted(added)[int(0.9 * (len(added) - 1))]
            print(f"{kind:<15} {r['fps']:>10.0f} {med:>24.3f} {p90:>8.3f}")
        else:
            print(f"{kind:<15} {r['fps']:>10.0f} {'(no frames)':>24}")
    print(f"{'router':<15} {'CPU us/frame':>13} {'children us/frame':>18}   (routing process; its log writer)")
    for kind, r in results.items():
        print(f"{kind:<15} {r['cpu_us']:>13.1f} {r['child_cpu_us']:>18.1f}")
    if "companion" in results and "companion+log" in results and results["companion"]["fps"] > 0:
        loss = 1 - results["companion+log"]["fps"] / results["companion"]["fps"]
        print(f"logging costs {loss * 100:.1f} % of routing throughput at saturation on this machine "
              f"({os.cpu_count()} cores shared by the traffic generator, the router and the log writer)")
        off, on = results["companion"]["cpu_us"], results["companion+log"]["cpu_us"]
        if off > 0:
            print(f"logging adds {100 * (on / off - 1):.1f} % to the routing process's CPU per frame "
                  f"({off:.1f} -> {on:.1f} us); the writer process needs "
                  f"{results['companion+log']['child_cpu_us']:.1f} us per frame of another core")
    if "companion" in results and "mavproxy" in results and results["mavproxy"]["fps"] > 0:
        print(f"companion / MAVProxy throughput: {results['companion']['fps'] / results['mavproxy']['fps']:.1f}x")
    return 0
