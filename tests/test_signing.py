"""MAVLink 2 signing: keys, accept/refuse rules, replay across restarts, logs without secrets,
and the emulator end to end with pymavlink as the ground station (incl. SETUP_SIGNING)."""

from __future__ import annotations

import hashlib
import os
import time

import pytest

from companion.errors import UsageError
from companion.mavlink.link import memory_pair
from companion.mavlink.router import Router
from companion.mavlink.signing import (Signing, SigningKey, SigningState, log_safe, signing_from_options,
                                       signing_timestamp, strip_signature)
from companion.mavlink.heartbeat import companion_heartbeat
from lab.processes import stop_process

from pymavlink.dialects.v20 import ardupilotmega as M

KEY = SigningKey(bytes(range(1, 33)))
OTHER = SigningKey(bytes(range(101, 133)))


def gcs_mav(key: SigningKey | None, sysid: int = 255) -> M.MAVLink:
    """A pymavlink encoder signing as a ground station would (MAVProxy's setup)."""
    mav = M.MAVLink(None, sysid, 190)
    if key is not None:
        mav.signing.secret_key = key.secret
        mav.signing.sign_outgoing = True
        mav.signing.link_id = 0
        mav.signing.timestamp = signing_timestamp(time.time())
    return mav


def frame(mav, msg) -> bytes:
    raw = bytes(msg.pack(mav))
    mav.seq = (mav.seq + 1) % 256
    return raw


def hb(mav) -> bytes:
    return frame(mav, M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))


@pytest.fixture
def signed_pair(tmp_path):
    a, b = memory_pair()
    b.signing = Signing(KEY, SigningState(tmp_path / "state.json"))
    yield a, b
    a.close()
    b.close()


def received(link):
    return [m.get_type() for _, m, _, _ in link.read()]


def test_correctly_signed_frames_are_accepted(signed_pair):
    a, b = signed_pair
    a.send(hb(gcs_mav(KEY)))
    assert received(b) == ["HEARTBEAT"] and b.counters.bad_signature == 0


def test_unsigned_frames_are_dropped_and_counted(signed_pair):
    a, b = signed_pair
    a.send(hb(gcs_mav(None)))
    assert received(b) == [] and b.counters.bad_signature == 1


def test_mavlink1_frames_are_unsigned_and_dropped(signed_pair):
    a, b = signed_pair
    a.send(bytes(M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(gcs_mav(None), force_mavlink1=True)))
    assert received(b) == [] and b.counters.bad_signature == 1


def test_frames_signed_with_another_key_are_dropped(signed_pair):
    a, b = signed_pair
    a.send(hb(gcs_mav(OTHER)))
    assert received(b) == [] and b.counters.bad_signature == 1


def test_radio_status_is_accepted_unsigned_as_the_spec_allows(signed_pair):
    a, b = signed_pair
    a.send(frame(gcs_mav(None, sysid=51), M.MAVLink_radio_status_message(200, 190, 100, 90, 80, 0, 0)))
    assert received(b) == ["RADIO_STATUS"]


def test_a_replayed_frame_is_refused(signed_pair):
    a, b = signed_pair
    raw = hb(gcs_mav(KEY))
    a.send(raw)
    a.send(raw)
    assert received(b) == ["HEARTBEAT"] and b.counters.bad_signature == 1


def test_a_forged_future_timestamp_does_not_lock_out_the_real_sender(signed_pair):
    a, b = signed_pair
    forger = gcs_mav(OTHER)
    forger.signing.timestamp += 10**12
    a.send(hb(forger))
    a.send(hb(gcs_mav(KEY)))
    assert received(b) == ["HEARTBEAT"]


def test_replayed_frames_are_refused_after_a_restart(tmp_path):
    path = tmp_path / "state.json"
    recorded = [hb(gcs_mav(KEY)) for _ in range(3)]
    a, b = memory_pair()
    b.signing = Signing(KEY, SigningState(path))
    a.send(recorded[0])
    a.send(recorded[1])
    assert received(b) == ["HEARTBEAT", "HEARTBEAT"]
    b.signing.state.close()  # a clean shutdown (a crash: see the SIGKILL tests below)
    a.close()
    b.close()
    # "Restart": a new process loads the persisted timestamps.
    a, b = memory_pair()
    b.signing = Signing(KEY, SigningState(path))
    a.send(recorded[0])
    a.send(recorded[1])
    a.send(recorded[2])  # newer than anything seen: accepted
    assert received(b) == ["HEARTBEAT"] and b.counters.bad_signature == 2
    a.close()
    b.close()


