"""Shared fixtures: the repo root, the ../shared folder (skip when absent), seeded RNGs."""

from __future__ import annotations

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
def _start_sitl(args, speedup):
    from sitl_harness import Gcs, SitlProcess

    proc = SitlProcess(*args, speedup=speedup)
    gcs = Gcs(proc.port, speedup=speedup)
    if gcs.wait_heartbeat(timeout_s=30.0) is None:
        gcs.close()
        proc.stop()
        pytest.fail(f"emulator sent no HEARTBEAT; stderr: {proc.stderr[-2000:]}")
    return proc, gcs


@pytest.fixture
def sitl(request):
    """A fresh emulator process and a connected pymavlink GCS (system 255); stopped afterwards.

    Extra flags: ``@pytest.mark.sitl_args("--no-position", ...)``; speed-up (default 20x):
    ``@pytest.mark.sitl_speedup(20)``."""
    marker = request.node.get_closest_marker("sitl_args")
    speed = request.node.get_closest_marker("sitl_speedup")
    proc, gcs = _start_sitl(marker.args if marker else (), speed.args[0] if speed else 20.0)
    try:
        yield proc, gcs
    finally:
        gcs.close()
        proc.stop()


@pytest.fixture
def sitl_local(request):
    """As ``sitl`` (same markers), but the emulator runs in this process and advances only while
    the GCS waits (:class:`sitl_harness.LocalGcs`): for tests of the autopilot's behaviour, where
    the process boundary proves nothing and wall-clock pacing only adds time and load-flakiness."""
    from sitl_harness import LocalGcs, LocalVehicle

    marker = request.node.get_closest_marker("sitl_args")
    speed = request.node.get_closest_marker("sitl_speedup")
    vehicle = LocalVehicle(*(marker.args if marker else ()))
    gcs = LocalGcs(vehicle, speedup=speed.args[0] if speed else 20.0)
    assert gcs.wait_heartbeat(timeout_s=5.0) is not None, "the in-process emulator sent no HEARTBEAT"
    yield vehicle, gcs
    gcs.close()


@pytest.fixture(scope="module")
def _sitl_module():
    proc, gcs = _start_sitl((), 20.0)
    try:
        yield proc, gcs
    finally:
        gcs.close()
        proc.stop()


@pytest.fixture
def sitl_shared(_sitl_module):
    """One emulator for a whole test module (tests that leave it disarmed in MANUAL); the GCS
    socket is flushed before each test so no stale telemetry is read."""
    _sitl_module[1].flush()
    return _sitl_module


def pytest_addoption(parser):
    parser.addoption("--slow", action="store_true", default=False,
                     help="also run tests marked slow (e.g. every shipped mission flown in AUTO and GUIDED)")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--slow"):
        return
    skip = pytest.mark.skip(reason="slow: run with --slow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: long-running; skipped unless pytest --slow")
    config.addinivalue_line("markers", "sitl_args(*flags): extra command-line flags for the sitl fixture")
    config.addinivalue_line("markers", "sitl_speedup(n): speed-up of the sitl fixture's emulator")
