"""Raw frames in a log: JSON with the frame base64 (Foxglove reads it), and logs of the old format
(message encoding ``mavlink``) still read by every tool with the same bytes.

``tests/data/raw-frames-mavlink-encoding.mcap`` was written by the recorder before this format
(commit 84b315b): 327 frames on master/in, gcs/in and gcs/out (forwarded copies), one undecodable
frame, a parameter set and a 3-item mission.
"""

from __future__ import annotations

import base64
import json
from pathlib import Path

import pytest
from mcap.reader import make_reader
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from test_recording_replay import SimClock, StampingLink

from companion.cli import main
from companion.errors import LogFileError
from companion.recording import rawframe
from companion.recording.export import export_tlog
from companion.recording.reader import open_log, vehicle_mission, vehicle_params
from companion.recording.recorder import Recorder
from companion.recording.replay import ReplayOptions, plan_replay, run_replay
from companion.recording.schemas import check_foxglove_compatible

OLD_LOG = Path(__file__).parent / "data" / "raw-frames-mavlink-encoding.mcap"
OLD_FRAMES = 327

# Message encodings Foxglove decodes (MCAP registry's well-known message encodings); a channel with
# any other encoding raises "Unsupported encoding" when the file is opened.
FOXGLOVE_MESSAGE_ENCODINGS = {"json", "protobuf", "ros1", "cdr", "flatbuffer", "cbor"}


def _rerecord(log, path: Path) -> Path:
    """The same frames (times, links, directions, bytes) and the same stored params and mission,
    written by today's recorder."""
    with Recorder(path=path, clock=lambda: log.start_ns, background_flush=False) as rec:
        for m in log.iter_messages(["/vehicle/params"]):
            rec.record_params(m.json()["params"], types=m.json()["types"], t_ns=m.log_time_ns)
        for m in log.iter_messages(["/vehicle/mission"]):
            rec.record_mission(m.json()["items"], t_ns=m.log_time_ns)
        for t, link, direction, raw in log.raw_frames():
            rec.record_frame(link, direction, raw, t_ns=t)
    return path


def _replayed(path: Path) -> list[bytes]:
    clock = SimClock()
    link = StampingLink(clock)
    run_replay(plan_replay(open_log(path), ReplayOptions(speed=50.0)), link, clock=clock, sleep=clock.sleep)
    return [raw for _, raw in link.sent]


def test_the_fixture_is_in_the_old_format():
    log = open_log(OLD_LOG)
    raw = {t: c for t, c in log.channels().items() if t.startswith("mavlink_raw/")}
    assert {c.encoding for c in raw.values()} == {rawframe.LEGACY_ENCODING}
    assert sum(c.count for c in raw.values()) == OLD_FRAMES


def test_every_channel_of_a_new_log_has_an_encoding_foxglove_decodes(tmp_path):
    path = _rerecord(open_log(OLD_LOG), tmp_path / "new.mcap")
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    for channel in summary.channels.values():
        assert channel.message_encoding in FOXGLOVE_MESSAGE_ENCODINGS, channel.topic
        assert summary.schemas[channel.schema_id].encoding == "jsonschema", channel.topic
    raw_schema = next(s for s in summary.schemas.values() if s.name == rawframe.SCHEMA_NAME)
    doc = json.loads(raw_schema.data)
    assert doc["properties"]["frame"]["contentEncoding"] == "base64"
    assert check_foxglove_compatible(doc) == []


def test_a_raw_message_holds_the_frame_and_its_header_fields(tmp_path):
    enc = mavlink.MAVLink(None, srcSystem=7, srcComponent=9)
    hb = bytes(mavlink.MAVLink_heartbeat_message(12, 3, 209, 19, 4, 3).pack(enc))
    enc1 = mavlink.MAVLink(None, srcSystem=3, srcComponent=4)
    enc1.WIRE_PROTOCOL_VERSION = "1.0"
    att_v1 = bytes(mavlink.MAVLink_attitude_message(1, 0, 0, 0, 0, 0, 0).pack(enc1))
    with Recorder(tmp_path, background_flush=False) as rec:
        rec.record_frame("master", "in", hb)
        rec.record_frame("gcs", "out", att_v1)
        rec.record_frame("gcs", "out", b"\x01\x02")
    with open(rec.path, "rb") as f:
        got = [json.loads(m.data) for _, c, m in make_reader(f).iter_messages(log_time_order=True)
               if c.topic.startswith("mavlink_raw/")]
    assert got[0] == {"frame": base64.b64encode(hb).decode(), "sysid": 7, "compid": 9, "msgid": 0, "seq": 0,
                      "name": "HEARTBEAT", "link": "master", "direction": "in"}
    assert got[1] == {"frame": base64.b64encode(att_v1).decode(), "sysid": 3, "compid": 4, "msgid": 30,
                      "seq": 0, "name": "ATTITUDE", "link": "gcs", "direction": "out"}
    assert got[2] == {"frame": "AQI=", "link": "gcs", "direction": "out"}  # no header: bytes only


def test_old_and_new_logs_give_the_same_frames_to_every_reader(tmp_path):
    old = open_log(OLD_LOG)
    new = open_log(_rerecord(old, tmp_path / "new.mcap"))
    old_frames = list(old.raw_frames())
    assert len(old_frames) == OLD_FRAMES
    assert list(new.raw_frames()) == old_frames
    export_tlog(old, tmp_path / "old.tlog")
    export_tlog(new, tmp_path / "new.tlog")
    assert (tmp_path / "old.tlog").read_bytes() == (tmp_path / "new.tlog").read_bytes()
    assert vehicle_params(new) == vehicle_params(old) and len(vehicle_params(old)) == 2
    assert vehicle_mission(new) == vehicle_mission(old) and len(vehicle_mission(old)) == 3


def test_replay_sends_byte_identical_frames_from_old_and_new_logs(tmp_path):
    old = open_log(OLD_LOG)
    received = [raw for _, _, _, raw in old.raw_frames(link="master", direction="in")]
    assert len(received) == 241 and received[-1] == b"\xfd\x09garbage"
    from_old = _replayed(OLD_LOG)
    assert from_old == received[:-1]  # the master link's frames; not the one that is no frame
    assert _replayed(_rerecord(old, tmp_path / "new.mcap")) == from_old


@pytest.mark.parametrize("fmt", ["old", "new"])
def test_log_commands_read_both_formats(tmp_path, capsys, fmt):
    path = OLD_LOG if fmt == "old" else _rerecord(open_log(OLD_LOG), tmp_path / "new.mcap")
    assert main(["log", "info", str(path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert {c["topic"]: c["count"] for c in info["channels"]}["mavlink_raw/master/in"] == 241
    assert main(["log", "export", str(path), "--tlog", str(tmp_path / "x.tlog")]) == 0
    assert f"x.tlog: {OLD_FRAMES - 80} frames" in capsys.readouterr().out  # forwarded copies left out


def test_a_raw_message_without_a_frame_is_a_clear_error(tmp_path):
    with pytest.raises(LogFileError, match="no base64 'frame'"):
        rawframe.frame_bytes(b'{"frame":"not base64!"}', rawframe.ENCODING, where="x.mcap: mavlink_raw/a/in")
    with pytest.raises(LogFileError, match="unknown raw frame encoding 'cbor'"):
        rawframe.frame_bytes(b"\xa0", "cbor")
