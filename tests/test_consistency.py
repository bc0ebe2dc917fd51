"""One program, one answer (issue 24 item 5): a shipped mission's name works in a ``--config`` file
as on the command line, the demo answers a map with the ``--map`` hint as ``plan`` does, and both
programs tell their version. Real processes."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from companion import __version__
from companion.mavlink.ports import free_udp_port

REPO = Path(__file__).resolve().parents[1]


def _run(*args: str, module: str = "companion", cwd: Path = REPO, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", module, *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env={**os.environ, "PYTHONPATH": str(REPO)})


def test_a_config_file_may_name_a_shipped_mission(tmp_path):
    config = tmp_path / "companion.toml"
    config.write_text(f'mission = "simple-20"\nmaster = "udpout:127.0.0.1:{free_udp_port()}"\n'
                      f'gcs = "udpout:127.0.0.1:{free_udp_port()}"\nonce = true\nconnect_timeout = 0.5\n')
    proc = _run("run", "--config", str(config), "--no-log", cwd=tmp_path)
    # Planned (the shipped simple-20 was found), then no autopilot answered: a mission failure, not bad input.
    assert "planned with apf-ac" in proc.stderr, proc.stderr
    assert proc.returncode == 1 and "waiting for the autopilot" in proc.stderr, proc.stderr


def test_a_config_files_own_mission_beside_it_wins_over_a_shipped_name(tmp_path):
    (tmp_path / "simple-20").write_text("not a mission\n")  # a file of that name beside the config
    config = tmp_path / "companion.toml"
    config.write_text('mission = "simple-20"\n')
    proc = _run("run", "--config", str(config), "--no-log", cwd=REPO)
    assert proc.returncode == 2 and str(tmp_path / "simple-20") in proc.stderr, proc.stderr


def test_demo_given_a_map_says_it_is_a_map_and_how_to_plan_on_it(tmp_path):
    (tmp_path / "pool.txt").write_text("000\n010\n000\n")
    proc = _run("demo", "pool.txt", "--no-log", cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("companion: error: pool.txt is a map, not a mission")
    assert "companion plan --map pool.txt --start ROW,COL --goal ROW,COL" in lines[0]


def test_both_programs_tell_their_version():
    assert _run("--version").stdout.strip() == f"companion {__version__}"
    sitl = _run("--version", module="sitl")
    assert sitl.returncode == 0 and sitl.stdout.startswith(f"companion-sitl {__version__} (imitates ArduSub V4.")


def test_every_benchmark_listed_runs_and_a_benches_helper_module_is_no_benchmark():
    import importlib

    from lab.commands.bench import _names

    names = _names()
    assert "control" in names and "control_id" not in names  # control_id identifies loops for control
    for name in names:
        assert callable(getattr(importlib.import_module(f"lab.bench.{name}"), "register", None)), name
    proc = _run("bench", "control_id")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr and "invalid choice" in proc.stderr, proc.stderr
