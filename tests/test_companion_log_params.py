"""The companion's own download of the vehicle's parameters for its log, over a lossy link: the
emulator process behind the seeded fault proxy (15 % loss each way), the companion in process
with a recorder, the MCAP file read back. (A ground station's download through the companion is
tests/test_reliability.py.)"""

from __future__ import annotations

import threading

import pytest
from sitl_harness import SitlProcess

from companion.recording.reader import open_log
from companion.recording.recorder import Recorder
from companion.runtime import Companion, CompanionConfig
from lab.testing.faults import FaultProxy, Faults
from lab.testing.link_cut import scaled_clock
from lab.testing.wait import wait_until
from sitl.emulator import Emulator, EmulatorConfig

SPEEDUP = 5.0
LOSSY = Faults(drop=0.15)


def test_the_logs_parameter_set_is_complete_through_15_percent_loss_each_way(tmp_path):
    emulator = SitlProcess("--seed", "1", speedup=SPEEDUP)
    proxy = FaultProxy(("127.0.0.1", emulator.port), up=LOSSY, down=LOSSY, seed=4).start()
    recorder = Recorder(str(tmp_path), name="params")
    lines: list[str] = []
    # The companion's clock runs with the vehicle's, so the download's 1 s of quiet is vehicle time.
    c = Companion(CompanionConfig(master=f"udpout:127.0.0.1:{proxy.address[1]}", gcs=()),
                  clock=scaled_clock(SPEEDUP), recorder=recorder, log=lines.append)
    thread = threading.Thread(target=c.run, name="companion", daemon=True)
    thread.start()
    try:
        assert wait_until(lambda: any("vehicle parameters logged" in line for line in lines), 60), lines
    finally:
        c.stop()
        thread.join(10)
        recorder.close()
        proxy.stop()
        emulator.stop()
    log = open_log(recorder.path)
    (record,) = [m.json() for m in log.iter_messages(["/vehicle/params"])]
    expected = Emulator(EmulatorConfig(seed=1)).params.as_dict()  # the same vehicle, in process
    assert set(record["params"]) == set(expected)
    assert record["params"] == pytest.approx(expected, rel=1e-6)  # PARAM_VALUE carries float32
    assert set(record["types"]) == set(expected)
    # The loss was real and the gaps were read again by index (not just a repeated list request).
    assert proxy.stats.down.dropped > 0 and proxy.stats.up.dropped > 0
    asked = [d for _, _, d in log.mavlink_messages(["PARAM_REQUEST_READ"], direction="out")]
    assert asked and all(d["param_index"] >= 0 for d in asked)
