"""The MCAP recorder: a real file read back with the mcap library, schemas, JSON rules, channels."""

from __future__ import annotations

import base64
import json
import math
import re

import numpy as np
import pytest
from mcap.reader import make_reader
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from lab.bench.recording import synthetic_frames
from companion.planning.grid import make_grid
from companion.recording.recorder import Recorder
from companion.recording.schemas import FOXGLOVE_SCHEMAS, message_schema
from schema_check import validator


class FakeClock:
    """Log time in ns, advanced by hand (1 ms per frame in these tests)."""

    def __init__(self, t_ns: int = 1_700_000_000_000_000_000) -> None:
        self.t = t_ns

    def __call__(self) -> int:
        return self.t


def _read_all(path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        msgs = [(s, c, m) for s, c, m in reader.iter_messages(log_time_order=True)]
    return summary, msgs


def _frame(data: bytes) -> bytes:
    """The frame bytes of one ``mavlink_raw/*`` message (JSON, base64 ``frame``)."""
    return base64.b64decode(json.loads(data)["frame"], validate=True)


@pytest.fixture
def recorded(tmp_path):
    frames = synthetic_frames(600, seed=3)
    clock = FakeClock()
    with Recorder(tmp_path, name="unit", clock=clock, background_flush=False) as rec:
        for msg, raw in frames:
            clock.t += 1_000_000
            rec.record_frame("master", "in", raw, msg)
    return rec, frames


def test_file_is_named_by_utc_start_time_in_log_dir(tmp_path):
    clock = FakeClock(1_700_000_000_000_000_000)  # 2023-11-14 22:13:20 UTC
    with Recorder(tmp_path / "logs", name="my run", clock=clock, background_flush=False) as a, \
            Recorder(tmp_path / "logs", name="my run", clock=clock, background_flush=False) as b:
        pass
    assert a.path.name == "20231114-221320-my_run.mcap"
    assert b.path.name == "20231114-221320-my_run-2.mcap"


def test_every_frame_is_logged_in_order_with_summary(recorded):
    rec, frames = recorded
    summary, msgs = _read_all(rec.path)
    raw = [_frame(m.data) for s, c, m in msgs if c.topic == "mavlink_raw/master/in"]
    assert raw == [r for _, r in frames]
    assert rec.frames_recorded == len(frames)
    assert summary.statistics.message_count == rec.messages_written == len(msgs)
    assert summary.chunk_indexes and all(ci.compression == "zstd" for ci in summary.chunk_indexes)
    assert all(ci.message_index_offsets for ci in summary.chunk_indexes)
    times = [m.log_time for _, _, m in msgs]
    assert times == sorted(times)


def test_json_channel_matches_raw_frame_decoding(recorded):
    rec, frames = recorded
    _, msgs = _read_all(rec.path)
    decoded = [(c.topic, json.loads(m.data)) for s, c, m in msgs if c.topic.startswith("mavlink/")]
    assert len(decoded) == len(frames)
    dec = mavlink.MAVLink(None)
    for (topic, d), (_, raw) in zip(decoded, frames):
        msg = dec.decode(bytearray(raw))
        assert topic == f"mavlink/{msg.get_srcSystem()}/{msg.get_srcComponent()}/{msg.get_type()}"
        assert d["_meta"]["link"] == "master" and d["_meta"]["direction"] == "in"
        assert d["_meta"]["seq"] == msg.get_seq()
        for name in msg.get_fieldnames():
            value = getattr(msg, name)
            got = d[name]
            if isinstance(value, float) and math.isnan(value):
                assert got is None
            elif isinstance(got, str) and not isinstance(value, str):
                assert int(got) == value
            else:
                assert got == value, (msg.get_type(), name)


def _all_channels_log(tmp_path):
    """A log with every kind of channel the recorder writes."""
    occ = np.zeros((4, 5), bool)
    occ[1, 2] = True
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    with Recorder(tmp_path, background_flush=False) as rec:
        for msg, raw in synthetic_frames(240, seed=8):
            rec.record_frame("master", "in", raw, msg)
        rec.record_frame("master", "in", mavlink.MAVLink_statustext_message(4, b"Leak", 0, 0).pack(enc))
        rec.record_frame("master", "in", mavlink.MAVLink_attitude_message(1, float("nan"), 0, 0, 0, 0, 0).pack(enc))
        rec.record_frame("master", "in", mavlink.MAVLink_system_time_message(2**63, 1).pack(enc))
        rec.record_planner(algorithm="apf-ac", grid=make_grid(occ), path_cells=[(3, 0), (2, 1)],
                           waypoints_ned=[(1.0, 1.0, 2.0)], metrics={"length": 1.4}, convergence=[math.inf, 1.4])
        rec.record_control("depth", 2.0, float("nan"), [1.0, 0.0], 0.1)
        rec.record_event("hello")
        rec.record_params({"A": 1.0, "B": float("nan")}, types={"A": 9})
        rec.record_mission([mavlink.MAVLink_mission_item_int_message(1, 1, 0, 3, 16, 1, 1, 0, 0, 0, float("nan"),
                                                                     1, 2, -2.0, 0)])
    return rec


def test_schemas_are_valid_json_schema_and_messages_conform(tmp_path):
    """Every message matches its stored schema, which declares every field the message holds."""
    rec = _all_channels_log(tmp_path)
    summary, msgs = _read_all(rec.path)
    validators = {}
    for sid, schema in summary.schemas.items():
        assert schema.encoding == "jsonschema"
        validators[sid] = validator(json.loads(schema.data))
    seen = set()
    for schema, channel, m in msgs:
        assert channel.message_encoding == "json", channel.topic
        validators[schema.id].validate(json.loads(m.data))
        seen.add(schema.name)
    assert {"foxglove.Grid", "foxglove.SceneUpdate", "foxglove.Log", "foxglove.PoseInFrame",
            "companion.Mission", "companion.ParameterSet", "companion.ControlState"} <= seen


def test_every_schema_is_readable_by_foxglove(tmp_path):
    """Foxglove's JSON Schema reader takes one string type per field and no arrays of arrays."""
    from companion.recording.schemas import check_foxglove_compatible

    rec = _all_channels_log(tmp_path)
    summary, _ = _read_all(rec.path)
    for schema in summary.schemas.values():
        assert check_foxglove_compatible(json.loads(schema.data)) == [], schema.name
    every_message = {m.msgname: m for m in mavlink.mavlink_map.values()}
    for msg_cls in every_message.values():
        assert check_foxglove_compatible(message_schema(msg_cls)) == [], msg_cls.msgname
    assert check_foxglove_compatible({"type": "object", "properties": {"x": {"type": ["number", "null"]}}})


def test_nan_becomes_null_and_big_uint64_survives_as_string(tmp_path):
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    big = 2**63 + 12345  # beyond 2**53: a JavaScript number would round it
    frames = [mavlink.MAVLink_attitude_message(5, float("nan"), 0.25, float("inf"), 0, 0, 0),
              mavlink.MAVLink_system_time_message(big, 7),
              mavlink.MAVLink_system_time_message(1_700_000_000_000_000, 8)]
    with Recorder(tmp_path, background_flush=False) as rec:
        for m in frames:
            rec.record_frame("master", "in", m.pack(enc))
    _, msgs = _read_all(rec.path)
    data = {c.topic: [] for _, c, _ in msgs}
    for _, c, m in msgs:
        data[c.topic].append(m.data)
    att = data["mavlink/1/1/ATTITUDE"][0]
    assert b"NaN" not in att and b"Infinity" not in att
    d = json.loads(att)
    assert d["roll"] is None and d["yaw"] is None and d["pitch"] == 0.25
    t1, t2 = (json.loads(x) for x in data["mavlink/1/1/SYSTEM_TIME"])
    assert t1["time_unix_usec"] == str(big) and int(t1["time_unix_usec"]) == big
    assert t2["time_unix_usec"] == 1_700_000_000_000_000  # safe integers stay numbers


def test_enum_names_added_like_the_foxglove_bridge(recorded):
    rec, _ = recorded
    _, msgs = _read_all(rec.path)
    hb = next(json.loads(m.data) for _, c, m in msgs if c.topic == "mavlink/1/1/HEARTBEAT")
    assert hb["type_enum"] == "MAV_TYPE_SUBMARINE"
    assert hb["autopilot_enum"] == "MAV_AUTOPILOT_ARDUPILOTMEGA"
    assert set(hb["base_mode_enum"].split("|")) == {"MAV_MODE_FLAG_CUSTOM_MODE_ENABLED", "MAV_MODE_FLAG_SAFETY_ARMED"}
    schema = message_schema(mavlink.MAVLink_global_position_int_message)
    assert "degE7" in schema["properties"]["lat"]["description"]


def test_forwarded_copies_are_raw_only_and_json_once(tmp_path):
    (msg, raw), = synthetic_frames(1)
    with Recorder(tmp_path, background_flush=False) as rec:
        rec.record_frame("master", "in", raw, msg)
        rec.record_frame("gcs", "out", raw, msg)  # the router forwarding it to two peers
        rec.record_frame("gcs", "out", raw, msg)
    _, msgs = _read_all(rec.path)
    topics = [c.topic for _, c, _ in msgs if "mavlink" in c.topic]
    assert topics.count("mavlink_raw/master/in") == 1 and topics.count("mavlink_raw/gcs/out") == 2
    assert topics.count("mavlink/1/1/HEARTBEAT") == 1


def test_derived_foxglove_channels(tmp_path):
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    frames = [mavlink.MAVLink_local_position_ned_message(1, 3.0, 4.0, 2.0, 0, 0, 0),
              mavlink.MAVLink_attitude_message(2, 0.0, 0.0, math.pi / 2, 0, 0, 0),
              mavlink.MAVLink_global_position_int_message(3, 338103130, -1183938670, -2500, -2500, 0, 0, 0, 0),
              mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_ERROR, b"Leak detected", 0, 0)]
    with Recorder(tmp_path, background_flush=False) as rec:
        for m in frames:
            rec.record_frame("master", "in", m.pack(enc))
    summary, msgs = _read_all(rec.path)
    by_topic = {}
    for s, c, m in msgs:
        if s is not None:
            by_topic.setdefault(c.topic, []).append((s.name, json.loads(m.data)))
    name, pose = by_topic["/vehicle/pose"][-1]
    assert name == "foxglove.PoseInFrame" and pose["frame_id"] == "ned"
    assert pose["pose"]["position"] == {"x": 3.0, "y": 4.0, "z": 2.0}
    q = pose["pose"]["orientation"]
    assert q["z"] == pytest.approx(math.sqrt(0.5)) and q["w"] == pytest.approx(math.sqrt(0.5))
    name, fix = by_topic["/vehicle/location"][0]
    assert name == "foxglove.LocationFix"
    assert fix["latitude"] == pytest.approx(33.810313) and fix["altitude"] == pytest.approx(-2.5)
    name, log = by_topic["/log"][0]
    assert name == "foxglove.Log" and log["level"] == 4 and log["message"] == "Leak detected"
    tf_children = {d["child_frame_id"] for topic in ("/tf", "/tf_static") for _, d in by_topic[topic]}
    assert tf_children == {"ned", "base_link"}


