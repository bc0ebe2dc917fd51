"""Issue 10, link cuts between real programs on loopback: the emulator process, the companion in
process, fault proxies blacking a link out for 5 s of vehicle time mid-mission, a witness on the
emulator's own stream (lab.testing.link_cut). Emulator and companion clock run at 5x.
GUIDED resuming after a cut: tests/test_companion_e2e.py (a stopped emulator) and tests/test_link_loss.py."""

from __future__ import annotations

from lab.testing.link_cut import run_cut


def _joined(texts: list[str]) -> str:
    return "".join(texts)  # long STATUSTEXTs arrive in 50-byte chunks


def test_an_autopilot_link_cut_in_auto_is_noticed_told_and_the_mission_carries_on():
    r = run_cut("autopilot", "auto", cut_s=5.0, speedup=5.0)
    assert r.noticed_after_s is not None, r.lines  # the heartbeat watchdog (3 s) saw it
    assert r.said("autopilot heartbeat lost (> 3 s): the autopilot flies the mission on by itself")
    told = _joined(r.gcs_texts)
    assert "autopilot heartbeat lost" in told and "autopilot heartbeat back after" in told
    assert "the autopilot kept flying, now at item" in told  # MISSION_CURRENT re-read and reported
    assert not any("Failsafe" in e or "disarmed" in e for e in r.autopilot_during_cut), r.autopilot_during_cut
    assert r.completed and r.code == 0, r.lines[-6:]
    assert r.summary["collisions"] == 0


def test_on_link_loss_hold_holds_position_when_the_link_is_back():
    r = run_cut("autopilot", "guided", cut_s=5.0, speedup=5.0, on_link_loss="hold", fly_before_s=4.0)
    assert r.noticed_after_s is not None and r.sent_while_lost == 0
    assert "setpoints stopped" in _joined(r.gcs_texts)
    assert not r.completed and r.code == 1
    assert "holding position (--on-link-loss hold)" in r.report.reason
    assert r.said("mission stopped: the autopilot link was lost during the mission")
    # --once ends only once the hold is in place: POSHOLD ACKed and shown by the autopilot's HEARTBEAT.
    assert r.said("holding position (POSHOLD)"), r.lines[-6:]
    assert r.summary["mode"] == "POSHOLD" and r.summary["armed"], r.summary


def test_a_gcs_link_cut_trips_the_emulators_gcs_failsafe_although_the_companion_keeps_talking(tmp_path):
    from companion.recording.reader import open_log

    r = run_cut("gcs", "auto", cut_s=8.0, speedup=5.0, fly_before_s=4.0, log_dir=str(tmp_path))
    # The companion's own HEARTBEATs (system 1, component 191) went on reaching the autopilot ...
    assert r.frames_to_autopilot_during_cut >= 4, r.frames_to_autopilot_during_cut
    # ... and did not count as the GCS: FS_GCS_ENABLE 2 (the default) disarms after FS_GCS_TIMEOUT.
    assert "autopilot said 'GCS Failsafe'" in r.autopilot_during_cut, r.autopilot_during_cut
    assert not r.completed
    assert r.report.reason == "the vehicle disarmed during the mission: autopilot said 'GCS Failsafe'"
    # The companion logged on through the cut: the autopilot's frames and the link counters.
    log = open_log(r.log_path)
    t0, t1 = r.cut_utc_ns
    during = [m for m in log.iter_messages(start_ns=t0, end_ns=t1)]
    topics = {m.topic for m in during}
    assert {"mavlink_raw/master/in", "mavlink_raw/master/out", "mavlink/1/191/HEARTBEAT",
            "/companion/link_counters"} <= topics, topics
    assert any(m.topic == "/log" and "GCS Failsafe" in m.data.decode() for m in log.iter_messages(["/log"]))
