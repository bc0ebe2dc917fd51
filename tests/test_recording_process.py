"""The writer-process recorder (what ``companion run`` uses): same file as in-process, crash safety."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from lab.bench.recording import synthetic_frames
from lab.processes import stop_process
from companion.recording.process import ProcessRecorder
from companion.errors import LogFileError
from companion.recording.reader import open_log, vehicle_mission, vehicle_params
from companion.recording.recorder import Recorder

REPO = Path(__file__).resolve().parents[1]
T0 = 1_700_000_000_000_000_000


def _contents(path):
    log = open_log(path)
    return log, [(m.topic, m.log_time_ns, m.data) for m in log.iter_messages()]


def test_process_recorder_writes_the_same_messages_as_the_in_process_one(tmp_path):
    frames = synthetic_frames(2000, seed=9)
    files = []
    for kind, cls in (("proc", ProcessRecorder), ("inproc", Recorder)):
        t = [T0]
        kwargs = {} if cls is ProcessRecorder else {"background_flush": False}
        with cls(tmp_path / kind, clock=lambda: t[0], **kwargs) as rec:  # noqa: B023 (used within this iteration)
            for i, (msg, raw) in enumerate(frames):
                t[0] += 1_000_000
                rec.record_frame("master", "in", raw, None if cls is ProcessRecorder else msg)
                if i % 3 == 0:
                    rec.record_frame("gcs", "out", raw)
            rec.record_event("done", level="warning")
            rec.record_params({"WPNAV_SPEED": 100.0})
            rec.record_mission([mavlink.MAVLink_mission_item_int_message(1, 1, 0, 3, 16, 1, 1, 0, 0, 0, 0,
                                                                         338103130, -1183938670, -2.0, 0)])
        files.append(rec)
    proc, inproc = files
    assert proc.frames_recorded == inproc.frames_recorded == 2000 + 667
    assert proc.messages_written == inproc.messages_written
    log_p, msgs_p = _contents(proc.path)
    _, msgs_i = _contents(inproc.path)
    assert log_p.complete and msgs_p == msgs_i
    assert vehicle_params(log_p) == {"WPNAV_SPEED": (100.0, 9)} and len(vehicle_mission(log_p)) == 1


_CHILD = textwrap.dedent("""
    import sys, time
    from companion.recording.process import ProcessRecorder
    from pymavlink.dialects.v20 import ardupilotmega as mavlink
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    rec = ProcessRecorder(sys.argv[1], name="killed")
    print(rec.path, flush=True)
    i = 0
    while True:
        m = mavlink.MAVLink_system_time_message(time.time_ns() // 1000, i)
        rec.record_frame("master", "in", m.pack(enc))
        i += 1
        time.sleep(0.002)
""")


def test_sigkilled_companion_leaves_a_complete_file(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen([sys.executable, "-c", _CHILD, str(tmp_path)], stdout=subprocess.PIPE, text=True,
                            env=env, cwd=REPO)
    try:
        path = Path(proc.stdout.readline().strip())
        time.sleep(2.0)
        kill_ns = time.time_ns()
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        stop_process(proc, sig=signal.SIGKILL)
        proc.stdout.close()
    deadline = time.monotonic() + 10
    log = None
    while time.monotonic() < deadline:  # the writer process finishes the file after the pipe closes
        try:
            log = open_log(path)
        except LogFileError:  # on a loaded machine the writer may not have written the header yet
            log = None
        if log is not None and log.complete:
            break
        time.sleep(0.1)
    assert log is not None and log.complete
    data = [d for _, _, d in log.mavlink_messages(["SYSTEM_TIME"])]
    counters = [d["time_boot_ms"] for d in data]
    assert counters and counters == list(range(len(counters)))
    assert data[-1]["time_unix_usec"] * 1000 >= kill_ns - 200_000_000  # at most the last ship interval lost
