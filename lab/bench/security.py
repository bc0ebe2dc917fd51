"""``companion bench reliability --table security``: the issue-22 probes, one row each.

Every probe runs the real programs over loopback (127.0.0.1, and 127.0.0.2 as the other host), as
the adversarial probe that found the holes did: the companion in process or as ``companion run``,
the emulator as its own process, pymavlink as the ground station and the attacker. A row says what
was tried, what came of it (measured in this run) and whether the defence held; a probe that cannot
run (no 127.0.0.2, no /proc) says so instead of passing.
"""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from lab.bench.reliability import InProcessCompanion, _mission_path, _start_emulator, _stop_emulator


@dataclass
class SecurityRow:
    probe: str
    result: str
    held: bool | None  # None: could not run here
    seconds: float


def _wait(cond: Callable[[], bool], timeout_s: float, poll_s: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(poll_s)
    return cond()


def _pymav(conn: str, sysid: int = 255, compid: int = 190):
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    return mavutil.mavlink_connection(conn, source_system=sysid, source_component=compid, dialect="ardupilotmega")


def _recv(conn, mtype: str, timeout_s: float, cond=lambda m: True, heartbeat: bool = True):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if heartbeat:
            conn.mav.heartbeat_send(6, 8, 0, 0, 4)
        m = conn.recv_match(type=mtype, blocking=True, timeout=0.05)
        if m is not None and cond(m):
            return m
    return None


def _config(master_port: int, **kw):
    from companion.mavlink.ports import free_udp_port
    from companion.runtime import CompanionConfig

    base = dict(master=f"udpout:127.0.0.1:{master_port}", gcs=(), setpoint_rate_hz=50.0,
                gcs_listen=(f"udpin:127.0.0.1:{free_udp_port()}",))
    base.update(kw)
    return CompanionConfig(**base)


def _listen_port(c) -> int:
    return int(c.companion.cfg.gcs_listen[0].rsplit(":", 1)[1])


# -- the probes ------------------------------------------------------------------------------------------
def spoofed_radio_status() -> tuple[str, bool]:
    from companion.mavlink.ports import free_udp_port

    ap_port = free_udp_port()
    autopilot = _pymav(f"udpin:127.0.0.1:{ap_port}", 1, 1)
    c = InProcessCompanion(_config(ap_port))
    spoof = _pymav(f"udpout:127.0.0.1:{_listen_port(c)}", 1, 68)
    try:
        _recv(autopilot, "HEARTBEAT", 3, lambda m: m.get_srcComponent() == 191, heartbeat=False)
        spoof.mav.radio_status_send(200, 200, 100, 10, 10, 0, 0)  # unsigned is allowed for RADIO_STATUS
        _wait(lambda: bool(c.companion.router.gcs_peers()), 2)
        autopilot.mav.heartbeat_send(12, 3, 81, 19, 3)
        adopted = _wait(lambda: c.companion.state.sysid == 1, 2)
        while autopilot.recv_match(blocking=False):
            pass
        beats = 0
        deadline = time.monotonic() + 2.2
        while time.monotonic() < deadline:
            m = autopilot.recv_match(type="HEARTBEAT", blocking=True, timeout=0.1)
            beats += m is not None and m.get_srcComponent() == 191
    finally:
        c.stop()
        spoof.close()
        autopilot.close()
    return f"autopilot {'adopted' if adopted else 'NOT adopted'}, {beats} companion heartbeats in 2.2 s", adopted and beats > 0


def udpout_forgery() -> tuple[str, bool | None]:
    from pymavlink.dialects.v20 import ardupilotmega as M

    from companion.mavlink.link import Link

    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(("127.0.0.1", 0))
    forger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        forger.bind(("127.0.0.2", 0))
    except OSError:
        peer.close()
        forger.close()
        return "no 127.0.0.2 on this machine", None
    link = Link("master", f"udpout:127.0.0.1:{peer.getsockname()[1]}")
    try:
        link.send(bytes(M.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3).pack(M.MAVLink(None, 1, 191))))
        _, ours = peer.recvfrom(1024)
        forged = bytes(M.MAVLink_statustext_message(2, b"forged").pack(M.MAVLink(None, 1, 1)))
        for _ in range(100):
            forger.sendto(forged, ("127.0.0.1", ours[1]))
        time.sleep(0.1)
        taken = len(link.read())
    finally:
        link.close()
        peer.close()
        forger.close()
    return f"{taken} of 100 forged frames from 127.0.0.2 taken by the master socket", taken == 0