def test_companion_channels_planner_control_events_params_mission(tmp_path):
    occ = np.zeros((4, 5), bool)
    occ[1, 2] = True
    grid = make_grid(occ, cell_size_m=2.0)
    item = mavlink.MAVLink_mission_item_int_message(1, 1, 0, 3, 16, 0, 1, 0, 0.5, 0, float("nan"),
                                                    338103130, -1183938670, -2.0, 0)
    with Recorder(tmp_path, background_flush=False) as rec:
        rec.record_planner(algorithm="apf-ac", grid=grid, path_cells=[(3, 0), (2, 1), (1, 1)],
                           waypoints_ned=[(1.0, 1.0, 2.0), (5.0, 3.0, 2.0)], metrics={"length": 2.41},
                           convergence=[math.inf, 3.0, 2.41], depth_m=2.0)
        rec.record_control("depth", 2.0, 1.5, [1.5, 0.1, -0.02], 0.3)
        rec.record_event("mission started", level="warning")
        rec.record_params({"WPNAV_SPEED": 100.0, "SYSID_MYGCS": 255.0})
        rec.record_mission([item])
    _, msgs = _read_all(rec.path)
    by_topic = {c.topic: (s.name, json.loads(m.data)) for s, c, m in msgs if s is not None}
    _, planner = by_topic["/planner/result"]
    assert planner["convergence"] == [None, 3.0, 2.41]
    assert planner["path"][0] == {"row": 3, "col": 0}
    # row 3 of 4 at 2 m cells: north 1, east 1, at the 2 m depth
    assert planner["path_ned"][0] == {"north_m": 1.0, "east_m": 1.0, "down_m": 2.0}
    name, grid_msg = by_topic["/planner/grid"]
    assert name == "foxglove.Grid" and grid_msg["column_count"] == 5
    import base64

    cells = np.frombuffer(base64.b64decode(grid_msg["data"]), np.uint8).reshape(4, 5)
    assert cells[4 - 1 - 1, 2] == 100 and cells.sum() == 100  # data row 0 is the southern row
    name, scene = by_topic["/planner/scene"]
    assert name == "foxglove.SceneUpdate"
    assert {e["id"] for e in scene["entities"]} == {"obstacles", "planned_path", "waypoints"}
    assert by_topic["/control/depth"][1]["error"] == pytest.approx(0.5)
    assert by_topic["/log"][1]["level"] == 3
    assert by_topic["/vehicle/params"][1]["params"]["SYSID_MYGCS"] == 255.0
    mission = by_topic["/vehicle/mission"][1]["items"]
    assert mission[0]["x"] == 338103130 and mission[0]["param4"] is None