def test_a_stale_new_stream_is_refused(signed_pair):
    a, b = signed_pair
    old = gcs_mav(KEY)
    old.signing.timestamp -= 2 * 6_000_000  # two minutes behind our timestamp
    a.send(hb(old))
    assert received(b) == [] and b.counters.bad_signature == 1


def test_our_signed_frames_verify_in_pymavlink():
    a, b = memory_pair()
    a.signing = Signing(KEY, SigningState())
    router = Router(a, [], sysid=1)
    try:
        router.send_own(companion_heartbeat(), to="master")
        router.send_own(companion_heartbeat(), to="master")
        raws = [bytes(m.get_msgbuf()) for _, m, _, _ in b.read()]
        gcs = M.MAVLink(None, 255, 190)
        gcs.signing.secret_key = KEY.secret
        gcs.robust_parsing = True
        msgs = [m for raw in raws for m in gcs.parse_buffer(raw)]
        assert [m.get_type() for m in msgs] == ["HEARTBEAT", "HEARTBEAT"]
        assert all(m.get_signed() for m in msgs) and gcs.signing.goodsig_count == 2
    finally:
        router.close()
        b.close()


def test_logs_never_see_the_key_or_signatures(tmp_path):
    master, autopilot = memory_pair("master", "autopilot")
    gcs, station = memory_pair("gcs", "station")
    signing = Signing(KEY, SigningState())
    for link in (master, gcs):
        link.signing = signing
    router = Router(master, [gcs], sysid=1)
    logged: list[bytes] = []
    lines: list[str] = []
    router.on_frame = lambda peer, msg, raw, t, direction: logged.append(raw)
    router.report_refusals(lines.append)
    router.on_setup_signing = lambda peer, msg, raw: True  # a policy that forwards it (the router alone never does)
    mav = gcs_mav(KEY)
    try:
        new_key = bytes(range(200, 232))
        station.send(frame(mav, M.MAVLink_setup_signing_message(1, 1, list(new_key), 123)))
        station.send(hb(gcs_mav(None)))  # refused -> logged as a line
        while router.poll(0.2):
            pass
        fwd = [m for _, m, _, _ in autopilot.read()]
        assert [m.get_type() for m in fwd] == ["SETUP_SIGNING"]  # forwarded unchanged to the autopilot
        assert bytes(fwd[0].secret_key) == new_key
        assert logged and all(new_key not in raw for raw in logged)
        assert all(not raw[2] & 1 for raw in logged)  # signature blocks stripped
        assert lines and all(KEY.secret.hex() not in line and new_key.hex() not in line for line in lines)
        assert "unsigned" in lines[0]
    finally:
        router.close()
        autopilot.close()
        station.close()


def test_stripped_frames_still_parse():
    raw = hb(gcs_mav(KEY))
    plain = strip_signature(raw)
    p = M.MAVLink(None)
    (msg,) = p.parse_buffer(plain)
    assert msg.get_type() == "HEARTBEAT" and len(plain) == len(raw) - 13


def test_log_safe_redacts_setup_signing():
    mav = gcs_mav(None)
    raw = frame(mav, M.MAVLink_setup_signing_message(1, 1, list(KEY.secret), 5))
    (msg,) = M.MAVLink(None).parse_buffer(raw)
    red, red_raw = log_safe(msg, raw)
    assert list(red.secret_key) == [0xFF] * 32 and KEY.secret not in red_raw
    (again,) = M.MAVLink(None).parse_buffer(red_raw)
    assert again.initial_timestamp == 5


# -- keys and flags ---------------------------------------------------------------------------------
def test_key_file_holds_64_hex_characters(tmp_path):
    p = tmp_path / "key"
    p.write_text(KEY.secret.hex() + "\n")
    assert SigningKey.from_file(p) == KEY
    assert KEY.secret.hex() not in repr(SigningKey.from_file(p)) and "key" in str(KEY)


