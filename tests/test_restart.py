"""Issue 10, crash and restart: ``companion run`` SIGKILLed mid-mission (with its log writer, as a
power cut or the OOM killer would) leaves a log that reads back, with the link counters recorded
while it ran; the same command started again attaches to the vehicle, which flew on in AUTO, and
follows the mission to the end without uploading it again. Real processes on loopback
(lab.testing.restart). A SIGKILL of the companion alone leaves a complete log: see
tests/test_recording_process.py."""

from __future__ import annotations

from lab.testing.restart import kill_and_restart


def test_a_sigkilled_companions_log_reads_back_and_a_restart_attaches_without_reuploading(tmp_path):
    r = kill_and_restart(tmp_path, speedup=2.0)
    # The unfinished log reads back: no footer, but the frames and the periodic link counters are in.
    assert r.info_code == 0, r.info
    assert r.info["complete"] is False and r.info["messages"] > 100
    assert r.info["mission"]["waypoints"] >= 2
    assert r.info["links"]["links"]["master"]["frames_in"] > 0  # recorded while it ran: no shutdown record
    # The same command again: the vehicle was armed in AUTO flying our mission.
    assert r.restart_code == 0, r.restart_stderr[-2000:]
    assert "armed in AUTO, its mission of 7 items is the planned one, at item " in r.attach_line, r.restart_stderr
    assert "(complete)" not in r.attach_line  # attached mid-mission: the vehicle had items left to fly
    assert "mission complete: goal reached (auto)" in r.restart_stderr
    assert "uploaded and verified" not in r.restart_stderr
    assert "mavlink/1/191/MISSION_REQUEST_LIST" in r.restart_sent  # downloaded ...
    assert not r.uploaded_again  # ... never uploaded
    assert r.summary["collisions"] == 0
