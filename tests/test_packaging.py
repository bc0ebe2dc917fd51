"""A plain (non-editable) ``pip install .`` into a fresh venv: the shipped missions and maps travel
with the package and are found by name from any folder, user paths resolve against the user's
folder, and the installed copy (not this checkout) is what runs.

The venv sees this interpreter's site-packages through a ``.pth`` line (numpy, scipy, ... are
not installed again), and the project is built from a copy of the checkout so no ``build/``
folder is left in the repository.

The checkout's numba cache files go beside the installed kernels: numba keys a cached kernel on
the hash of its source file, so the installed (byte-identical) sources load them and the first
installed start does not compile the planner's and the emulator's kernels again (~35 s of CPU on
a loaded 2-core machine, most of this file's cost). What the kernels compile to is the checkout's
business (tests/test_kernel_warm_up.py; ``make install`` compiles them on a fresh clone); a kernel
whose source differed would simply compile here, as on a user's first start.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest
from mission_helpers import write_mission

from companion.mavlink.ports import free_udp_port

REPO = Path(__file__).resolve().parents[1]
_IGNORE = shutil.ignore_patterns(".git", ".venv*", "build", "dist", "*.egg-info", "__pycache__", "logs", "out",
                                 ".pytest_cache")


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)  # the installed package must win, not a checkout on the path
    env["MAVLINK20"] = "1"
    return env


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """bin/ folder of a fresh venv holding a non-editable install of a copy of this checkout."""
    root = tmp_path_factory.mktemp("install")
    src = root / "src"
    shutil.copytree(REPO, src, ignore=_IGNORE)
    venv = root / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    py = venv / "bin" / "python"
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               check=True, capture_output=True, text=True).stdout.strip())
    (site / "_parent_site.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")  # deps and pip
    proc = subprocess.run([str(py), "-m", "pip", "install", "--quiet", "--no-deps", "--disable-pip-version-check",
                           str(src)], capture_output=True, text=True, env=_env(), timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    shutil.rmtree(src)  # nothing may still point into the source tree
    _copy_kernel_caches(site)
    return venv / "bin"


def _copy_kernel_caches(site: Path) -> None:
    """The checkout's numba cache (``__pycache__/*.nbi`` index, ``*.nbc`` code) into the same
    folders of the installed packages (see the module docstring)."""
    for package in ("companion", "sitl"):
        for cached in (REPO / package).rglob("__pycache__/*.nb[ic]"):
            folder = site / cached.parent.relative_to(REPO)
            if folder.parent.is_dir():
                folder.mkdir(exist_ok=True)
                shutil.copy2(cached, folder / cached.name)


def _companion(bin_dir: Path, *args: str, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([str(bin_dir / "companion"), *args], cwd=cwd, capture_output=True, text=True,
                          env=_env(), timeout=timeout)


def test_the_installed_package_runs_from_the_venv_not_the_checkout(installed, tmp_path):
    proc = subprocess.run([str(installed / "python"), "-c", "import companion, sys; print(companion.__file__)"],
                          cwd=tmp_path, capture_output=True, text=True, env=_env(), check=True)
    assert Path(proc.stdout.strip()).is_relative_to(installed.parent)


def test_installed_plan_finds_a_shipped_mission_and_map_by_name(installed, tmp_path):
    proc = _companion(installed, "plan", "complex-30", "--algorithm", "astar", "--json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert '"success": true' in proc.stdout
    proc = _companion(installed, "plan", "--map", "simple-20", "--start", "19,0", "--goal", "0,19",
                      "--algorithm", "astar", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr


def test_installed_plan_still_takes_a_path(installed, tmp_path):
    write_mission(tmp_path, ["000", "010", "000"], (2, 0), (0, 2))
    proc = _companion(installed, "plan", "tiny.toml", "--algorithm", "astar", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "tiny.toml" in proc.stdout


def test_installed_demo_flies_by_name_prints_its_summary_and_writes_logs_under_the_users_folder(installed, tmp_path):
    proc = _companion(installed, "demo", "scene-2", "--speedup", "20", "--log-dir", "rel-logs", "--out", "rel-out",
                      "--gcs-listen", "none", cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    for figure in ("mission SUCCEEDED", "planner apf-ac", "mission time", "energy", "collisions",
                   "dangerous passes", "min clearance"):
        assert figure in proc.stdout
    logs = sorted(p.name for p in (tmp_path / "rel-logs").iterdir())
    log = next(n for n in logs if n.endswith("-demo-scene-2.mcap"))
    truth = next(n for n in logs if n.endswith("-sitl-truth.mcap"))  # the emulator child ran in our folder
    # The summary names both logs and what to run next; the picture is named as the log, so a second
    # demo does not overwrite the first one's.
    assert f"log: rel-logs/{log}" in proc.stdout and f"ground truth: rel-logs/{truth}" in proc.stdout
    assert f"companion log plot rel-logs/{log} --out out/plots --truth rel-logs/{truth}" in proc.stdout
    assert "Foxglove" in proc.stdout and "127.0.0.1:14550" in proc.stdout
    picture = f"rel-out/{log[:-len('.mcap')]}.png"
    assert (tmp_path / picture).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"plot: {picture}" in proc.stdout
    # What the summary says to run next runs, from the user's folder, on the logs just written.
    for args in (["log", "info", f"rel-logs/{log}"],
                 ["log", "plot", f"rel-logs/{log}", "--out", "out/plots", "--truth", f"rel-logs/{truth}"],
                 ["log", "export", f"rel-logs/{log}", "--tlog", "out/run.tlog", "--csv", "out/csv"],
                 ["log", "repair", f"rel-logs/{log}", "--out", "out/copy.mcap"],
                 ["replay", f"rel-logs/{log}", "--to", f"udpout:127.0.0.1:{free_udp_port()}", "--speed", "20",
                  "--quiet"]):
        tool = _companion(installed, *args, cwd=tmp_path)
        assert tool.returncode == 0 and "Traceback" not in tool.stderr, (args, tool.stderr[-1500:])
    assert (tmp_path / "out" / "plots" / "track.png").is_file()


def test_installed_emulator_and_companion_run_from_an_empty_folder(installed, tmp_path):
    for program in ("companion", "companion-sitl"):
        version = subprocess.run([str(installed / program), "--version"], capture_output=True, text=True,
                                 cwd=tmp_path, env=_env(), timeout=60)
        assert version.returncode == 0 and version.stdout.startswith(f"{program} "), version.stderr
    sitl = subprocess.run([str(installed / "companion-sitl"), "--listen", f"127.0.0.1:{free_udp_port()}",
                           "--speedup", "max", "--duration", "2"], capture_output=True, text=True, cwd=tmp_path,
                          env=_env(), timeout=120)
    assert sitl.returncode == 0 and '"time_s"' in sitl.stdout.splitlines()[-1], sitl.stderr[-1500:]
    # No autopilot answers: the shipped mission is planned, then the wait ends as a failed mission.
    run = _companion(installed, "run", "--mission", "scene-2", "--master", f"udpout:127.0.0.1:{free_udp_port()}",
                     "--gcs", f"udpout:127.0.0.1:{free_udp_port()}", "--once", "--connect-timeout", "0.5",
                     "--no-log", cwd=tmp_path)
    assert run.returncode == 1 and "planned with" in run.stderr and "Traceback" not in run.stderr, run.stderr


def test_installed_bench_planning_finds_the_shipped_missions(installed, tmp_path):
    proc = _companion(installed, "bench", "planning", "--maps", "simple-20", "--runs", "1", "--ablation-runs", "0",
                      "--skip-extra", "--json", "--out", "rel-bench", cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert '"simple-20"' in proc.stdout and (tmp_path / "rel-bench" / "planning.json").is_file()


#: The quickest form of every ``companion bench NAME`` and what its output must show; each runs from
#: an empty folder against the installed package (the shipped missions as package data, no checkout).
BENCH_QUICKEST = {
    "control": (["--json"], '"ladrc"'),
    "fuzz": (["--frames", "300"], "crashes: 0"),
    "link": (["--seconds", "0.3", "--latency-samples", "10", "--no-mavproxy"], "companion+log"),
    "link_cuts": (["--only", "auto", "--no-restart"], "goal reached"),
    "missions": (["scene-2", "--modes", "auto", "--seeds", "1", "--json"], '"success": true'),
    "paper": (["--quick", "--out", "rel-paper"], "wrote rel-paper/report.md"),
    "planning": (["--maps", "simple-20", "--runs", "1", "--ablation-runs", "0", "--skip-extra", "--out", "rel-bench"],
                 "simple-20"),
    "recording": (["--frames", "2000", "--runs", "1"], "messages/s"),
    "reliability": (["--only", "upload", "--tries", "1", "--loss", "0", "--table", "uploads"], "mission upload"),
    "replanning": (["unknown-wall", "--generated", "0", "--modes", "auto", "--no-pictures"], "1/1 completed"),
    "replay": (["--frames", "50", "--span", "1", "--speed", "4"], "50/50 frames"),
    "sitl": (["--duration", "5", "--trials", "0"], "peak memory"),
    "trials": (["--max-s", "10"], "fingerprint"),
}


def test_every_installed_bench_has_a_quickest_form_here(installed, tmp_path):
    proc = subprocess.run([str(installed / "python"), "-c", "from lab.commands.bench import _names; print(*_names())"],
                          cwd=tmp_path, capture_output=True, text=True, env=_env(), timeout=60)
    names = set(proc.stdout.split())
    assert proc.returncode == 0 and names == set(BENCH_QUICKEST), (proc.stderr, sorted(names ^ set(BENCH_QUICKEST)))


#: Benches whose quickest form takes over a minute on a loaded 2-core machine (control identifies
#: every axis first: 83 s at load 9): flown with ``pytest --slow``; by default they only load and parse
#: from the installed package (they read no file of the checkout).
SLOW_BENCHES = {"control"}


@pytest.mark.parametrize("bench", [pytest.param(b, marks=pytest.mark.slow) if b in SLOW_BENCHES else b
                                   for b in sorted(BENCH_QUICKEST)])
def test_installed_bench_runs_from_an_empty_folder(installed, tmp_path, bench):
    args, shown = BENCH_QUICKEST[bench]
    proc = _companion(installed, "bench", bench, *args, cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr, proc.stderr[-2000:]
    assert shown in proc.stdout, proc.stdout[-2000:]


@pytest.mark.parametrize("bench", sorted(SLOW_BENCHES))
def test_installed_slow_bench_loads_and_parses_from_an_empty_folder(installed, tmp_path, bench):
    proc = _companion(installed, "bench", bench, "--help", cwd=tmp_path)
    assert proc.returncode == 0 and f"usage: companion bench {bench}" in proc.stdout, proc.stderr[-2000:]


def test_installed_bench_missions_without_names_flies_every_shipped_mission(installed, tmp_path):
    # Flying all of them (36 flights) is `pytest --slow`'s job (tests/test_planning_clearance.py); here: which
    # files a bare `bench missions` picks once installed, the same list the demo resolves names from.
    code = ("from lab.bench.missions import chosen_missions; from companion.mission.shipped import mission_names; "
            "from pathlib import Path; m = chosen_missions([]); print(sorted(Path(p).stem for p in m) == mission_names(), "
            "len(m), all(Path(p).is_file() for p in m))")
    proc = subprocess.run([str(installed / "python"), "-c", code], cwd=tmp_path, capture_output=True, text=True,
                          env=_env(), timeout=60)
    assert proc.returncode == 0, proc.stderr
    same, count, exist = proc.stdout.split()
    assert same == "True" and int(count) >= 6 and exist == "True", proc.stdout


def test_the_wheel_carries_the_lab_and_the_shipped_missions(installed):
    site = next(installed.parent.glob("lib/python*/site-packages"))
    for part in ("lab/bench/paper/jobs.py", "lab/testing/link_cut.py", "lab/commands/demo.py",
                 "companion/shipped_missions/scene-2.toml", "companion/shipped_missions/maps"):
        assert (site / part).exists(), part