def test_chunks_are_flushed_every_half_second_of_log_time(tmp_path):
    frames = synthetic_frames(100)
    clock = FakeClock()
    rec = Recorder(tmp_path, clock=clock, background_flush=False, chunk_size=1 << 30)
    for msg, raw in frames:
        clock.t += 20_000_000  # 50 Hz: 2 s in all
        rec.record_frame("master", "in", raw, msg)
    size_before_close = rec.path.stat().st_size
    rec.close()
    summary, _ = _read_all(rec.path)
    # with a huge chunk size only the 0.5 s flush rule cuts chunks: ~2 s / 0.5 s of them
    assert 3 <= len(summary.chunk_indexes) <= 6
    assert size_before_close > 0.6 * summary.chunk_indexes[-1].chunk_start_offset


def test_file_name_is_sanitized_and_bad_direction_rejected(tmp_path):
    with Recorder(tmp_path, name="../evil name", background_flush=False) as rec:
        with pytest.raises(ValueError):
            rec.record_frame("master", "sideways", b"\xfe\x00")
    assert rec.path.parent == tmp_path and re.fullmatch(r"\d{8}-\d{6}-\.\._evil_name\.mcap", rec.path.name)


def _random_message(msg_cls, rng):
    """A message of ``msg_cls`` with random values for every field (arrays full, strings set)."""
    lengths = dict(zip(msg_cls.ordered_fieldnames, msg_cls.array_lengths))
    ranges = {"int8_t": (-128, 127), "uint8_t": (0, 255), "int16_t": (-2**15, 2**15 - 1), "uint16_t": (0, 2**16 - 1),
              "int32_t": (-2**31, 2**31 - 1), "uint32_t": (0, 2**32 - 1), "int64_t": (-2**63, 2**63 - 1),
              "uint64_t": (0, 2**64 - 1)}
    args = []
    for name, ftype in zip(msg_cls.fieldnames, msg_cls.fieldtypes):
        n = lengths.get(name, 0)
        if ftype == "char":
            args.append(bytes(rng.integers(65, 90, size=max(1, rng.integers(1, max(2, n or 2))), dtype=np.uint8)))
            continue
        if ftype in ("float", "double"):
            draw = lambda: float(np.float32(rng.normal() * 100))  # noqa: E731
        else:
            lo, hi = ranges[ftype]
            draw = lambda lo=lo, hi=hi: int(rng.integers(lo, hi, endpoint=True, dtype=np.uint64 if lo == 0 and hi > 2**62 else np.int64))  # noqa: E731
        args.append([draw() for _ in range(n)] if n else draw())
    return msg_cls(*args)