def param_answered(sock: socket.socket, port: int, raw: bytes, timeout_s: float) -> bool:
    """Send ``raw`` (a PARAM_REQUEST_READ frame) from ``sock`` (timeout set) to 127.0.0.1:``port``;
    True when a PARAM_VALUE comes back within ``timeout_s``."""
    from companion.mavlink.link import new_parser

    parser, deadline = new_parser(), time.monotonic() + timeout_s
    sock.sendto(raw, ("127.0.0.1", port))
    while time.monotonic() < deadline:
        try:
            data = sock.recv(65535)
        except socket.timeout:
            continue
        if any(m.get_type() == "PARAM_VALUE" for m in parser.parse_buffer(data) or []):
            return True
    return False


def replay_after_sigkill() -> tuple[str, bool]:
    from pymavlink.dialects.v20 import ardupilotmega as M

    from companion.mavlink.signing import SigningKey, signing_timestamp

    tmp = Path(tempfile.mkdtemp(prefix="sec-replay-"))
    key = SigningKey(bytes(range(1, 33)))
    key.save(tmp / "key")
    mav = M.MAVLink(None, 255, 190)
    mav.signing.secret_key, mav.signing.sign_outgoing = key.secret, True
    mav.signing.link_id, mav.signing.timestamp = 0, signing_timestamp(time.time())
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.1)

    def request() -> bytes:
        raw = bytes(M.MAVLink_param_request_read_message(1, 1, b"WPNAV_RADIUS", -1).pack(mav))
        mav.seq = (mav.seq + 1) % 256
        return raw

    def answered(port: int, raw: bytes, timeout_s: float) -> bool:
        return param_answered(sock, port, raw, timeout_s)

    first, port = _start_emulator(1, 20.0, "--signing-key", str(tmp / "key"))
    try:
        first.wait_started()
        answered(port, request(), 10)
        recorded = [request() for _ in range(5)]
        before = sum(answered(port, r, 1.0) for r in recorded)
        os.kill(first.proc.pid, signal.SIGKILL)
        first.proc.wait(5)
    finally:
        first.stop()
    second, port = _start_emulator(1, 20.0, "--signing-key", str(tmp / "key"))
    try:
        second.wait_started()
        after = sum(answered(port, r, 1.0) for r in recorded)
    finally:
        _stop_emulator(second)
        sock.close()
    return f"{before}/5 signed requests answered, emulator SIGKILLed, restarted: {after}/5 replays answered", after == 0


def user1_bounds() -> tuple[str, bool]:
    from pymavlink.dialects.v20 import ardupilotmega as M

    from companion.mavlink.ports import free_udp_port
    from companion.mission.spec import load_mission
    from companion.planning.geo import cell_to_ned, ned_to_geodetic

    mission = _mission_path()
    spec = load_mission(mission)
    lat, lon, _ = ned_to_geodetic(*cell_to_ned(*spec.goal, spec.rows, spec.cell_size_m), 0.0, spec.origin)
    c = InProcessCompanion(_config(free_udp_port(), mission=mission, execute="guided"))
    gcs = _pymav(f"udpout:127.0.0.1:{_listen_port(c)}")
    depths = (5000.0, 1e6, math.inf, -math.inf, 49.9)
    denied = 0
    try:
        _recv(gcs, "HEARTBEAT", 5, lambda m: m.get_srcComponent() == 191)
        for d in depths:
            for _ in range(3):
                gcs.mav.command_long_send(1, 191, M.MAV_CMD_USER_1, 0, 0, 0, 0, 0, lat, lon, d)
                ack = _recv(gcs, "COMMAND_ACK", 1.0, lambda m: m.command == M.MAV_CMD_USER_1)
                if ack is not None:
                    denied += ack.result == M.MAV_RESULT_DENIED
                    break
    finally:
        c.stop()
        gcs.close()
    return f"{denied}/{len(depths)} goals DENIED (depth 5000, 1e6, +inf, -inf, 49.9 m = the seabed)", \
        denied == len(depths)


def _flying_companion(**kw):
    """(emulator, port, companion, gcs) with the startup mission flying in GUIDED."""
    proc, port = _start_emulator(1, 20.0, "--mission", _mission_path())
    c = InProcessCompanion(_config(port, mission=_mission_path(), execute="guided", **kw))
    gcs = _pymav(f"udpout:127.0.0.1:{_listen_port(c)}")
    _wait(lambda: c.companion.setpoints_sent > 20, 30)
    return proc, c, gcs


