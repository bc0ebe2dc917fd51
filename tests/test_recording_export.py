"""tlog and CSV export: read back with pymavlink's own log reader."""

from __future__ import annotations

import csv

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from lab.bench.recording import synthetic_frames
from companion.recording.export import export_csv, export_tlog
from companion.recording.reader import open_log
from companion.recording.recorder import Recorder

T0 = 1_700_000_000_000_000_000


def _log(tmp_path, frames, forwarded=False):
    t = [T0]
    with Recorder(tmp_path, clock=lambda: t[0], background_flush=False) as rec:
        for msg, raw in frames:
            t[0] += 2_000_000
            rec.record_frame("master", "in", raw, msg)
            if forwarded:
                rec.record_frame("gcs", "out", raw, msg)
    return open_log(rec.path)


def test_tlog_reads_back_with_pymavlink_with_the_same_messages(tmp_path):
    frames = synthetic_frames(300, seed=7)
    log = _log(tmp_path, frames)
    out = tmp_path / "out.tlog"
    assert export_tlog(log, out) == len(frames)
    conn = mavutil.mavlink_connection(str(out))
    got = []
    while (m := conn.recv_match()) is not None:
        got.append(m)
    assert len(got) == len(frames)
    for i, (m, (orig, raw)) in enumerate(zip(got, frames)):
        assert bytes(m.get_msgbuf()) == raw  # exact bytes, MAVLink 2 extensions included
        assert m.get_type() == orig.get_type()
        assert abs(m._timestamp - (T0 + (i + 1) * 2_000_000) / 1e9) < 1e-5


def test_tlog_leaves_out_forwarded_copies(tmp_path):
    frames = synthetic_frames(50)
    log = _log(tmp_path, frames, forwarded=True)
    assert export_tlog(log, tmp_path / "a.tlog") == len(frames)


def test_tlog_keeps_extension_fields(tmp_path):
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    # SYS_STATUS with MAVLink 2 extension fields set (onboard_control_sensors_*_extended)
    m = mavlink.MAVLink_sys_status_message(1, 1, 1, 500, 16000, 100, 90, 0, 0, 0, 0, 0, 0, 7, 8, 9)
    raw = bytes(m.pack(enc))
    with Recorder(tmp_path, background_flush=False) as rec:
        rec.record_frame("master", "in", raw)
    export_tlog(open_log(rec.path), tmp_path / "x.tlog")
    got = mavutil.mavlink_connection(str(tmp_path / "x.tlog")).recv_match(type="SYS_STATUS")
    assert got.onboard_control_sensors_present_extended == 7 and got.onboard_control_sensors_health_extended == 9


def test_csv_one_file_per_message_type(tmp_path):
    frames = synthetic_frames(120, seed=2)
    log = _log(tmp_path, frames)
    counts = export_csv(log, tmp_path / "csv")
    expected: dict[str, int] = {}
    for msg, _ in frames:
        expected[msg.get_type()] = expected.get(msg.get_type(), 0) + 1
    assert counts == expected
    with open(tmp_path / "csv" / "ATTITUDE.csv") as f:
        rows = list(csv.DictReader(f))
    first = next(m for m, _ in frames if m.get_type() == "ATTITUDE")
    assert len(rows) == expected["ATTITUDE"]
    assert float(rows[0]["roll"]) == first.roll and rows[0]["link"] == "master" and rows[0]["sysid"] == "1"
