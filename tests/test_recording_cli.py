"""``companion log ...`` and ``companion replay``: outputs on a real log, exit 2 on bad files."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from lab.bench.recording import synthetic_frames
from companion.cli import main
from companion.recording.reader import open_log
from companion.recording.recorder import Recorder

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def log_path(tmp_path):
    t = [1_700_000_000_000_000_000]
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    with Recorder(tmp_path / "logs", clock=lambda: t[0], background_flush=False) as rec:
        for i, (msg, raw) in enumerate(synthetic_frames(600)):
            t[0] += 10_000_000
            rec.record_frame("master", "in", raw, msg)
            if i == 300:
                hb = mavlink.MAVLink_heartbeat_message(12, 3, 209, 3, 4, 3)  # armed, AUTO
                rec.record_frame("master", "in", hb.pack(enc))
                st = mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_WARNING, b"Battery low", 0, 0)
                rec.record_frame("master", "in", st.pack(enc))
        rec.record_mission([{"seq": s, "frame": 6, "command": 16, "current": 0, "autocontinue": 1, "param1": 0,
                             "param2": 0, "param3": 0, "param4": 0, "x": 338103130, "y": -1183938670, "z": -2.0,
                             "mission_type": 0} for s in range(3)])
    return rec.path


def _bad_files(tmp_path, good: Path) -> dict[str, Path]:
    files = {"missing": tmp_path / "nope.mcap", "empty": tmp_path / "empty.mcap",
             "truncated": tmp_path / "trunc.mcap", "not-mcap": tmp_path / "text.mcap"}
    files["empty"].write_bytes(b"")
    files["truncated"].write_bytes(good.read_bytes()[:40])
    files["not-mcap"].write_text("hello\n" * 50)
    return files


TOOLS = [
    ["log", "info"], ["log", "info", "--json"], ["log", "plot", "--out", "{tmp}/plots"],
    ["log", "export", "--tlog", "{tmp}/x.tlog"], ["log", "export", "--csv", "{tmp}/csv"], ["log", "repair"],
    ["replay", "--to", "udpout:127.0.0.1:9"],
]


@pytest.mark.parametrize("tool", TOOLS, ids=lambda t: " ".join(t[:3]))
def test_every_tool_gives_exit_2_and_one_line_on_bad_files(tmp_path, log_path, capsys, tool):
    for kind, path in _bad_files(tmp_path, log_path).items():
        args = [a.replace("{tmp}", str(tmp_path)) for a in tool]
        code = main([*args[:2], str(path), *args[2:]] if args[0] == "log" else [args[0], str(path), *args[1:]])
        err = capsys.readouterr().err.strip()
        assert code == 2, (kind, err)
        assert len(err.splitlines()) == 1 and err.startswith("companion: error:") and str(path) in err, (kind, err)


def test_bad_file_exit_code_from_a_real_process(tmp_path):
    bad = tmp_path / "x.mcap"
    bad.write_text("not a log")
    proc = subprocess.run([sys.executable, "-m", "companion", "log", "info", str(bad)], capture_output=True,
                          text=True, timeout=60, cwd=REPO)
    assert proc.returncode == 2 and proc.stderr.strip() == f"companion: error: {bad}: not an MCAP file"


def test_info_json_reports_vehicle_modes_mission_and_errors(log_path, capsys):
    assert main(["log", "info", str(log_path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["complete"] and info["duration_s"] == pytest.approx(6.0, abs=0.05)
    assert info["vehicle"] == {"sysid": 1, "compid": 1, "type": "MAV_TYPE_SUBMARINE",
                               "autopilot": "MAV_AUTOPILOT_ARDUPILOTMEGA"}
    assert [m["mode"] for m in info["modes"]][:3] == ["MANUAL", "AUTO", "MANUAL"]
    assert info["modes"][1]["armed"] is True
    assert info["mission"]["items"] == 3 and info["mission"]["waypoints"] == 3
    assert [e["text"] for e in info["errors"]] == ["Battery low"]
    raw = next(c for c in info["channels"] if c["topic"] == "mavlink_raw/master/in")
    assert raw["count"] == 602 and raw["rate_hz"] == pytest.approx(602 / 6.0, rel=0.02)


def test_info_text_names_the_vehicle(log_path, capsys):
    assert main(["log", "info", str(log_path)]) == 0
    out = capsys.readouterr().out
    assert "MAV_TYPE_SUBMARINE" in out and "mavlink/1/1/ATTITUDE" in out and "Battery low" in out


def test_plot_writes_the_pngs_the_data_allows(log_path, tmp_path, capsys):
    assert main(["log", "plot", str(log_path), "--out", str(tmp_path / "plots")]) == 0
    names = sorted(p.name for p in (tmp_path / "plots").iterdir())
    # telemetry only (no planner, no controller channels): no control_error.png
    assert names == ["attitude.png", "battery.png", "depth.png", "thrust.png", "track.png"]
    assert all((tmp_path / "plots" / n).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for n in names)


def test_export_and_repair_commands(log_path, tmp_path, capsys):
    assert main(["log", "export", str(log_path), "--tlog", str(tmp_path / "a.tlog"), "--csv", str(tmp_path / "c")]) == 0
    assert (tmp_path / "a.tlog").stat().st_size > 0 and (tmp_path / "c" / "HEARTBEAT.csv").exists()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(log_path.read_bytes()[:-5000])
    assert main(["log", "repair", str(cut), "--out", str(tmp_path / "fixed.mcap")]) == 0
    assert open_log(tmp_path / "fixed.mcap").complete
    assert main(["log", "export", str(log_path)]) == 2  # neither --tlog nor --csv


def test_log_info_gives_vehicle_time_rates_when_the_vehicle_ran_faster(tmp_path, capsys):
    """An emulator at 4x: 10 Hz of vehicle time arrives at 40 Hz of wall clock; both are shown."""
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    t0 = 1_700_000_000_000_000_000
    with Recorder(tmp_path, clock=lambda: t0, background_flush=False) as rec:
        for i in range(201):  # 5 s of wall clock, 20 s of vehicle time
            t = t0 + i * 25_000_000
            if i % 40 == 0:
                rec.record_frame("master", "in", mavlink.MAVLink_heartbeat_message(12, 3, 81, 19, 3, 3).pack(enc), t_ns=t)
            rec.record_frame("master", "in", mavlink.MAVLink_attitude_message(1000 + 100 * i, 0, 0, 0, 0, 0, 0).pack(enc),
                             t_ns=t)
    assert main(["log", "info", str(rec.path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["speedup"] == pytest.approx(4.0) and info["vehicle_time_s"] == pytest.approx(20.0)
    att = next(c for c in info["channels"] if c["topic"] == "mavlink/1/1/ATTITUDE")
    assert att["rate_hz"] == pytest.approx(40.2) and att["vehicle_rate_hz"] == pytest.approx(10.05)
    assert main(["log", "info", str(rec.path)]) == 0
    text = capsys.readouterr().out
    assert "(4.00x wall clock)" in text and "rate per wall-clock second of the log, rate per vehicle second" in text


def test_a_log_cut_short_is_read_up_to_the_cut_info_says_where_with_exit_2_and_plot_warns(tmp_path, log_path,
                                                                                          capsys):
    data = log_path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    assert open_log(cut).cut_at is not None  # the cut falls inside a record, not between two
    assert main(["log", "info", str(cut)]) == 2
    out, err = capsys.readouterr()
    assert "messages:" in out and "cut short at byte" in out  # what came before the cut is shown
    assert len(err.splitlines()) == 1 and err.startswith(f"companion: error: {cut} is cut short at byte ")
    assert "companion log repair" in err
    assert main(["log", "plot", str(cut), "--out", str(tmp_path / "plots")]) == 0
    err = capsys.readouterr().err
    assert f"companion: warning: {cut} is cut short at byte" in err and "the plots end there" in err


def test_control_error_keeps_metres_and_angles_on_panels_of_their_own(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from companion.recording.plots import collect_series, control_error_figure

    t = [1_700_000_000_000_000_000]
    with Recorder(tmp_path, clock=lambda: t[0], background_flush=False) as rec:
        for i in range(50):
            t[0] += 20_000_000
            rec.record_control("depth", 2.0, 2.0 - 0.01 * i, [0.0, 0.0, 0.0], 0.1)  # metres
            rec.record_control("yaw", 0.5, 0.5 - 0.002 * i, [0.0, 0.0, 0.0], 0.0)  # radians
    fig = control_error_figure(plt, collect_series(open_log(rec.path)))
    panels = {ax.get_ylabel(): ax for ax in fig.axes}
    assert set(panels) == {"error (m)", "error (deg)"} and fig.axes[-1].get_xlabel() == "time (s)"
    depth = panels["error (m)"].get_lines()[0].get_ydata()
    yaw = panels["error (deg)"].get_lines()[0].get_ydata()
    assert depth[-1] == pytest.approx(0.49) and yaw[-1] == pytest.approx(0.098 * 180 / 3.141592653589793)
    plt.close(fig)
