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

from companion.mavlink.link import free_udp_port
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
            for m in self.parser.parse_buffer(bytearray(data)) or []:
                self.frames.append((t, bytes(m.get_msgbuf()), m))

    def send(self, msg) -> None:
        enc = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self.conn.write(msg.pack(enc))

    def wait_for(self, pred, timeout=3.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            hits = [m for _, _, m in self.frames if pred(m)]
            if hits:
                return hits
            time.sleep(0.01)
        return []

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


def _assert_timing(lateness_s: np.ndarray) -> None:
    """Each frame within 10 ms of its recorded offset (arrival minus scaled recorded offset, aligned
    on the median so one late first frame does not shift the rest). Two cores shared by many
    processes can delay a single wake-up beyond that, so up to 10 % of the frames may miss it, but
    the typical error must stay small (a wrong scale or drift moves every frame and fails both)."""
    err = np.abs(lateness_s - np.median(lateness_s))
    within = float(np.mean(err < 0.010))
    assert within >= 0.9 and np.median(err) < 0.003, (
        f"{within:.0%} of frames within 10 ms, median {np.median(err) * 1e3:.1f} ms, max {err.max() * 1e3:.1f} ms")


def _replay_and_measure(path, listener, speed):
    plan = plan_replay(open_log(path), ReplayOptions(speed=speed))
    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{listener.port}")
    try:
        sent = run_replay(plan, conn)
    finally:
        conn.close()
    deadline = time.monotonic() + 2
    while len(listener.frames) < sent and time.monotonic() < deadline:
        time.sleep(0.01)
    return plan, sent


def test_replay_at_1x_reproduces_sequence_and_timing_within_10ms(tmp_path, listener):
    path, frames = _vehicle_log(tmp_path)
    plan, sent = _replay_and_measure(path, listener, 1.0)
    assert sent == len(frames)
    assert [raw for _, raw, _ in listener.frames] == [raw for _, raw in frames]
    arrival = np.array([t for t, _, _ in listener.frames])
    recorded = np.array([(t - frames[0][0]) / 1e9 for t, _ in frames])
    _assert_timing(arrival - recorded)


def test_replay_at_4x_runs_four_times_faster(tmp_path, listener):
    path, frames = _vehicle_log(tmp_path, span_s=2.0, n=60)
    _, sent = _replay_and_measure(path, listener, 4.0)
    assert sent == len(frames)
    arrival = np.array([t for t, _, _ in listener.frames])
    recorded = np.array([(t - frames[0][0]) / 1e9 for t, _ in frames])
    ratio = recorded[-1] / (arrival[-1] - arrival[0])
    assert ratio == pytest.approx(4.0, rel=0.03)
    _assert_timing(arrival - recorded / 4)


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
    deadline = time.monotonic() + 2
    while len(listener.frames) < 20 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert [raw for _, raw, _ in listener.frames] == [raw for _, raw in frames]