def test_payload_decoding_matches_pymavlink_for_every_message_type(tmp_path):
    """The recorder decodes raw frames itself (fast path); it must agree with pymavlink's decode
    for every message of the dialect, MAVLink 2 zero-truncated payloads included."""
    from companion.recording.mavjson import MessageCodec as _MessageCodec, parse_frame

    rng = np.random.default_rng(11)
    enc = mavlink.MAVLink(None, srcSystem=3, srcComponent=7)
    dec = mavlink.MAVLink(None)
    checked = 0
    for msg_cls in mavlink.mavlink_map.values():
        codec = _MessageCodec(msg_cls)
        for _ in range(2):
            raw = bytes(_random_message(msg_cls, rng).pack(enc))
            seq, sysid, compid, msgid, payload = parse_frame(raw)
            assert (sysid, compid, msgid) == (3, 7, msg_cls.id)
            expected = codec.from_message(dec.decode(bytearray(raw)))
            assert codec.from_payload(payload) == expected, msg_cls.msgname
            checked += 1
    assert checked > 300


def test_undecodable_frames_are_kept_raw_only(tmp_path):
    bad = mavlink.MAVLink_bad_data(bytearray(b"\x01\x02"), "garbage")
    unknown_id = b"\xfd\x00\x00\x00\x00\x01\x01\x99\x99\x99\x00\x00"  # msgid 0x999999 is in no dialect
    wrong_length = bytes(synthetic_frames(1)[0][1])[:-3]
    with Recorder(tmp_path, background_flush=False) as rec:
        rec.record_frame("master", "in", b"\x01\x02", bad)
        rec.record_frame("master", "in", unknown_id)
        rec.record_frame("master", "in", wrong_length)
    _, msgs = _read_all(rec.path)
    assert [c.topic for _, c, _ in msgs if c.topic not in ("/tf", "/tf_static")] == ["mavlink_raw/master/in"] * 3
    assert [_frame(m.data) for _, c, m in msgs if c.topic not in ("/tf", "/tf_static")] == [b"\x01\x02", unknown_id,
                                                                                           wrong_length]