@pytest.mark.parametrize("text, words", [("abcd", "64 hexadecimal"), ("zz" * 32, "not hexadecimal")])
def test_bad_key_files_give_one_line_errors(tmp_path, text, words):
    p = tmp_path / "key"
    p.write_text(text)
    with pytest.raises(UsageError, match=words):
        SigningKey.from_file(p)


def test_passphrase_key_is_sha256_as_mavproxy():
    assert SigningKey.from_passphrase("fish").secret == hashlib.sha256(b"fish").digest()


def test_the_key_file_is_saved_owner_only(tmp_path):
    p = tmp_path / "k"
    KEY.save(p)
    assert SigningKey.from_file(p) == KEY and (os.stat(p).st_mode & 0o077) == 0


def test_flags_build_a_required_signing_with_state_beside_the_key(tmp_path):
    p = tmp_path / "k"
    KEY.save(p)
    s = signing_from_options(key_file=str(p), passphrase=None, state_file=None, allow_unsigned=None, program="t")
    assert s.require and s.state.path == tmp_path / "k.timestamps"
    with pytest.raises(UsageError):
        signing_from_options(key_file=str(p), passphrase="x", state_file=None, allow_unsigned=None, program="t")


# -- the emulator, end to end ---------------------------------------------------------------------------
def _signed_gcs(port, key: SigningKey | None):
    from sitl_harness import Gcs

    gcs = Gcs(port, speedup=20.0)
    if key is not None:
        gcs.conn.setup_signing(key.secret, sign_outgoing=True)
    return gcs


def _param(gcs, timeout_s=3.0):
    gcs.mav.param_request_read_send(1, 1, b"WPNAV_RADIUS", -1)
    return gcs.recv("PARAM_VALUE", timeout_s, cond=lambda m: m.param_id == "WPNAV_RADIUS")


def test_emulator_with_a_key_answers_signed_requests_and_drops_unsigned_ones(tmp_path):
    from sitl_harness import SitlProcess

    keyfile = tmp_path / "key"
    KEY.save(keyfile)
    proc = SitlProcess("--signing-key", str(keyfile), speedup=20.0)
    signed = _signed_gcs(proc.port, KEY)
    unsigned = _signed_gcs(proc.port, None)
    try:
        assert signed.wait_heartbeat(20) is not None
        assert signed.conn.mav.signing.goodsig_count > 0  # its telemetry is signed with our key
        assert _param(signed) is not None
        unsigned.heartbeat()
        unsigned.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        assert unsigned.recv("COMMAND_ACK", 2.0) is None
    finally:
        signed.close()
        unsigned.close()
        summary = proc.stop()
    assert summary["link"]["bad_signature"] >= 2
    assert "unsigned" in proc.stderr and KEY.secret.hex() not in proc.stderr + proc.stdout
    assert (tmp_path / "key.timestamps").exists()  # timestamps persisted for the next start


def test_setup_signing_turns_signing_on_as_ardupilot_does():
    from sitl_harness import SitlProcess

    proc = SitlProcess(speedup=20.0)
    gcs = _signed_gcs(proc.port, None)
    try:
        assert gcs.wait_heartbeat(20) is not None
        assert _param(gcs) is not None  # no signing yet
        ts = signing_timestamp(time.time())
        gcs.mav.setup_signing_send(1, 1, list(KEY.secret), ts)  # MAVProxy 'signing setup' sends this ...
        gcs.conn.setup_signing(KEY.secret, sign_outgoing=False)  # ... then signs; first: prove unsigned is refused
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and not gcs.conn.mav.signing.goodsig_count:
            gcs.recv("HEARTBEAT", 0.5)  # the emulator signs with the new key once it has it
        assert gcs.conn.mav.signing.goodsig_count > 0
        assert _param(gcs, 2.0) is None
        gcs.mav.signing.sign_outgoing = True
        assert _param(gcs) is not None
        # All-zero key and timestamp 0 turn signing off again.
        gcs.mav.setup_signing_send(1, 1, [0] * 32, 0)  # no reply, as ArduPilot
        gcs.conn.disable_signing()
        assert any(_param(gcs, 1.0) is not None for _ in range(5))  # unsigned is answered again
    finally:
        gcs.close()
        proc.stop()


