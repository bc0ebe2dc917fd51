"""A command's main() in a forked child (lab.forked), and the emulator launched that way
flying the same flight as an exec'd one (the tests fork their emulators: tests/conftest.py)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys

import pytest

from lab import forked
from companion.mavlink.ports import free_udp_port
from lab.launch import EmulatorProcess

pytestmark = pytest.mark.skipif(not forked.AVAILABLE, reason="this platform cannot fork")


def _run(main, argv=(), **kw):
    child = forked.ForkedProcess(main, list(argv), program="prog", **kw)
    code = child.wait(30)
    return code, child.stdout.read(), child.stderr.read()


def _prints_and_returns(argv):
    print("out", *argv)
    print("err", sys.argv[0], file=sys.stderr)
    return int(argv[0])


def test_the_child_runs_main_with_its_arguments_and_exits_with_its_return_value():
    assert _run(_prints_and_returns, ["3", "x"]) == (3, "out 3 x\n", "err prog\n")


def _exits(argv):
    sys.exit(argv[0] if not argv[0].isdigit() else int(argv[0]))


def _registers_an_exit_handler(argv):
    import atexit
    import threading
    import time

    atexit.register(print, "at exit")
    threading.Thread(target=lambda: (time.sleep(0.2), print("thread done"))).start()
    return 0


def test_the_child_ends_as_an_interpreter_does_joining_threads_and_running_its_exit_handlers():
    import atexit

    atexit.register(print, "the parent's handler")  # never run by the child
    try:
        assert _run(_registers_an_exit_handler) == (0, "thread done\nat exit\n", "")
    finally:
        atexit.unregister(print)


def _raises(argv):
    raise RuntimeError("boom")


def test_system_exit_and_an_uncaught_exception_give_the_interpreters_exit_status():
    assert _run(_exits, ["7"])[0] == 7
    assert _run(_exits, ["bad input"])[:3] == (1, "", "bad input\n")
    code, _, err = _run(_raises)
    assert code == 1 and "RuntimeError: boom" in err and "Traceback" in err


def _checks_descriptor(argv):
    try:
        os.fstat(int(argv[0]))
    except OSError:
        return 0
    return 1


def test_the_child_holds_none_of_the_parents_descriptors():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    try:
        assert _checks_descriptor([str(sock.fileno())]) == 1  # open here ...
        assert _run(_checks_descriptor, [str(sock.fileno())])[0] == 0  # ... closed there
    finally:
        sock.close()


def _prints_cwd(argv):
    print(os.getcwd())


def test_the_child_starts_in_the_given_folder(tmp_path):
    assert _run(_prints_cwd, cwd=tmp_path)[1].strip() == str(tmp_path)


def _sleeps(argv):
    import time

    time.sleep(60)


def test_wait_times_out_and_a_signal_ends_the_child_with_that_status():
    child = forked.ForkedProcess(_sleeps, [], program="prog")
    with pytest.raises(subprocess.TimeoutExpired):
        child.wait(0.2)
    assert child.poll() is None
    child.kill()
    assert child.wait(10) == -signal.SIGKILL


def test_ctrl_c_without_a_handler_ends_the_child_by_sigint():
    child = forked.ForkedProcess(_sleeps, [], program="prog")
    with pytest.raises(subprocess.TimeoutExpired):
        child.wait(0.3)  # let it reach its sleep
    child.send_signal(signal.SIGINT)
    assert child.wait(10) == -signal.SIGINT


def test_a_forked_emulator_flies_the_exec_d_emulators_flight(tmp_path):
    """Same vehicle, seed, current and duration at full speed: the same summary but for its
    wall-clock and CPU figures."""
    args = ("--seed", "4", "--current", "0.2,0.1", "--duration", "20")
    summaries = {}
    for launch in ("exec", "fork"):
        emulator = EmulatorProcess(*args, port=free_udp_port(), speedup="max", launch=launch)
        assert emulator.wait_started(60) is not None, emulator.stderr
        summary = emulator.wait(60)
        assert emulator.returncode == 0 and summary is not None, emulator.stderr
        summaries[launch] = {k: v for k, v in summary.items() if k not in ("wall_s", "cpu_s")}
    assert summaries["fork"] == summaries["exec"]
    assert summaries["exec"]["time_s"] == 20.0 and summaries["exec"]["distance_m"] > 0


def test_an_unknown_launch_is_refused():
    with pytest.raises(ValueError, match="launch must be one of exec, fork, got 'spawn'"):
        EmulatorProcess(port=free_udp_port(), launch="spawn")
