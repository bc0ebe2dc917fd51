"""Replay: scheduling, timing to a pymavlink listener on loopback, parameter and mission answers."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.mavlink.ports import free_udp_port
from companion.recording.reader import open_log
from companion.recording.recorder import Recorder
from companion.recording.replay import (ReplayOptions, RequestResponder, frame_ids, plan_replay, run_replay,
                                        schedule, select_frames)

REPO = Path(__file__).resolve().parents[1]
T0 = 1_700_000_000_000_000_000


def _vehicle_log(tmp_path, *, span_s=1.2, n=50, seed=4, extra=()):
    """A log of HEARTBEAT/ATTITUDE frames from system 1 at irregular times over ``span_s``."""
    rng = np.random.default_rng(seed)
    times = np.sort(rng.uniform(0, span_s, n - 1))
    times = np.concatenate([[0.0], times])
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    frames = []
    for i, t in enumerate(times):
        if i % 10 == 0:
            m = mavlink.MAVLink_heartbeat_message(12, 3, 209, 19, 4, 3)
        else:
            m = mavlink.MAVLink_attitude_message(i, 0.01 * i, 0, 0, 0, 0, 0)
        frames.append((T0 + int(t * 1e9), bytes(m.pack(enc))))
    with Recorder(tmp_path, clock=lambda: T0, background_flush=False) as rec:
        for t, raw in frames:
            rec.record_frame("master", "in", raw, t_ns=t)
        for item in extra:
            item(rec)
    return rec.path, frames


class Listener:
    """A pymavlink UDP listener stamping each frame's arrival (monotonic seconds)."""

    def __init__(self) -> None:
        self.port = free_udp_port()
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{self.port}")
        self.parser = mavlink.MAVLink(None)
        self.frames: list[tuple[float, bytes, object]] = []
        self._stop = threading.Event()
        self._arrived = threading.Condition()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        import select

        while not self._stop.is_set():
            r, _, _ = select.select([self.conn.fd], [], [], 0.05)
            if not r:
                continue
            data = self.conn.recv()
            t = time.monotonic()
            with self._arrived:
                for m in self.parser.parse_buffer(bytearray(data)) or []:
                    self.frames.append((t, bytes(m.get_msgbuf()), m))
                self._arrived.notify_all()

    def send(self, msg) -> None:
        enc = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self.conn.write(msg.pack(enc))

    def wait_until(self, condition, timeout=5.0) -> bool:
        """Wait for ``condition()`` (checked at each frame received), up to ``timeout`` s."""
        with self._arrived:
            return self._arrived.wait_for(condition, timeout)

    def wait_for(self, pred, timeout=3.0):
        """The frames matching ``pred``, as soon as one arrives (empty after ``timeout`` s)."""
        hits: list = []

        def found() -> bool:
            hits[:] = [m for _, _, m in self.frames if pred(m)]
            return bool(hits)

        self.wait_until(found, timeout)
        return hits

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self.conn.close()


@pytest.fixture
def listener():
    lst = Listener()
    yield lst
    lst.close()


def test_frame_ids_from_v1_and_v2_headers():
    m = mavlink.MAVLink_attitude_message(1, 0, 0, 0, 0, 0, 0)
    v2 = bytes(m.pack(mavlink.MAVLink(None, srcSystem=7, srcComponent=9)))
    enc1 = mavlink.MAVLink(None, srcSystem=3, srcComponent=4)
    enc1.WIRE_PROTOCOL_VERSION = "1.0"
    v1 = bytes(m.pack(enc1))
    assert frame_ids(v2) == (7, 9, 30) and frame_ids(v1) == (3, 4, 30) and frame_ids(b"junk") is None


def test_schedule_scales_offsets_and_window_drops_mission_frames():
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    hb = bytes(mavlink.MAVLink_heartbeat_message(12, 3, 0, 19, 4, 3).pack(enc))
    cnt = bytes(mavlink.MAVLink_mission_count_message(255, 0, 3, 0).pack(enc))
    frames = [(T0 + int(s * 1e9), raw) for s, raw in [(0, hb), (1, cnt), (2, hb), (3, hb), (5, hb)]]
    picked = select_frames(frames, log_start_ns=T0, start_s=1.5, end_s=5)
    assert [t for t, _ in picked] == [T0 + 2_000_000_000, T0 + 3_000_000_000]
    assert [o for o, _ in schedule(select_frames(frames, log_start_ns=T0), speed=4)] == [0, 0.5, 0.75, 1.25]
    with pytest.raises(ValueError):
        ReplayOptions(speed=0)


class SimClock:
    """A simulated monotonic clock: ``sleep`` advances it, plus any stall queued with ``stall_next``."""

    def __init__(self, t0: float = 1000.0) -> None:
        self.t = t0
        self._stall = 0.0

    def __call__(self) -> float:
        return self.t

    def stall_next(self, extra_s: float) -> None:
        """The next sleep returns ``extra_s`` late, as a process preempted on a loaded machine."""
        self._stall = extra_s

    def sleep(self, seconds: float) -> None:
        self.t += seconds + self._stall
        self._stall = 0.0


