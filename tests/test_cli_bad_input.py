"""Bad input to every CLI, as a careless user types it: exit code 2, one clear line, no traceback,
no hang and nothing lost. One behaviour per test; each one is a single short command, run in
process (``main``) except a few per entry point that start the real process (``real=True``)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from cli_harness import run_cli

REPO = Path(__file__).resolve().parents[1]
MISSIONS = REPO / "missions"
NO_HOST = "udpout:nonexistent-host.invalid:14550"  # .invalid never resolves (RFC 2606)

os.environ.setdefault("MAVLINK20", "1")


def _cli(*args: str, module: str = "companion", timeout: float = 30, real: bool = False) -> subprocess.CompletedProcess:
    if not real:
        return run_cli(*args, module=module, cwd=REPO)
    return subprocess.run([sys.executable, "-m", module, *args], cwd=REPO, capture_output=True, text=True,
                          timeout=timeout)


def _sitl(*args: str, real: bool = False) -> subprocess.CompletedProcess:
    # If a check ever regresses the emulator starts, runs 0.1 simulated seconds and exits (exit 0 fails).
    return _cli("--listen", "127.0.0.1:14599", "--speedup", "max", "--duration", "0.1", *args, module="sitl",
                real=real)


def _one_line_error(proc: subprocess.CompletedProcess, prefix: str, *needles: str) -> str:
    """Exit 2 and exactly one stderr line ``PREFIX: error: ...`` containing every needle."""
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"{prefix}: error: "), lines[0]
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def _usage_error(proc: subprocess.CompletedProcess, prog: str, option: str) -> None:
    """A bad argument: exit 2 and one line naming the option and where the usage is.

    ``companion`` says ``companion: error: argument OPTION: ... (see 'PROG --help')`` like every
    other bad input; ``companion-sitl`` the same with its own name.
    """
    name = "companion" if prog.startswith("companion ") else prog
    line = _one_line_error(proc, name, f"argument {option}")
    assert line.startswith(f"{name}: error: argument {option}") and line.endswith(f"(see '{prog} --help')")


def _tiny_log(path: Path) -> Path:
    """A valid MCAP with one autopilot HEARTBEAT received on link master (what replay plays)."""
    from mcap.writer import Writer
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    frame = mavlink.MAVLink_heartbeat_message(12, 3, 81, 19, 3, 3).pack(mavlink.MAVLink(None, 1, 1))
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        ch = w.register_channel(topic="mavlink_raw/master/in", message_encoding="mavlink", schema_id=0)
        for i in range(3):
            t = 1_700_000_000_000_000_000 + i * 100_000_000
            w.add_message(channel_id=ch, log_time=t, publish_time=t, data=frame)
        w.finish()
    return path


# --- companion plan -------------------------------------------------------------------------------
def test_plan_huge_inflate_is_refused_without_allocating(tmp_path):
    grid = tmp_path / "map.txt"
    grid.write_text("000\n010\n000\n")
    proc = _cli("plan", "--map", str(grid), "--start", "0,0", "--goal", "2,2", "--inflate", "1000000")
    _one_line_error(proc, "companion", "start 0,0", "inflation")


def test_plan_too_many_ants_is_refused_at_once():
    proc = _cli("plan", str(MISSIONS / "simple-20.toml"), "--ants", "1000000000", "--iterations", "1")
    _one_line_error(proc, "companion", "1000000000 ants", "use fewer ants")


def test_plan_goal_metres_off_the_map_names_the_metres(tmp_path):
    text = (MISSIONS / "simple-20.toml").read_text().replace('"maps/', f'"{MISSIONS}/maps/')
    text = text.replace("[goal]\ncell = [0, 19]", "[goal]\nnorth_m = 1e300\neast_m = 5.0")
    mission = tmp_path / "far.toml"
    mission.write_text(text)
    line = _one_line_error(_cli("plan", str(mission), "--algorithm", "astar"), "companion",
                           "goal north_m 1e+300", "off the map")
    assert len(line) < 200


def test_plan_misspelt_mission_key_is_an_error(tmp_path):
    text = (MISSIONS / "simple-20.toml").read_text().replace('"maps/', f'"{MISSIONS}/maps/')
    mission = tmp_path / "typo.toml"
    mission.write_text(text.replace("safety_margin_m =", "safety_margin ="))
    _one_line_error(_cli("plan", str(mission), "--algorithm", "astar"), "companion",
                    "unknown key 'safety_margin' in [vehicle]")


def test_plan_movingai_header_size_is_checked_before_allocating(tmp_path):
    grid = tmp_path / "wide.map"
    grid.write_text("type octile\nheight 2\nwidth 1000000000000\nmap\n..\n..\n")
    _one_line_error(_cli("plan", "--map", str(grid), "--start", "0,0", "--goal", "1,1"), "companion",
                    "map row 0 has 2 characters, expected 1000000000000")

# --- companion run / demo -------------------------------------------------------------------------
def test_run_once_without_mission_is_a_usage_error():
    _one_line_error(_cli("run", "--no-log", "--once", real=True), "companion", "--once needs --mission")


def test_run_bad_timeout_names_the_flag():
    _one_line_error(_cli("run", "--no-log", "--heartbeat-timeout", "-1"), "companion",
                    "--heartbeat-timeout must be a positive number")


def test_run_a_prefix_of_an_option_is_unknown_not_taken_for_the_longer_option():
    # `--connect` is a prefix of `--connect-timeout`; with abbreviations it failed as "invalid float value".
    line = _one_line_error(_cli("run", "--no-log", "--connect", "udp:127.0.0.1:14550"), "companion",
                           "unrecognized arguments: --connect")
    assert "--connect-timeout" not in line


def test_sitl_a_prefix_of_an_option_is_unknown():
    # Were `--dur` taken for `--duration`, the emulator would run its 0.1 s and exit 0.
    _one_line_error(_sitl("--dur", "0.1"), "companion-sitl", "unrecognized arguments: --dur")


def test_demo_bad_speedup_fails_before_starting_anything():
    _usage_error(_cli("demo", "--no-log", "--speedup", "abc", real=True), "companion demo", "--speedup")


def test_demo_negative_seed_fails_before_starting_anything():
    _usage_error(_cli("demo", "--no-log", "--seed", "-1"), "companion demo", "--seed")


# --- companion log / replay -----------------------------------------------------------------------
def test_log_export_tlog_over_its_own_input_keeps_the_log(tmp_path):
    log = _tiny_log(tmp_path / "run.mcap")
    before = log.read_bytes()
    _one_line_error(_cli("log", "export", str(log), "--tlog", str(log)), "companion", "must differ")
    assert log.read_bytes() == before


def test_replay_malformed_connection_string(tmp_path):
    log = _tiny_log(tmp_path / "run.mcap")
    _one_line_error(_cli("replay", str(log), "--to", "udpout:host:notaport"), "companion",
                    "bad connection string", "udpout:HOST:PORT")


def test_replay_missing_serial_device(tmp_path):
    log = _tiny_log(tmp_path / "run.mcap")
    _one_line_error(_cli("replay", str(log), "--to", "/dev/ttyNOPE0:57600"), "companion",
                    "serial device /dev/ttyNOPE0 does not exist")


def test_replay_unknown_host_fails_at_once(tmp_path):
    log = _tiny_log(tmp_path / "run.mcap")
    _one_line_error(_cli("replay", str(log), "--to", NO_HOST, timeout=15), "companion", "unknown host")


def test_replay_start_after_the_log_says_so(tmp_path):
    log = _tiny_log(tmp_path / "run.mcap")
    line = _one_line_error(_cli("replay", str(log), "--to", "udpout:127.0.0.1:14599", "--start", "100"),
                           "companion", "no frames between 100 s and the end")
    assert "None" not in line


# --- companion-sitl -------------------------------------------------------------------------------
def test_sitl_negative_seed_is_a_usage_error():
    _usage_error(_sitl("--seed", "-1"), "companion-sitl", "--seed")


def test_sitl_binary_params_file(tmp_path):
    parm = tmp_path / "bad.parm"
    parm.write_bytes(bytes(range(128, 256)))
    _one_line_error(_sitl("--params", str(parm), real=True), "companion-sitl", "not a text file")


def test_sitl_out_unknown_host():
    _one_line_error(_sitl("--out", "nonexistent-host.invalid:14550"), "companion-sitl", "--out", "unknown host")


def test_sitl_absurd_physics_rate_is_refused():
    _one_line_error(_sitl("--physics-hz", "1e12"), "companion-sitl", "physics rate must be 200..10000 Hz")


@pytest.mark.parametrize("flag", ["--speedup", "--duration"])
def test_sitl_negative_numbers_are_usage_errors(flag):
    _usage_error(_cli(flag, "-1", module="sitl"), "companion-sitl", flag)


def test_sitl_unknown_flag_is_one_line():
    line = _one_line_error(_cli("--speedupp", "2", module="sitl", real=True), "companion-sitl", "unrecognized arguments")
    assert line.endswith("(see 'companion-sitl --help')")



# --- companion bench ------------------------------------------------------------------------------
def test_bench_link_zero_window_is_a_usage_error():
    _usage_error(_cli("bench", "link", "--window", "0"), "companion bench link", "--window")


def test_bench_sitl_reports_the_emulators_error_in_one_line():
    _one_line_error(_cli("bench", "sitl", "--vehicle", "submarine", "--duration", "1"), "companion",
                    "emulator exited with 2", "--vehicle")


@pytest.mark.parametrize("argv", [
    ["-m", "companion", "run", "--no-log", "--master", "udpout:127.0.0.1:9", "--gcs-listen", "udpin:127.0.0.1:{port}"],
    ["-m", "sitl", "--listen", "127.0.0.1:{port}"],
])
def test_a_port_in_use_is_one_line_naming_it_and_exit_2(argv):
    """Held by a socket with SO_REUSEADDR (as pymavlink's udpin sets it): on Linux a second such
    socket would silently share the port; ours set no SO_REUSEADDR, so the bind fails, said once."""
    import socket
    import subprocess
    import sys

    from sitl_harness import REPO

    holder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    holder.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    holder.bind(("127.0.0.1", 0))
    port = holder.getsockname()[1]
    try:
        done = subprocess.run([sys.executable, *(a.format(port=port) for a in argv)], cwd=REPO, capture_output=True,
                              text=True, timeout=20)
    except subprocess.TimeoutExpired:
        pytest.fail(f"still running with port {port} taken")
    finally:
        holder.close()
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1, done.stderr
    assert f"127.0.0.1:{port}" in lines[0] and "in use" in lines[0]


@pytest.mark.parametrize("make, words", [
    (lambda tmp: "/dev/zero", "larger than 64 MiB"),
    (lambda tmp: _write(tmp / "big.txt", "\n".join(["0" * 3000] * 3000)), "cells is more than"),
    (lambda tmp: _write(tmp / "big.map", "type octile\nheight 3000\nwidth 3000\nmap\n" + ("." * 3000 + "\n") * 3000),
     "cells is more than"),
])
def test_huge_maps_are_one_line_errors(tmp_path, make, words):
    if not os.path.exists("/dev/zero"):
        pytest.skip("no /dev/zero")
    proc = run_cli("plan", "--map", str(make(tmp_path)), "--start", "0,0", "--goal", "1,1")
    assert proc.returncode == 2 and words in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path