def test_setup_signing_is_refused_while_armed():
    from sitl_harness import SitlProcess

    proc = SitlProcess(speedup=20.0)
    gcs = _signed_gcs(proc.port, None)
    try:
        assert gcs.wait_heartbeat(20) is not None
        ack = gcs.arm(force=True)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        gcs.mav.setup_signing_send(1, 1, list(KEY.secret), signing_timestamp(time.time()))
        text = gcs.recv("STATUSTEXT", 5, cond=lambda m: "signing" in m.text)
        assert text is not None and "armed" in text.text
        assert _param(gcs) is not None  # still unsigned
    finally:
        gcs.close()
        proc.stop()


def test_companion_and_emulator_with_one_key_route_signed_traffic_and_drop_the_rest(tmp_path):
    """GCS (pymavlink, signing) -> companion (--signing-key) -> emulator (--signing-key), all signed."""
    import threading

    from sitl_harness import SitlProcess, free_udp_port

    from companion.runtime import Companion, CompanionConfig
    from pymavlink import mavutil

    keyfile = tmp_path / "key"
    KEY.save(keyfile)
    emulator = SitlProcess("--signing-key", str(keyfile), "--signing-state", str(tmp_path / "sitl.ts"), speedup=20.0)
    listen = free_udp_port()
    signing = signing_from_options(key_file=str(keyfile), passphrase=None, state_file=str(tmp_path / "comp.ts"),
                                   allow_unsigned=None, program="test")
    lines: list[str] = []
    companion = Companion(CompanionConfig(master=f"udpout:127.0.0.1:{emulator.port}", gcs=(),
                                          gcs_listen=(f"udpin:{listen}",), signing=signing), log=lines.append)
    worker = threading.Thread(target=companion.run, daemon=True)
    worker.start()
    # MAVLink 2 from the first frame: pymavlink re-creates its encoder (dropping the signing set-up)
    # when it switches protocol on the first MAVLink 2 frame it hears (sitl_harness sets MAVLINK20).
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{listen}", source_system=255, source_component=190,
                                     dialect="ardupilotmega")
    gcs.setup_signing(KEY.secret, sign_outgoing=True)
    stranger = mavutil.mavlink_connection(f"udpout:127.0.0.1:{listen}", source_system=255, source_component=190,
                                          dialect="ardupilotmega")
    try:
        def wait(conn, mtype, cond, timeout_s):
            deadline = time.monotonic() + timeout_s
            while time.monotonic() < deadline:
                conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                m = conn.recv_match(type=mtype, blocking=True, timeout=0.1)
                if m is not None and cond(m):
                    return m
            return None

        hb = wait(gcs, "HEARTBEAT", lambda m: m.get_srcSystem() == 1 and m.get_srcComponent() == 1, 30)
        assert hb is not None and hb.get_signed()  # the autopilot's own signed frame, forwarded unchanged
        assert wait(gcs, "HEARTBEAT", lambda m: m.get_srcComponent() == 191 and m.get_signed(), 10) is not None
        gcs.mav.param_request_read_send(1, 1, b"WPNAV_RADIUS", -1)
        assert wait(gcs, "PARAM_VALUE", lambda m: m.param_id == "WPNAV_RADIUS", 10) is not None
        stranger.mav.command_long_send(1, 191, M.MAV_CMD_USER_2, 0, 0, 0, 0, 0, 0, 0, 0)
        stranger.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 2989, 0, 0, 0, 0, 0)
        time.sleep(0.5)
        gcs_link = companion.router.gcs_links[0]
        assert gcs_link.counters.bad_signature >= 2 and not companion.state.armed
        assert any("unsigned" in line for line in lines)
    finally:
        gcs.close()
        stranger.close()
        companion.stop()
        worker.join(10)
        emulator.stop()
    assert all(KEY.secret.hex() not in line for line in lines)
    assert (tmp_path / "comp.ts").exists()
    assert any(line.startswith("link gcs-listen: ") for line in lines)  # counters logged at shutdown