class StampingLink:
    """A link without a file descriptor (replay then waits with the injected sleep only) that
    stamps each written frame with the clock."""

    fd = None

    def __init__(self, clock) -> None:
        self.clock = clock
        self.sent: list[tuple[float, bytes]] = []
        self.on_write = None

    def write(self, raw: bytes) -> None:
        self.sent.append((self.clock(), bytes(raw)))
        if self.on_write is not None:
            self.on_write(len(self.sent))

    def recv(self, n: int) -> bytes:
        return b""


def _offsets(frames, speed: float) -> np.ndarray:
    return np.array([(t - frames[0][0]) / 1e9 for t, _ in frames]) / speed


def _replay_on_sim_clock(path, speed: float, stall_after: int | None = None, stall_s: float = 0.0):
    clock = SimClock()
    link = StampingLink(clock)
    if stall_after is not None:
        link.on_write = lambda n: clock.stall_next(stall_s) if n == stall_after else None
    plan = plan_replay(open_log(path), ReplayOptions(speed=speed))
    t0 = clock()
    sent = run_replay(plan, link, clock=clock, sleep=clock.sleep)
    return sent, np.array([t for t, _ in link.sent]) - t0, [raw for _, raw in link.sent]


def test_replay_sends_each_frame_at_its_recorded_offset(tmp_path):
    path, frames = _vehicle_log(tmp_path)
    sent, at, raws = _replay_on_sim_clock(path, 1.0)
    assert sent == len(frames) and raws == [raw for _, raw in frames]
    np.testing.assert_allclose(at, _offsets(frames, 1.0), rtol=0, atol=1e-9)


def test_replay_at_4x_sends_four_times_faster(tmp_path):
    path, frames = _vehicle_log(tmp_path, span_s=2.0, n=60)
    _, at, _ = _replay_on_sim_clock(path, 4.0)
    np.testing.assert_allclose(at, _offsets(frames, 4.0), rtol=0, atol=1e-9)


def test_a_late_wake_up_delays_only_the_frames_due_meanwhile(tmp_path):
    """Frames aim at absolute times: after a 300 ms stall (the sleep after frame 9 was sent) the
    frames due during it go out at once,
    in order, and every later frame is back on its recorded time (no drift); none is ever early."""
    path, frames = _vehicle_log(tmp_path, span_s=1.2, n=50)
    due = _offsets(frames, 1.0)
    _, at, raws = _replay_on_sim_clock(path, 1.0, stall_after=10, stall_s=0.3)
    assert raws == [raw for _, raw in frames]
    late = at - due
    assert np.all(late >= -1e-9)
    np.testing.assert_allclose(at[:10], due[:10], rtol=0, atol=1e-9)
    resumed = at[10]  # frame 10 is the first sent after the stall
    assert resumed >= due[9] + 0.3
    backlog = (np.arange(len(due)) >= 10) & (due <= resumed)
    assert backlog.sum() > 1 and np.all(at[backlog] == resumed)  # the backlog goes out at once
    after = due > resumed
    assert np.any(after)
    np.testing.assert_allclose(at[after], due[after], rtol=0, atol=1e-9)


def test_replay_over_loopback_delivers_every_frame_in_order_never_early(tmp_path, listener):
    """The real socket path: a pymavlink listener gets the exact frames in order, and no frame left
    before its offset. How close to the offset it goes on this machine is a figure, not a pass or
    fail: `companion bench replay` prints it."""
    path, frames = _vehicle_log(tmp_path, span_s=0.6, n=30)
    plan = plan_replay(open_log(path), ReplayOptions(speed=1.0))
    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{listener.port}")
    stamps: list[float] = []
    write = conn.write

    def stamped(raw):
        stamps.append(time.monotonic())
        return write(raw)

    conn.write = stamped
    t0 = time.monotonic()
    try:
        sent = run_replay(plan, conn)
    finally:
        conn.close()
    assert sent == len(frames)
    assert listener.wait_until(lambda: len(listener.frames) >= sent)
    assert [raw for _, raw, _ in listener.frames] == [raw for _, raw in frames]
    assert np.all(np.array(stamps) - t0 >= _offsets(frames, 1.0))


