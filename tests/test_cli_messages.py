"""What the ``companion`` CLI tells a newcomer: fast help, one-line argument errors, the files it
wrote, labelled figures, a quiet exit into a closed pipe, and hints that name the way out."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from cli_harness import run_cli

REPO = Path(__file__).resolve().parents[1]
HEAVY = ("matplotlib", "scipy", "mcap", "pymavlink", "numpy")


def _cli(*args: str, cwd: Path = REPO) -> subprocess.CompletedProcess:
    return run_cli(*args, cwd=cwd)


def _process(*args: str) -> subprocess.CompletedProcess:
    """The real entry point (``python -m companion``), for what only a process shows."""
    return subprocess.run([sys.executable, "-m", "companion", *args], cwd=REPO, capture_output=True, text=True,
                          timeout=60)


HELP_COMMANDS = [[], ["plan"], ["demo"], ["run"], ["log"], ["replay"], ["bench"]]


def test_help_loads_none_of_the_heavy_libraries():
    """Each command's --help in turn in one fresh interpreter, the heavy modules listed after each
    (what one loaded stays loaded, so the first command that loads one is the one named)."""
    code = ("import contextlib, io, json, sys\n"
            "from companion.cli import main\n"
            f"for command in {HELP_COMMANDS!r}:\n"
            "    with contextlib.redirect_stdout(io.StringIO()):\n"
            "        try:\n"
            "            main([*command, '--help'])\n"
            "        except SystemExit:\n"
            "            pass\n"
            f"    print(json.dumps([command, sorted(m for m in {HEAVY!r} if m in sys.modules)]))\n")
    proc = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    loaded = [json.loads(line) for line in proc.stdout.splitlines()]
    assert loaded == [[command, []] for command in HELP_COMMANDS]


def test_an_argument_error_is_one_line_naming_the_option_and_the_help():
    proc = _process("plan", "simple-20", "--algorithm", "dijkstra")
    assert proc.returncode == 2 and proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("companion: error: argument --algorithm: invalid choice: 'dijkstra'")
    assert lines[0].endswith("(see 'companion plan --help')")


def test_an_unknown_command_is_one_line():
    proc = _cli("fly")
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and proc.stderr.startswith("companion: error: argument COMMAND")


def test_a_benchmark_argument_error_is_one_line():
    proc = _cli("bench", "replay", "--frames", "0")
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert proc.stderr.startswith("companion: error: argument --frames")


def test_plan_into_a_closed_pipe_exits_quietly():
    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader (`head`) is gone before the plan prints
    try:
        proc = subprocess.run([sys.executable, "-m", "companion", "plan", "simple-20", "--algorithm", "astar", "--json"],
                              cwd=REPO, stdout=write_end, stderr=subprocess.PIPE, text=True, timeout=60)
    finally:
        os.close(write_end)
    assert "Traceback" not in proc.stderr and "BrokenPipeError" not in proc.stderr, proc.stderr
    assert proc.stderr == "" and proc.returncode == 141


def test_plan_summary_names_the_cell_path_and_the_waypoint_line():
    proc = _cli("plan", "complex-30", "--algorithm", "astar")
    assert proc.returncode == 0, proc.stderr
    cell = next(line for line in proc.stdout.splitlines() if line.startswith("cell path: "))
    line = next(line for line in proc.stdout.splitlines() if line.startswith("waypoint line (flown): "))
    assert "cells long" in cell and " m)" in cell
    assert "waypoints" in line and " m, min clearance" in line


def test_plan_prints_every_file_it_wrote(tmp_path):
    plot, wpl, qgc = tmp_path / "p.png", tmp_path / "m.waypoints", tmp_path / "m.plan"
    proc = _cli("plan", "simple-20", "--algorithm", "astar", "--plot", str(plot), "--export-waypoints", str(wpl),
                "--export-plan", str(qgc))
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout.splitlines()
    assert f"plot: {plot}" in out
    assert any(line.startswith(f"waypoints: {wpl} (QGC WPL 110, ") for line in out)
    assert any(line.startswith(f"plan: {qgc} (QGroundControl .plan, ") for line in out)
    assert plot.is_file() and wpl.is_file() and qgc.is_file()


def test_plan_counts_the_items_each_exported_file_holds(tmp_path):
    import json

    wpl, qgc = tmp_path / "m.waypoints", tmp_path / "m.plan"
    proc = _cli("plan", "simple-20", "--algorithm", "astar", "--export-waypoints", str(wpl), "--export-plan", str(qgc))
    assert proc.returncode == 0, proc.stderr
    said = {line.split(":")[0]: int(line.split("(")[1].split(",")[1].split()[0]) for line in proc.stdout.splitlines()
            if line.startswith(("waypoints: ", "plan: "))}
    assert said["waypoints"] == len(wpl.read_text().splitlines()) - 1  # less the "QGC WPL 110" line
    assert said["plan"] == len(json.loads(qgc.read_text())["mission"]["items"])


def test_plan_json_keeps_stdout_one_object_and_reports_files_on_stderr(tmp_path):
    plot = tmp_path / "p.png"
    proc = _cli("plan", "simple-20", "--algorithm", "astar", "--json", "--plot", str(plot))
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["success"] is True
    assert proc.stderr.strip() == f"plot: {plot}"


def test_a_map_given_as_the_mission_suggests_map(tmp_path):
    grid = tmp_path / "Berlin_1_256.map"
    grid.write_text("type octile\nheight 2\nwidth 2\nmap\n..\n..\n")
    proc = _cli("plan", str(grid), "--start", "0,0", "--goal", "1,1")
    assert proc.returncode == 2
    assert proc.stderr.strip() == (f"companion: error: {grid} is a map, not a mission: use --map {grid} "
                                   "--start ROW,COL --goal ROW,COL")


def test_a_missing_mission_lists_the_shipped_ones(tmp_path):
    # The shipped missions are the repository's missions/*.toml, read here from the folder itself.
    shipped = ", ".join(sorted(p.stem for p in (Path(__file__).resolve().parents[1] / "missions").glob("*.toml")))
    proc = _cli("plan", "scene-9", cwd=tmp_path)
    assert proc.returncode == 2
    assert "scene-2" in shipped
    assert proc.stderr.strip() == f"companion: error: mission file scene-9 not found (shipped missions: {shipped})"


def test_a_shipped_mission_by_name_from_another_folder(tmp_path):
    proc = _cli("plan", "scene-2", "--algorithm", "astar", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("astar on scene-2.toml")


def test_a_file_in_the_users_folder_wins_over_a_shipped_name(tmp_path):
    (tmp_path / "scene-2").write_text("not a mission\n")
    proc = _cli("plan", "scene-2", cwd=tmp_path)
    assert proc.returncode == 2 and "scene-2: not valid TOML" in proc.stderr


def test_a_bad_connection_string_names_the_forms_that_exist():
    proc = _cli("run", "--no-log", "--master", "udp:nonsense")
    assert proc.returncode == 2
    line = proc.stderr.strip()
    assert line.startswith("companion: error: ") and "'udp:nonsense'" in line
    for form in ("udpin:HOST:PORT", "udpout:HOST:PORT", "tcp:HOST:PORT", "tcpin:HOST:PORT", "DEVICE:BAUD"):
        assert form in line, line