def set_mode_elsewhere() -> tuple[str, bool]:
    from pymavlink.dialects.v20 import ardupilotmega as M

    proc, c, gcs = _flying_companion()
    try:
        _recv(gcs, "HEARTBEAT", 5)
        gcs.mav.set_mode_send(77, 1, 2)
        gcs.mav.command_long_send(77, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 2, 0, 0, 0, 0, 0)
        before = c.companion.setpoints_sent
        _recv(gcs, "HEARTBEAT", 1.0, lambda m: False)  # 20 s of vehicle time, the GCS heartbeating
        flying = not c.companion.reports and c.companion.setpoints_sent > before
    finally:
        c.stop()
        gcs.close()
        _stop_emulator(proc)
    return f"mission {'still flying' if flying else 'STOPPED'} 20 s (vehicle) after SET_MODE/DO_SET_MODE to system 77", \
        flying


def _cpu_s(pid: int) -> float:
    fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def flood_3000() -> tuple[str, bool | None]:
    from pymavlink.dialects.v20 import ardupilotmega as M

    from companion.mavlink.link import MAX_PEERS

    if not os.path.exists("/proc/self/stat"):
        return "needs Linux /proc", None
    proc, port = _start_emulator(1, 1.0)
    good = bytes(M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(M.MAVLink(None, 255, 190)))
    try:
        proc.wait_started()
        gcs = _pymav(f"udpout:127.0.0.1:{port}")
        _recv(gcs, "HEARTBEAT", 10)
        for i in range(3000):
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                s.sendto(b"\x00" if i % 2 else good, ("127.0.0.1", port))
            if i % 50 == 49:
                time.sleep(0.005)
        time.sleep(0.5)
        cpu0, t0 = _cpu_s(proc.proc.pid), time.monotonic()
        time.sleep(2.0)
        busy = (_cpu_s(proc.proc.pid) - cpu0) / (time.monotonic() - t0)
        answered = _recv(gcs, "HEARTBEAT", 3) is not None
        gcs.close()
    finally:
        summary, _ = _stop_emulator(proc)
    refused = summary.get("link", {}).get("peers_refused", "?")
    return (f"1500 garbage + 1500 heartbeat datagrams, 3000 addresses: {refused} senders refused "
            f"(at most {MAX_PEERS} peers), real-time emulator at {busy:.0%} of a core after, "
            f"{'still answering' if answered else 'DEAF'}"), busy < 0.2 and answered


def huge_datagram() -> tuple[str, bool]:
    from pymavlink.dialects.v20 import ardupilotmega as M

    from companion.mavlink.link import MAX_FRAMES_PER_DATAGRAM, DatagramLink

    link = DatagramLink.udp("gcs-listen", ("127.0.0.1", 0))
    mav = M.MAVLink(None, 255, 190)
    frames = []
    for _ in range(3000):
        frames.append(bytes(M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mav)))
        mav.seq = (mav.seq + 1) % 256
    datagram = b"".join(frames)[:65000]
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(datagram, link.address)
        got = []
        _wait(lambda: bool(got.extend(link.read()) or got), 1)
    finally:
        link.close()
    return f"one 65 KB datagram of {len(datagram) // len(frames[0])} heartbeats: {len(got)} frames taken", \
        len(got) <= MAX_FRAMES_PER_DATAGRAM


def setup_signing_unsigned() -> tuple[str, bool]:
    from companion.mavlink.signing import signing_timestamp

    proc, port = _start_emulator(1, 20.0)
    c = InProcessCompanion(_config(port))
    gcs = _pymav(f"udpout:127.0.0.1:{_listen_port(c)}")
    try:
        _recv(gcs, "HEARTBEAT", 20, lambda m: m.get_srcComponent() == 1)
        gcs.mav.setup_signing_send(1, 1, list(range(101, 133)), signing_timestamp(time.time()))
        time.sleep(0.5)
        answered = False
        for _ in range(5):
            gcs.mav.param_request_read_send(1, 1, b"WPNAV_RADIUS", -1)
            if _recv(gcs, "PARAM_VALUE", 1.0, lambda m: m.param_id == "WPNAV_RADIUS") is not None:
                answered = True
                break
    finally:
        c.stop()
        gcs.close()
        _stop_emulator(proc)
    return (f"SETUP_SIGNING from a peer through an unsigned companion: "
            f"{'refused, the autopilot still answers' if answered else 'the autopilot was KEYED (locked out)'}"), answered


