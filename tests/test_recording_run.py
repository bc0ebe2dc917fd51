"""A real companion run against the real emulator: its log holds every frame it routed."""

from __future__ import annotations

import json
import threading

import pytest
from mcap.reader import make_reader
from mission_helpers import scene2_leg
from schema_check import validator
from sitl_harness import SitlProcess, free_udp_port

from companion.recording.process import ProcessRecorder
from companion.recording.reader import open_log, vehicle_mission
from companion.recording.replay import frame_ids
from companion.runtime import Companion, CompanionConfig



@pytest.fixture(scope="module")
def real_run(tmp_path_factory):
    """A real companion run (the ``companion run`` recorder) against the real emulator, which
    writes its ground-truth log beside: (companion, recorder, truth log path)."""
    tmp_path = tmp_path_factory.mktemp("run")
    # scene-2 through its door (14 m of waypoint line; the full scene is 25 m, simple-20 71 m): fewer frames
    # to record, the same kinds of them
    mission = scene2_leg(tmp_path, (12, 14), (12, 33), "door")
    emulator = SitlProcess("--mission", mission, "--seed", "1", "--log-dir", str(tmp_path / "truth"), speedup=20.0)
    try:
        config = CompanionConfig(master=f"udpout:127.0.0.1:{emulator.port}",
                                 gcs=(f"udpout:127.0.0.1:{free_udp_port()}",), mission=mission, execute="auto",
                                 once=True, connect_timeout_s=20.0, mission_timeout_s=60.0)
        companion = Companion(config, log=lambda line: None)
        recorder = ProcessRecorder(tmp_path, name="e2e")  # what `companion run` uses
        companion.attach_recorder(recorder)
        result: list[int] = []
        worker = threading.Thread(target=lambda: result.append(companion.run()), daemon=True)
        worker.start()
        worker.join(90)
        if worker.is_alive():
            companion.stop()
            worker.join(10)
        recorder.close()
    finally:
        emulator.stop()
    assert result == [0], "the mission did not complete"
    truth = sorted((tmp_path / "truth").glob("*.mcap"))
    assert len(truth) == 1, truth
    return companion, recorder, truth[0]


def test_a_real_runs_log_has_every_frame_the_links_carried(real_run):
    companion, recorder, _ = real_run
    log = open_log(recorder.path)
    assert log.complete
    channels = log.channels()
    for link in companion.router.links:
        logged_in = channels.get(f"mavlink_raw/{link.name}/in")
        logged_out = channels.get(f"mavlink_raw/{link.name}/out")
        assert (logged_in.count if logged_in else 0) == link.frames_in, link.name
        assert (logged_out.count if logged_out else 0) == link.frames_out, link.name
    assert recorder.frames_recorded == sum(lk.frames_in + lk.frames_out for lk in companion.router.links)
    # every received frame is also on its decoded channel, in the same order
    raw_ids = [frame_ids(raw) for _, _, _, raw in log.raw_frames(link="master", direction="in")]
    json_ids = [(d["_meta"]["sysid"], d["_meta"]["compid"], d["_meta"]["msgid"])
                for _, _, d in log.mavlink_messages() if d["_meta"]["link"] == "master"
                and d["_meta"]["direction"] == "in"]
    assert json_ids == raw_ids and len(raw_ids) > 100
    assert len(vehicle_mission(log)) >= 3  # the uploaded, read-back mission is stored
    # the link counters at shutdown are in the log, and `companion log info` shows them
    from companion.recording.summary import format_summary, summarize

    info = summarize(log)
    master = info["links"]["links"]["master"]
    assert master["frames_in"] == companion.router.master.frames_in and master["bad_crc"] == 0
    assert "link master: " in format_summary(info)


def test_every_channel_of_a_real_run_matches_its_schema_which_declares_every_field(real_run):
    """Both logs of a run (the companion's and the emulator's ground truth), every channel: its
    messages validate against the stored schema, made strict (a field the schema does not declare
    fails). Channels of up to 200 messages are checked whole; of longer ones (telemetry at 10-50 Hz,
    ~10000 raw frames) 200 messages evenly spread from the first to the last, so the test stays fast
    with jsonschema (~0.3 ms a message)."""
    _, recorder, truth = real_run
    for path in (recorder.path, truth):
        log = open_log(path)
        counts = {t: c.count for t, c in log.channels().items()}
        validators, checked, seen = {}, {}, {}
        with open(path, "rb") as f:
            for schema, channel, m in make_reader(f).iter_messages():
                assert channel.message_encoding == "json" and schema.encoding == "jsonschema", channel.topic
                i = seen[channel.topic] = seen.get(channel.topic, -1) + 1
                n = counts[channel.topic]
                if n > 200 and i * 199 // (n - 1) == (i - 1) * 199 // (n - 1):  # keep the first of each 1/200th
                    continue
                v = validators.get(schema.id)
                if v is None:
                    v = validators[schema.id] = validator(json.loads(schema.data))
                v.validate(json.loads(m.data))
                checked[channel.topic] = checked.get(channel.topic, 0) + 1
        assert checked == {t: min(n, 200) for t, n in counts.items()}
    assert {"/planner/result", "/planner/scene", "/vehicle/mission", "mavlink_raw/master/in",
            "mavlink/1/1/HEARTBEAT"} <= set(open_log(recorder.path).channels())
    assert {"/truth/summary", "/truth/state"} <= set(open_log(truth).channels())
