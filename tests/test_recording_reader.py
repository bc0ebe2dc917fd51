"""The log reader: bad files, files without footer, repair, and a recorder killed with SIGKILL."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from lab.bench.recording import synthetic_frames
from lab.processes import stop_process
from companion.errors import LogFileError
from companion.recording.reader import open_log, repair, vehicle_mission, vehicle_params
from companion.recording.recorder import Recorder

REPO = Path(__file__).resolve().parents[1]


def _write_log(tmp_path, n=3000, chunk_size=8 * 1024):
    frames = synthetic_frames(n, seed=5)
    t = [1_700_000_000_000_000_000]

    def clock():
        return t[0]

    with Recorder(tmp_path, clock=clock, background_flush=False, chunk_size=chunk_size) as rec:
        for msg, raw in frames:
            t[0] += 1_000_000
            rec.record_frame("master", "in", raw, msg)
    return rec.path, frames


def test_complete_file_reads_in_log_time_order(tmp_path):
    path, frames = _write_log(tmp_path, n=500)
    log = open_log(path)
    assert log.complete
    raw = [f for _, _, _, f in log.raw_frames()]
    assert raw == [r for _, r in frames]
    times = [m.log_time_ns for m in log.iter_messages()]
    assert times == sorted(times) and len(times) == log.message_count
    assert log.channels()["mavlink_raw/master/in"].count == 500


@pytest.mark.parametrize("content, reason", [
    (None, "no such file"),
    (b"", "empty file"),
    (b"\x89MCA", "truncated"),
    (b"# not a log\n" * 10, "not an MCAP file"),
])
def test_bad_files_raise_log_file_error(tmp_path, content, reason):
    path = tmp_path / "bad.mcap"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(LogFileError, match=reason):
        open_log(path)


def test_directory_is_not_a_log(tmp_path):
    with pytest.raises(LogFileError, match="directory"):
        open_log(tmp_path)


def test_file_without_footer_recovers_a_prefix_of_the_frames(tmp_path):
    path, frames = _write_log(tmp_path)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    log = open_log(cut)
    assert not log.complete
    raw = [f for _, _, _, f in log.raw_frames()]
    assert 0.4 * len(frames) < len(raw) < len(frames)
    assert raw == [r for _, r in frames[: len(raw)]]


def test_corrupted_chunk_stops_reading_there(tmp_path):
    path, frames = _write_log(tmp_path)
    data = bytearray(path.read_bytes())
    mid = len(data) // 2
    data[mid:mid + 64] = bytes(64)  # scribble over the middle of the data section
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data[: len(data) * 3 // 4]))  # and drop the footer
    log = open_log(bad)
    raw = [f for _, _, _, f in log.raw_frames()]
    assert log.damage and 0 < len(raw) < len(frames) * 0.6
    assert raw == [r for _, r in frames[: len(raw)]]


def test_repair_writes_a_valid_indexed_file(tmp_path):
    path, frames = _write_log(tmp_path)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    result = repair(cut)
    assert result.out == tmp_path / "cut-repaired.mcap" and not result.was_complete
    fixed = open_log(result.out)
    assert fixed.complete and fixed.message_count == result.messages == open_log(cut).message_count
    raw = [f for _, _, _, f in fixed.raw_frames()]
    assert raw == [r for _, r in frames[: len(raw)]]
    with pytest.raises(LogFileError, match="differ"):
        repair(cut, cut)


def test_params_and_mission_derived_from_frames(tmp_path):
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    frames = [
        ("master", "in", mavlink.MAVLink_param_value_message(b"WPNAV_SPEED", 100.0, 9, 2, 0).pack(enc)),
        ("master", "in", mavlink.MAVLink_param_value_message(b"SYSID_MYGCS", 255.0, 4, 2, 1).pack(enc)),
        ("gcs", "in", mavlink.MAVLink_mission_count_message(1, 1, 2, 0).pack(gcs)),
    ] + [("gcs", "in", mavlink.MAVLink_mission_item_int_message(1, 1, seq, 3, 16, 0, 1, 0, 0.5, 0, float("nan"),
                                                                 338103130 + seq, -1183938670, -2.0, 0).pack(gcs))
         for seq in range(2)]
    with Recorder(tmp_path, background_flush=False) as rec:
        for link, direction, raw in frames:
            rec.record_frame(link, direction, raw)
    log = open_log(rec.path)
    assert vehicle_params(log) == {"WPNAV_SPEED": (100.0, 9), "SYSID_MYGCS": (255.0, 4)}
    mission = vehicle_mission(log)
    assert [it["x"] for it in mission] == [338103130, 338103131]
    assert mission[0]["param4"] != mission[0]["param4"]  # NaN yaw kept as NaN


def test_explicit_params_and_mission_win(tmp_path):
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    with Recorder(tmp_path, background_flush=False) as rec:
        rec.record_frame("master", "in", mavlink.MAVLink_param_value_message(b"A", 1.0, 9, 1, 0).pack(enc))
        rec.record_params({"A": 2.0, "B": 3.0})
        rec.record_mission([{"seq": 0, "frame": 0, "command": 16, "current": 1, "autocontinue": 1, "param1": 0,
                             "param2": 0, "param3": 0, "param4": 0, "x": 5, "y": 6, "z": 0.0, "mission_type": 0}])
    log = open_log(rec.path)
    assert vehicle_params(log) == {"A": (2.0, 9), "B": (3.0, 9)}
    assert [it["x"] for it in vehicle_mission(log)] == [5]


_RECORDING_CHILD = textwrap.dedent("""
    import sys, time
    from lab.bench.recording import synthetic_messages
    from companion.recording.recorder import Recorder
    from pymavlink.dialects.v20 import ardupilotmega as mavlink
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    active_s = float(sys.argv[2])
    rec = Recorder(sys.argv[1], name="killed")
    print(rec.path, flush=True)
    t0 = time.monotonic()
    i = 0
    while True:
        if time.monotonic() - t0 < active_s:
            # SYSTEM_TIME.time_boot_ms carries the frame counter, time_unix_usec the send time
            m = mavlink.MAVLink_system_time_message(time.time_ns() // 1000, i)
            rec.record_frame("master", "in", m.pack(enc))
            i += 1
        time.sleep(0.002)
""")


def _record_then_kill(tmp_path, active_s: float, kill_after_s: float):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen([sys.executable, "-c", _RECORDING_CHILD, str(tmp_path), str(active_s)],
                            stdout=subprocess.PIPE, text=True, env=env, cwd=REPO)
    try:
        path = proc.stdout.readline().strip()
        time.sleep(kill_after_s)
        kill_ns = time.time_ns()
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        stop_process(proc, sig=signal.SIGKILL)
        proc.stdout.close()
    log = open_log(path)
    counters = [d["time_boot_ms"] for _, _, d in log.mavlink_messages(["SYSTEM_TIME"])]
    sent_us = [d["time_unix_usec"] for _, _, d in log.mavlink_messages(["SYSTEM_TIME"])]
    return log, counters, sent_us, kill_ns


def test_sigkilled_recorder_leaves_everything_older_than_one_second(tmp_path):
    log, counters, sent_us, kill_ns = _record_then_kill(tmp_path, active_s=60.0, kill_after_s=2.5)
    assert not log.complete
    assert counters and counters == list(range(len(counters)))  # a gap-free prefix
    assert sent_us[-1] * 1000 >= kill_ns - 1_000_000_000


def test_sigkilled_idle_recorder_has_flushed_its_last_frames(tmp_path):
    log, counters, _, _ = _record_then_kill(tmp_path, active_s=1.0, kill_after_s=2.5)
    # nothing was recorded in the last ~1.5 s before the kill: the background flush wrote it all
    assert counters == list(range(len(counters))) and len(counters) > 50
    frames_sent_in_1s = counters[-1] + 1
    assert log.duration_s == pytest.approx(1.0, abs=0.3) and frames_sent_in_1s == len(counters)


# -- crafted files: bounded reading -----------------------------------------------------------------
def _zstd_bomb(path, *, megabytes: int = 100, lie: bool = False, truncate: bool = False) -> None:
    """A valid MCAP whose one zstd chunk unpacks to ``megabytes`` MB of zeros (~100 kB on disk);
    ``lie``: the chunk record and index claim 1000 bytes; ``truncate``: no footer (streamed path)."""
    import io
    import struct

    from mcap.writer import CompressionType, Writer

    buf = io.BytesIO()
    w = Writer(buf, compression=CompressionType.ZSTD, chunk_size=1 << 31)
    w.start("", "bomb")
    cid = w.register_channel("/companion/link_counters", "json", w.register_schema("x", "jsonschema", b"{}"))
    for i in range(megabytes):
        w.add_message(cid, log_time=i, publish_time=i, data=b"\0" * (1 << 20))
    w.finish()
    data = buf.getvalue()
    if lie:
        from mcap.reader import SeekingReader

        start = SeekingReader(io.BytesIO(data)).get_summary().chunk_indexes[0].chunk_start_offset
        size = struct.unpack_from("<Q", data, start + 1 + 8 + 8 + 8)[0]  # the chunk's uncompressed size
        data = data.replace(struct.pack("<Q", size), struct.pack("<Q", 1000))  # in the chunk and its index
    if truncate:
        data = data[: len(data) - 300]
    path.write_bytes(data)


@pytest.mark.parametrize("lie, truncate", [(False, False), (False, True), (True, False), (True, True)])
def test_a_zstd_bomb_is_refused_without_unpacking_it(tmp_path, lie, truncate):
    from companion.errors import LogFileError
    from companion.recording.reader import LogReader

    path = tmp_path / "bomb.mcap"
    _zstd_bomb(path, lie=lie, truncate=truncate)
    assert path.stat().st_size < 200_000
    with pytest.raises(LogFileError, match="crafted"):
        log = LogReader(path)
        list(log.iter_messages())


def test_log_info_on_a_crafted_file_is_one_line_with_bounded_memory(tmp_path):
    import subprocess
    import sys

    path = tmp_path / "bomb.mcap"
    # 1 GB of zeros in ~60 kB, made in a child: a child forked from a test holding 1 GB would count it
    subprocess.run([sys.executable, "-c", "import sys; from pathlib import Path; sys.path.insert(0, 'tests'); "
                    "from test_recording_reader import _zstd_bomb; "
                    f"_zstd_bomb(Path({str(path)!r}), megabytes=1024, lie=True, truncate=True)"],
                   check=True, timeout=120, cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    # Peak memory of `companion log info` alone: Linux carries the memory high-water mark of the
    # process that execs into the new program (a vfork child shares this worker's hundreds of MB), so
    # a small interpreter forks the command and reports its ru_maxrss.
    measure = ("import os, sys\npid = os.fork()\nif pid == 0:\n    os.execv(sys.executable, [sys.executable, '-m', "
               f"'companion', 'log', 'info', {str(path)!r}])\n"
               "_, status, usage = os.wait4(pid, 0)\nprint(usage.ru_maxrss)\nsys.exit(os.waitstatus_to_exitcode(status))")
    child = subprocess.run([sys.executable, "-c", measure], capture_output=True, text=True, timeout=120)
    err = child.stderr
    peak_kib = int(child.stdout.split()[-1])
    assert child.returncode == 2 and len(err.strip().splitlines()) == 1 and "crafted" in err, err
    assert peak_kib < 400 * 1024  # KiB: far below the 1 GB inside