def abort_restart() -> tuple[str, bool]:
    import dataclasses

    from pymavlink.dialects.v20 import ardupilotmega as M

    state = Path(tempfile.mkdtemp(prefix="sec-abort-")) / "companion-state.json"
    proc, c, gcs = _flying_companion(state_file=str(state))
    try:
        _recv(gcs, "HEARTBEAT", 5)
        gcs.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 16, 0, 0, 0, 0, 0)  # POSHOLD
        _wait(lambda: bool(c.companion.reports), 10)
        config = c.companion.cfg
        c.stop()
        again = InProcessCompanion(dataclasses.replace(config))
        _recv(gcs, "HEARTBEAT", 1.5, lambda m: False)  # 30 s of vehicle time
        refused = again.companion.setpoints_sent == 0 and again.companion.executor is None
        again.stop()
    finally:
        c.stop()
        gcs.close()
        _stop_emulator(proc)
    return (f"GCS POSHOLD mid-mission, companion restarted: "
            f"{'not flown again' if refused else 'FLOWN AGAIN'} (30 s vehicle time)"), refused


def dev_zero_map() -> tuple[str, bool | None]:
    if not os.path.exists("/dev/zero"):
        return "no /dev/zero", None
    done = subprocess.run([sys.executable, "-m", "companion", "plan", "--map", "/dev/zero", "--start", "0,0",
                           "--goal", "1,1"], capture_output=True, text=True, timeout=60)
    lines = done.stderr.strip().splitlines()
    return f"exit {done.returncode}, {len(lines)} stderr line(s): {lines[-1][:70] if lines else ''}", \
        done.returncode == 2 and len(lines) == 1


def crafted_mcap() -> tuple[str, bool]:
    tmp = Path(tempfile.mkdtemp(prefix="sec-mcap-"))
    path = tmp / "bomb.mcap"
    maker = ("import io, sys; from mcap.writer import CompressionType, Writer\n"
             "buf = io.BytesIO(); w = Writer(buf, compression=CompressionType.ZSTD, chunk_size=1 << 31)\n"
             "w.start('', 'bomb'); c = w.register_channel('/companion/link_counters', 'json', "
             "w.register_schema('x', 'jsonschema', b'{}'))\n"
             "[w.add_message(c, log_time=i, publish_time=i, data=bytes(1 << 20)) for i in range(1024)]\n"
             f"w.finish(); open({str(path)!r}, 'wb').write(buf.getvalue()[:-300])\n")
    subprocess.run([sys.executable, "-c", maker], check=True, timeout=120)
    child = subprocess.Popen([sys.executable, "-m", "companion", "log", "info", str(path)], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    _, err = child.stdout.read(), child.stderr.read()
    _, status, usage = os.wait4(child.pid, 0)
    code = os.waitstatus_to_exitcode(status)
    size = path.stat().st_size
    return (f"{size / 1e3:.0f} kB file unpacking to 1 GB: log info exit {code}, peak {usage.ru_maxrss / 1024:.0f} MB, "
            f"{len(err.strip().splitlines())} line"), code == 2 and usage.ru_maxrss < 400 * 1024


PROBES: tuple[tuple[str, Callable[[], tuple[str, bool | None]]], ...] = (
    ("spoofed RADIO_STATUS (sysid 1)", spoofed_radio_status),
    ("udpout forgery from 127.0.0.2", udpout_forgery),
    ("replay after SIGKILL", replay_after_sigkill),
    ("USER_1 absurd depths", user1_bounds),
    ("SET_MODE to system 77", set_mode_elsewhere),
    ("3000-address flood", flood_3000),
    ("65 KB datagram", huge_datagram),
    ("SETUP_SIGNING, unsigned companion", setup_signing_unsigned),
    ("restart after an abort", abort_restart),
    ("--map /dev/zero", dev_zero_map),
    ("crafted MCAP (zstd bomb)", crafted_mcap),
)


def security_rows(progress: Callable[[str], None] = lambda text: None) -> list[SecurityRow]:
    rows = []
    for name, probe in PROBES:
        t0 = time.monotonic()
        try:
            result, held = probe()
        except Exception as exc:  # noqa: BLE001 - a probe that breaks is a row that did not hold
            result, held = f"probe failed: {type(exc).__name__}: {exc}", False
        rows.append(SecurityRow(name, result, held, time.monotonic() - t0))
        progress(name)
    return rows


def print_security_table(rows: list[SecurityRow]) -> int:
    """Print the rows; returns how many did not hold."""
    print(f"{'security probe':<34} {'held':<6} {'seconds':>7}  result")
    for r in rows:
        held = "yes" if r.held else ("n/a" if r.held is None else "NO")
        print(f"{r.probe:<34} {held:<6} {r.seconds:>7.1f}  {r.result}", flush=True)
    return sum(1 for r in rows if r.held is False)