def test_mavproxy_signing_setup_keys_the_emulator(tmp_path):
    """MAVProxy's `signing setup PASSPHRASE` (SETUP_SIGNING) switches the emulator to that key."""
    import shutil
    import subprocess
    import sys

    from sitl_harness import SitlProcess

    exe = shutil.which("mavproxy.py") or str(__import__("pathlib").Path(sys.executable).with_name("mavproxy.py"))
    if not os.path.exists(exe):
        pytest.skip("MAVProxy is not installed")
    proc = SitlProcess(speedup=5.0)
    gcs = _signed_gcs(proc.port, None)
    mavproxy = None
    try:
        assert gcs.wait_heartbeat(20) is not None
        mavproxy = subprocess.Popen(
            [sys.executable, exe, f"--master=udpout:127.0.0.1:{proc.port}", "--non-interactive", "--no-state",
             "--streamrate=-1", "--mav20", "--cmd=module load signing; signing setup fish;"],
            cwd=tmp_path, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            env=dict(os.environ, MAVLINK20="1"))
        gcs.conn.setup_signing(SigningKey.from_passphrase("fish").secret, sign_outgoing=False)  # verify only
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not gcs.conn.mav.signing.goodsig_count:
            gcs.recv("HEARTBEAT", 0.5)  # the emulator signs with the new key once it has it
        assert gcs.conn.mav.signing.goodsig_count > 0
        stop_process(mavproxy)  # its job is done; its own parameter download would answer _param too
        mavproxy = None
        time.sleep(0.3)
        gcs.flush()
        assert _param(gcs, 2.0) is None  # unsigned: dropped now
        gcs.mav.signing.sign_outgoing = True
        assert _param(gcs) is not None
    finally:
        if mavproxy is not None:
            stop_process(mavproxy)
        gcs.close()
        proc.stop()


# -- bad flags: one line, exit 2 -------------------------------------------------------------------------
@pytest.mark.parametrize("module, args, words", [
    ("companion", ["run", "--signing-key", "/nonexistent/key"], "signing key file /nonexistent/key not found"),
    ("companion", ["run", "--gcs-sysid", "0"], "--gcs-sysid must be 1..255"),
    ("companion", ["run", "--signing-state", "x.json"], "need --signing-key"),
    ("sitl", ["--signing-passphrase", ""], "must not be empty"),
    ("companion", ["signing", "setup", "--master", "udpout:nowhere:1", "--key", "pyproject.toml"],
     "expected 64 hexadecimal characters"),
    ("companion", ["signing", "setup", "--master", "bogus", "--key", "/nonexistent/dir/key"], "cannot write the key file"),
])
def test_bad_signing_and_commander_flags_give_one_line_and_exit_2(module, args, words):
    from cli_harness import run_cli

    proc = run_cli(*args, module=module, cwd=os.path.dirname(os.path.dirname(__file__)))
    assert proc.returncode == 2 and words in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_pilot_input_under_the_gcs_id_is_signed_and_numbered_on_a_signing_link(tmp_path):
    master, autopilot = memory_pair("master", "autopilot")
    master.signing = Signing(KEY, SigningState(tmp_path / "companion.json"))
    autopilot.signing = Signing(KEY, SigningState(tmp_path / "autopilot.json"))
    router = Router(master, [], sysid=1)
    pilot = M.MAVLink(None, 255, 191)  # the identity `--execute adrc` overrides under
    try:
        for _ in range(2):
            router.send_as(M.MAVLink_rc_channels_override_message(1, 1, *([1500] * 8)), pilot)
        got = [m for _, m, _, _ in autopilot.read()]
        assert [(m.get_type(), m.get_srcSystem(), m.get_seq()) for m in got] == [
            ("RC_CHANNELS_OVERRIDE", 255, 0), ("RC_CHANNELS_OVERRIDE", 255, 1)]
        assert autopilot.counters.bad_signature == 0
    finally:
        router.close()
        autopilot.close()


def test_a_state_file_not_closed_cleanly_moves_every_timestamp_past_the_save_interval(tmp_path):
    path = tmp_path / "state.json"
    clock = [1.8e9]
    state = SigningState(path, clock=lambda: clock[0], save_every_s=10.0)
    seen = signing_timestamp(clock[0]) + 5
    assert state.accept_stream((0, 255, 190), seen)
    state.save()  # a periodic save, then the process is killed (no close())
    again = SigningState(path, clock=lambda: clock[0], save_every_s=10.0)
    assert again.recovered and again.floor >= seen + 10 * 100_000
    assert not again.accept_stream((0, 255, 190), seen + 100)  # sent after the save, before the crash
    assert not again.accept_stream((0, 42, 1), seen + 100)     # a stream first heard in that interval
    assert again.accept_stream((0, 255, 190), again.floor + 1)
    again.close()
    clean = SigningState(path, clock=lambda: clock[0], save_every_s=10.0)
    assert not clean.recovered and clean.floor == 0