def test_replay_answers_parameter_and_mission_download_from_the_log(tmp_path, listener):
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    items = [mavlink.MAVLink_mission_item_int_message(255, 190, seq, 3, 16, int(seq == 0), 1, 0, 0.5, 0,
                                                      float("nan"), 338103130 + 100 * seq, -1183938670, -2.0, 0)
             for seq in range(3)]

    def store(rec):
        rec.record_frame("master", "in", mavlink.MAVLink_param_value_message(b"WPNAV_SPEED", 100.0, 9, 1, 0).pack(enc),
                         t_ns=T0 + 500_000_000)
        rec.record_params({"SYSID_MYGCS": 255.0}, t_ns=T0 + 600_000_000)  # stored only explicitly
        rec.record_mission(items, t_ns=T0 + 700_000_000)

    path, _ = _vehicle_log(tmp_path, extra=[store])
    plan = plan_replay(open_log(path), ReplayOptions())
    assert (plan.responder.sysid, plan.responder.compid) == (1, 1)
    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{listener.port}")
    stop = threading.Event()
    worker = threading.Thread(target=run_replay, args=(plan, conn), kwargs={"loop": True, "stop": stop}, daemon=True)
    worker.start()
    try:
        assert listener.wait_for(lambda m: m.get_type() == "HEARTBEAT")
        listener.send(mavlink.MAVLink_param_request_list_message(1, 1))
        values = listener.wait_for(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "SYSID_MYGCS")
        assert values and values[0].param_value == 255.0 and values[0].param_count == 2
        listener.send(mavlink.MAVLink_param_request_read_message(1, 1, b"WPNAV_SPEED", -1))
        assert listener.wait_for(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "WPNAV_SPEED")
        listener.send(mavlink.MAVLink_mission_request_list_message(1, 1, 0))
        count = listener.wait_for(lambda m: m.get_type() == "MISSION_COUNT")
        assert count and count[0].count == 3 and count[0].target_system == 255
        got = []
        for seq in range(3):
            listener.send(mavlink.MAVLink_mission_request_int_message(1, 1, seq, 0))
            hit = listener.wait_for(lambda m, s=seq: m.get_type() == "MISSION_ITEM_INT" and m.seq == s)
            assert hit, f"no MISSION_ITEM_INT {seq}"
            got.append(hit[0])
        assert [m.x for m in got] == [it.x for it in items] and got[0].current == 1
    finally:
        stop.set()
        worker.join(timeout=3)
        conn.close()


def test_responder_ignores_requests_for_other_systems():
    r = RequestResponder({"A": (1.0, 9)}, [], sysid=1, compid=1)
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    other = mavlink.MAVLink(None).decode(bytearray(mavlink.MAVLink_param_request_list_message(2, 1).pack(gcs)))
    ours = mavlink.MAVLink(None).decode(bytearray(mavlink.MAVLink_param_request_list_message(1, 0).pack(gcs)))
    assert r.handle(other) == [] and len(r.handle(ours)) == 1


def test_replay_command_exits_at_the_end(tmp_path, listener):
    path, frames = _vehicle_log(tmp_path, span_s=0.8, n=20)
    proc = subprocess.run([sys.executable, "-m", "companion", "replay", str(path), "--to",
                           f"udpout:127.0.0.1:{listener.port}", "--speed", "2"],
                          capture_output=True, text=True, timeout=30, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    assert "sent 20 frames" in proc.stderr
    assert listener.wait_until(lambda: len(listener.frames) >= 20)
    assert [raw for _, raw, _ in listener.frames] == [raw for _, raw in frames]


def test_replay_answers_a_mission_download_with_the_mission_the_vehicle_held_at_that_moment(tmp_path):
    def item(seq: int, x: int):
        return mavlink.MAVLink_mission_item_int_message(255, 190, seq, 3, 16, 0, 1, 0, 0.5, 0, 0.0, x, -1183938670,
                                                        -2.0, 0)

    first = [item(s, 338103130 + s) for s in range(2)]
    second = [item(s, 338109999 + s) for s in range(3)]
    path, frames = _vehicle_log(tmp_path, extra=[lambda rec: rec.record_mission(first, t_ns=T0 + 300_000_000),
                                                 lambda rec: rec.record_mission(second, t_ns=T0 + 900_000_000)])
    plan = plan_replay(open_log(path), ReplayOptions(speed=2.0))
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    request = mavlink.MAVLink(None).decode(bytearray(mavlink.MAVLink_mission_request_list_message(1, 1, 0).pack(gcs)))

    def count_at(offset_s: float) -> int:
        plan.responder.now_ns = plan.log_time_ns(offset_s)
        return mavlink.MAVLink(None).decode(bytearray(plan.responder.handle(request)[0])).count

    # Offsets are replay seconds at 2x: 0.25 s is 0.5 s into the log, 0.5 s is 1.0 s into it.
    assert (count_at(0.0), count_at(0.25), count_at(0.5)) == (2, 2, 3)

    class Sink:  # the transport only: what run_replay writes goes nowhere, no GCS asks
        def write(self, raw: bytes) -> None:
            pass

        def recv(self, n: int) -> bytes:
            return b""

    run_replay(plan, Sink(), sleep=lambda s: None, clock=iter(range(10**6)).__next__)
    assert plan.responder.now_ns == frames[-1][0]  # the replay moved the responder along the log
