"""Shared fixtures: the repo root, the ../shared folder (skip when absent), seeded RNGs."""

from __future__ import annotations

import contextlib
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
MISSIONS = REPO / "missions"


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture
def shared_dir() -> Path:
    if not SHARED.is_dir():
        pytest.skip(f"../shared is absent ({SHARED}); benchmark maps and paper tables are not available")
    return SHARED


# --- SITL emulator fixtures (tests/test_sitl_*.py) -------------------------------------------------
def _marked(request) -> tuple[tuple[str, ...], float]:
    """The test's ``sitl_args`` flags and ``sitl_speedup`` (default 20x)."""
    marker = request.node.get_closest_marker("sitl_args")
    speed = request.node.get_closest_marker("sitl_speedup")
    return (marker.args if marker else ()), (speed.args[0] if speed else 20.0)


@contextlib.contextmanager
def _running_sitl(args, speedup):
    """An emulator process and a pymavlink GCS that has heard it; both stopped afterwards."""
    from sitl_harness import Gcs, SitlProcess

    proc = SitlProcess(*args, speedup=speedup)
    gcs = Gcs(proc.port, speedup=speedup)
    try:
        if gcs.wait_heartbeat(timeout_s=30.0) is None:
            pytest.fail(f"emulator sent no HEARTBEAT; stderr: {proc.stderr[-2000:]}")
        yield proc, gcs
    finally:
        gcs.close()
        proc.stop()


@pytest.fixture
def sitl(request):
    """A fresh emulator process and a connected pymavlink GCS (system 255); stopped afterwards.

    Extra flags: ``@pytest.mark.sitl_args("--no-position", ...)``; speed-up (default 20x):
    ``@pytest.mark.sitl_speedup(20)``."""
    with _running_sitl(*_marked(request)) as pair:
        yield pair


@pytest.fixture
def sitl_local(request):
    """As ``sitl`` (same markers), but the emulator runs in this process and advances only while
    the GCS waits (:class:`sitl_harness.LocalGcs`): for tests of the autopilot's behaviour, where
    the process boundary proves nothing and wall-clock pacing only adds time and load-flakiness."""
    from sitl_harness import LocalGcs, LocalVehicle

    args, speedup = _marked(request)
    vehicle = LocalVehicle(*args)
    gcs = LocalGcs(vehicle, speedup=speedup)
    assert gcs.wait_heartbeat(timeout_s=5.0) is not None, "the in-process emulator sent no HEARTBEAT"
    yield vehicle, gcs
    gcs.close()


@pytest.fixture(scope="module")
def _sitl_module():
    with _running_sitl((), 20.0) as pair:
        yield pair


@pytest.fixture
def sitl_shared(_sitl_module):
    """One emulator for a whole test module (tests that leave it disarmed in MANUAL); the GCS
    socket is flushed before each test so no stale telemetry is read."""
    _sitl_module[1].flush()
    return _sitl_module


def pytest_addoption(parser):
    parser.addoption("--slow", action="store_true", default=False,
                     help="also run tests marked slow (e.g. every shipped mission flown in AUTO and GUIDED)")


# --- scheduling over xdist workers ------------------------------------------------------------------
@pytest.hookimpl(tryfirst=True)
def pytest_cmdline_main(config):
    """``-n N`` without ``--dist``: xdist's loadgroup in the order below (not its default "load"),
    set here rather than in addopts so the suite still runs where pytest-xdist is absent."""
    if getattr(config.option, "numprocesses", None) and config.option.dist == "no":
        config.option.dist = "loadgroup"
        config.option.loadscopereorder = False


@pytest.hookimpl(optionalhook=True)
def pytest_configure_node(node):
    """(xdist controller) A worker parses the command line again: tell it that groups are on."""
    node.workerinput["uw_loadgroup"] = node.config.option.dist == "loadgroup"