def test_frames_replayed_after_a_sigkill_restart_are_refused(tmp_path):
    """The emulator is killed (SIGKILL) right after accepting a signed request, so its state file
    is older than that request; restarted, it must not take the recorded request again."""
    import signal
    import socket

    from sitl_harness import SitlProcess

    from lab.bench.security import param_answered

    keyfile = tmp_path / "key"
    KEY.save(keyfile)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.1)
    mav = gcs_mav(KEY)

    def request() -> bytes:
        return frame(mav, M.MAVLink_param_request_read_message(1, 1, b"WPNAV_RADIUS", -1))

    def answered(proc, raw: bytes, timeout_s: float = 2.0) -> bool:
        return param_answered(sock, proc.port, raw, timeout_s)

    first = SitlProcess("--signing-key", str(keyfile), speedup=20.0)
    try:
        assert first.wait_started() is not None
        assert answered(first, request(), 10.0)
        recorded = request()
        assert answered(first, recorded)
        os.kill(first.proc.pid, signal.SIGKILL)
        first.proc.wait(5)
    finally:
        first.stop()
    second = SitlProcess("--signing-key", str(keyfile), speedup=20.0)
    try:
        assert second.wait_started() is not None
        assert not answered(second, recorded, 3.0)
        mav.signing.timestamp = signing_timestamp(time.time()) + 11 * 100_000  # a clock past the crash margin
        assert answered(second, request(), 5.0)
    finally:
        summary = second.stop()
        sock.close()
    assert summary["link"]["bad_signature"] >= 1


class _Through:
    """A ground station -> companion (thread) -> emulator (process) rig; keys optional."""

    def __init__(self, tmp_path, key: SigningKey | None, gcs_key: SigningKey | None = None) -> None:
        import threading

        from pymavlink import mavutil
        from sitl_harness import SitlProcess, free_udp_port

        from companion.runtime import Companion, CompanionConfig

        args = ()
        signing = None
        if key is not None:
            self.keyfile = tmp_path / "key"
            key.save(self.keyfile)
            (tmp_path / "sitl-key").write_text(key.secret.hex())
            args = ("--signing-key", str(tmp_path / "sitl-key"), "--signing-state", str(tmp_path / "sitl.ts"))
            signing = signing_from_options(key_file=str(self.keyfile), passphrase=None,
                                           state_file=str(tmp_path / "comp.ts"), allow_unsigned=None, program="t")
        self.emulator = SitlProcess(*args, speedup=20.0)
        listen = free_udp_port()
        self.lines: list[str] = []
        self.companion = Companion(CompanionConfig(master=f"udpout:127.0.0.1:{self.emulator.port}", gcs=(),
                                                   gcs_listen=(f"udpin:{listen}",), signing=signing),
                                   log=self.lines.append)
        self.worker = threading.Thread(target=self.companion.run, daemon=True)
        self.worker.start()
        self.gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{listen}", source_system=255, source_component=190,
                                              dialect="ardupilotmega")
        if gcs_key is not None:
            self.gcs.setup_signing(gcs_key.secret, sign_outgoing=True)

    def wait(self, mtype, cond, timeout_s):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.gcs.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            m = self.gcs.recv_match(type=mtype, blocking=True, timeout=0.1)
            if m is not None and cond(m):
                return m
        return None

    def param(self, timeout_s=5.0):
        for _ in range(max(1, int(timeout_s))):
            self.gcs.mav.param_request_read_send(1, 1, b"WPNAV_RADIUS", -1)
            m = self.wait("PARAM_VALUE", lambda m: m.param_id == "WPNAV_RADIUS", 1.0)
            if m is not None:
                return m
        return None

    def close(self):
        self.gcs.close()
        self.companion.stop()
        self.worker.join(10)
        self.emulator.stop()