def test_enum_fields_declare_their_names_as_foxglove_schemas_do(recorded):
    """``title`` = the enum and ``oneOf`` const/title per value (Foxglove shows the names beside the
    values); bitmasks list their bits in the description instead."""
    rec, _ = recorded
    with open(rec.path, "rb") as f:
        stored = {s.name: json.loads(s.data) for s in make_reader(f).get_summary().schemas.values()}
    hb = stored["mavlink.HEARTBEAT"]["properties"]
    assert hb["type"]["title"] == "MAV_TYPE"
    assert {"const": mavlink.MAV_TYPE_SUBMARINE, "title": "MAV_TYPE_SUBMARINE"} in hb["type"]["oneOf"]
    assert {"const": 3, "title": "MAV_AUTOPILOT_ARDUPILOTMEGA"} in hb["autopilot"]["oneOf"]
    assert {"const": 4, "title": "MAV_STATE_ACTIVE"} in hb["system_status"]["oneOf"]
    assert "oneOf" not in hb["base_mode"] and "128 MAV_MODE_FLAG_SAFETY_ARMED" in hb["base_mode"]["description"]
    assert "oneOf" not in hb["custom_mode"]  # no enum in the dialect
    item = message_schema(mavlink.MAVLink_mission_item_message)["properties"]
    assert {"const": 16, "title": "MAV_CMD_NAV_WAYPOINT"} in item["command"]["oneOf"]
    assert {"const": 3, "title": "MAV_FRAME_GLOBAL_RELATIVE_ALT"} in item["frame"]["oneOf"]
    assert {"const": 3, "title": "WARNING"} in FOXGLOVE_SCHEMAS["foxglove.Log"]["properties"]["level"]["oneOf"]


def test_a_value_outside_the_enum_is_stored_as_it_is(tmp_path):
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    with Recorder(tmp_path, background_flush=False) as rec:
        rec.record_frame("master", "in", mavlink.MAVLink_heartbeat_message(200, 3, 0, 0, 4, 3).pack(enc))
    _, msgs = _read_all(rec.path)
    hb = next(json.loads(m.data) for _, c, m in msgs if c.topic == "mavlink/1/1/HEARTBEAT")
    assert hb["type"] == 200 and "type_enum" not in hb and hb["autopilot_enum"] == "MAV_AUTOPILOT_ARDUPILOTMEGA"


@pytest.mark.parametrize("kind", ["in-process", "writer-process"])
def test_a_log_at_its_size_limit_stops_taking_frames_and_says_so(tmp_path, kind):
    """A flood must not fill the disk: past ``max_bytes`` frames are dropped, counted in the
    metadata and said once in /log; the file stays a valid MCAP."""
    from companion.recording.process import ProcessRecorder
    from companion.recording.reader import open_log
    from companion.recording.recorder import Recorder

    from pymavlink.dialects.v20 import ardupilotmega as M

    cls = Recorder if kind == "in-process" else ProcessRecorder
    rec = cls(tmp_path, name="flood", max_bytes=200_000, flush_interval_s=0.01)
    mav = M.MAVLink(None, 1, 1)
    t0 = rec.now()
    for i in range(20_000):
        msg = M.MAVLink_attitude_message(i, 0.1 * (i % 7), 0.2, 0.3, 0.01 * i, 0.02, 0.03)
        raw = bytes(msg.pack(mav))
        mav.seq = (mav.seq + 1) % 256
        rec.record_frame("master", "in", raw, t_ns=t0 + i * 1_000_000)
    rec.close()
    assert rec.path.stat().st_size < 400_000
    log = open_log(rec.path)
    assert log.complete
    limits = log.metadata()["companion_limits"]
    frames = sum(c.count for t, c in log.channels().items() if t.startswith("mavlink_raw/"))
    assert int(limits["frames_dropped"]) > 0 and frames + int(limits["frames_dropped"]) == 20_000
    notes = [m.json()["message"] for m in log.iter_messages(["/log"])]
    assert sum("size limit" in n for n in notes) == 1
