"""A real companion run against the real emulator: its log holds every frame it routed."""

from __future__ import annotations

import threading

from sitl_harness import REPO, SitlProcess, free_udp_port

from companion.recording.process import ProcessRecorder
from companion.recording.reader import open_log, vehicle_mission
from companion.recording.replay import frame_ids
from companion.runtime import Companion, CompanionConfig

MISSION = str(REPO / "missions" / "scene-2.toml")  # 25 m (simple-20: 71 m, 3x the frames to record)


def test_a_real_runs_log_has_every_frame_the_links_carried(tmp_path):
    emulator = SitlProcess("--mission", MISSION, "--seed", "1", speedup=20.0)
    try:
        config = CompanionConfig(master=f"udpout:127.0.0.1:{emulator.port}",
                                 gcs=(f"udpout:127.0.0.1:{free_udp_port()}",), mission=MISSION, execute="auto",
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