def test_setup_signing_through_a_companion_that_does_not_sign_is_refused(tmp_path):
    """One SETUP_SIGNING from a peer must not key the autopilot behind an unsigned companion (it
    would lock the companion and every ground station out)."""
    rig = _Through(tmp_path, None)
    try:
        assert rig.wait("HEARTBEAT", lambda m: m.get_srcComponent() == 1, 30) is not None
        assert rig.param() is not None
        rig.gcs.mav.setup_signing_send(1, 1, list(OTHER.secret), signing_timestamp(time.time()))
        text = rig.wait("STATUSTEXT", lambda m: "SETUP_SIGNING" in m.text, 5)
        assert text is not None and "refused" in text.text
        time.sleep(0.3)
        assert rig.param() is not None  # the emulator still answers unsigned requests: no key was set
    finally:
        rig.close()


def test_a_signed_setup_signing_from_the_gcs_rekeys_the_emulator_and_the_companion(tmp_path):
    rig = _Through(tmp_path, KEY, gcs_key=KEY)
    try:
        assert rig.wait("HEARTBEAT", lambda m: m.get_srcComponent() == 1 and rig.companion.state.custom_mode
                        is not None, 30) is not None
        assert rig.param() is not None
        rig.gcs.mav.setup_signing_send(1, 1, list(OTHER.secret), signing_timestamp(time.time()))
        deadline = time.monotonic() + 5  # said with the new key already: read in the companion's log
        while time.monotonic() < deadline and not any("forwarded" in line for line in rig.lines):
            time.sleep(0.05)
        assert any("SETUP_SIGNING from 255: forwarded" in line for line in rig.lines), rig.lines
        rig.gcs.setup_signing(OTHER.secret, sign_outgoing=True)
        assert rig.param() is not None  # companion and emulator both took the new key
        assert SigningKey.from_file(rig.keyfile) == OTHER
        c = rig.companion.router.master.counters  # frames in flight at the switch may be refused, no more
        bad, heard = c.bad_signature, c.frames_in
        time.sleep(0.5)
        assert c.bad_signature == bad and c.frames_in > heard  # the companion was not locked out
    finally:
        rig.close()


def test_signing_setup_keys_the_autopilot_in_one_step(tmp_path):
    """`companion signing setup --master CONN --key FILE`: a new key written, the autopilot keyed
    and checked; then it refuses unsigned requests and answers signed ones."""
    import subprocess
    import sys

    from sitl_harness import REPO, SitlProcess

    proc = SitlProcess(speedup=20.0)
    keyfile = tmp_path / "vehicle.key"
    try:
        done = subprocess.run([sys.executable, "-m", "companion", "signing", "setup", "--master",
                               f"udpout:127.0.0.1:{proc.port}", "--key", str(keyfile)], cwd=REPO,
                              capture_output=True, text=True, timeout=60)
        assert done.returncode == 0, done.stderr
        assert "signs with the key" in done.stdout and "new key written" in done.stdout
        key = SigningKey.from_file(keyfile)
        assert key.secret.hex() not in done.stdout + done.stderr
        assert oct(os.stat(keyfile).st_mode & 0o777) == "0o600"
        unsigned, signed = _signed_gcs(proc.port, None), _signed_gcs(proc.port, key)
        try:
            assert signed.wait_heartbeat(20) is not None
            assert _param(signed) is not None
            assert _param(unsigned, 2.0) is None
        finally:
            unsigned.close()
            signed.close()
    finally:
        proc.stop()


def test_an_unsigned_radio_status_makes_no_stranger_a_peer_of_a_signing_link(tmp_path):
    """RADIO_STATUS passes unsigned, but on a signing link only a signed frame makes a sender a
    peer: an unsigned listener gets no telemetry."""
    import socket

    from companion.mavlink.link import DatagramLink

    link = DatagramLink.udp("gcs-listen", ("127.0.0.1", 0), signing=Signing(KEY, SigningState()))
    radio = frame(gcs_mav(None, sysid=51), M.MAVLink_radio_status_message(200, 190, 100, 10, 10, 0, 0))
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(radio, link.address)
            time.sleep(0.05)
            assert link.read() == [] and link.peers == []
            s.sendto(hb(gcs_mav(KEY)), link.address)  # heard signed: now a peer, its radio's frames pass
            s.sendto(radio, link.address)
            time.sleep(0.05)
            assert [m.get_type() for _, m, _, _ in link.read()] == ["HEARTBEAT", "RADIO_STATUS"]
            assert len(link.peers) == 1
    finally:
        link.close()