#: Seconds of the longest tests and module fixtures on a quiet 2-core machine (rounded; per file, by
#: test name prefix): these start first, so no long test starts last and becomes the suite's tail.
#: A test missing here only starts later; nothing depends on these numbers but the order.
LONG_FIRST = {
    "test_bench_paper.py": {"test_a_process_pool": 16, "test_a_dask": 6, "test_another_seed": 8,
                            "test_processes_fly": 9, "test_quick_writes": 13},
    "test_reliability.py": {"test_a_short_soak": 18, "test_flights_reach_the_goal": 10,
                            "test_a_full_parameter_fetch": 5, "test_a_second_auto": 4},
    "test_restart.py": {"": 21},
    "test_faults.py": {"test_mission_upload_and_read_back": 15},
    "test_companion_e2e.py": {"test_mission_reaches_the_goal": 9, "test_adrc_overrides_stop": 14,
                              "test_no_position_estimate": 6, "test_gcs_mode_change": 5,
                              "test_user1_goal": 5},
    "test_packaging.py": {"test_installed_demo": 7, "test_installed_bench": 5, "test_the_installed_package": 6},
    "test_fault_reports.py": {"test_demo_reports_an_emulator_killed": 4},
    "test_executor_adrc.py": {"test_a_full_mission": 10, "test_manual_control": 5},
    "test_campaign_processes.py": {"test_adrc_over_udp": 8, "test_auto_over_udp": 5},
    "test_signing.py": {"test_companion_and_emulator_with_one_key": 6, "test_emulator_with_a_key": 5,
                        "test_setup_signing_turns": 4, "test_mavproxy_signing": 4},
    "test_link_cuts.py": {"test_an_autopilot_link_cut": 8, "test_a_gcs_link_cut": 5},
    "test_sitl_mavproxy.py": {"test_mavproxy_sets_mode": 5},
    "test_recording_run.py": {"": 4},
    "test_static_checks.py": {"test_mypy": 12},
}


def _weight(item) -> float:
    tests = LONG_FIRST.get(item.path.name, {})
    return next((s for prefix, s in tests.items() if item.name.startswith(prefix)), 0.0)


#: Module fixtures that only write a small file: set up again on another worker they cost nothing,
#: and grouping by them would put every flight that uses them on one worker.
CHEAP_MODULE_FIXTURES = {"through_the_door", "door_leg"}


def _shared_fixture_groups(items) -> dict[int, str]:
    """Tests that share an instance of a module-scoped fixture (same module, same parameter), joined
    transitively: xdist must run each such set on one worker, or every worker that gets one of
    them sets the fixture up again (an emulator, a campaign, a venv)."""
    parent: dict = {}

    def find(k):
        while parent.setdefault(k, k) != k:
            k = parent[k]
        return k

    keys_of = {}
    for i, item in enumerate(items):
        info = getattr(item, "_fixtureinfo", None)
        params = getattr(getattr(item, "callspec", None), "params", {})
        keys = [("item", i)]
        for name in (info.names_closure if info else ()):
            defs = info.name2fixturedefs.get(name)
            if defs and defs[-1].scope == "module" and name not in CHEAP_MODULE_FIXTURES:
                keys.append((item.path, name, repr(params.get(name))))
        for k in keys[1:]:
            parent[find(k)] = find(keys[0])
        keys_of[i] = keys
    roots: dict = {}
    for i in keys_of:
        roots.setdefault(find(("item", i)), []).append(i)
    return {i: f"{items[members[0]].path.stem}-{n}" for n, members in enumerate(roots.values())
            if len(members) > 1 or len(keys_of[members[0]]) > 1 for i in members}


def pytest_collection_modifyitems(config, items):
    if not config.getoption("--slow"):
        skip = pytest.mark.skip(reason="slow: run with --slow")
        for item in items:
            if "slow" in item.keywords:
                item.add_marker(skip)
    # Units of work: a group of tests sharing a module fixture, or one test; the heaviest first
    # (kept in file order among equals, and a group's tests in their own order).
    groups = _shared_fixture_groups(items)
    units: dict[str, list] = {}
    for i, item in enumerate(items):
        units.setdefault(groups.get(i, f"#{i}"), []).append(item)
        if i in groups:
            item.add_marker(pytest.mark.xdist_group(groups[i]))
    order = sorted(units.values(), key=lambda unit: -sum(_weight(it) for it in unit))
    items[:] = [item for unit in order for item in unit]


def pytest_configure(config):
    """Markers, xdist groups, and the emulator's launch. Emulators the tests start through
    :class:`lab.launch.EmulatorProcess` are forked from the test process (which loads the emulator
    once) rather than exec'd: each is still a real process on loopback UDP, without ~2 s of imports
    and kernel loading per start (some fifty starts in a run). Processes the tests exec
    (``companion demo``, the installed package) launch their emulators by exec, as a user's do;
    ``tests/test_forked.py`` checks that both launches fly the same flight."""
    import lab.launch

    lab.launch.DEFAULT_LAUNCH = "fork"
    if getattr(config, "workerinput", {}).get("uw_loadgroup"):
        config.option.loadgroup = True  # the worker then sends each test's xdist_group
    config.addinivalue_line("markers", "slow: long-running; skipped unless pytest --slow")
    config.addinivalue_line("markers", "sitl_args(*flags): extra command-line flags for the sitl fixture")
    config.addinivalue_line("markers", "sitl_speedup(n): speed-up of the sitl fixture's emulator")
