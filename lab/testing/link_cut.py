"""Link cuts between real programs on loopback: the companion's autopilot link or a ground
station's link blacked out for a while mid-mission (for tests and ``companion bench reliability``).

Topology (127.0.0.1 UDP only)::

    GCS (pymavlink, system 255) --[gcs proxy]--> companion (in process, a thread) --[autopilot proxy]--> emulator
                                                                                   emulator --out--> witness

Both proxies are :class:`~lab.testing.faults.FaultProxy`; a cut is ``drop=1`` both ways for
``cut_s``. The witness listens to the emulator's ``--out`` stream, which no cut touches, so the
autopilot's own words and mode/arming changes during a cut (a failsafe acting) are known and
reported even though the companion could not hear them.

Time: the emulator runs ``speedup`` times faster than real time, and the companion is given a
clock that runs as fast (``scaled_clock``), so its heartbeat timeout, setpoint rate and every
``*_s`` here (the cut, the flight before it) are seconds of vehicle time, as on a real vehicle.
The test GCS beats at 1 Hz of vehicle time (``speedup`` Hz of wall clock).
"""

from __future__ import annotations

import os
import socket
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from companion.errors import ParameterError
from companion.mission.shipped import resolve_mission
from lab.errors import HarnessError
from lab.testing.faults import FaultProxy, Faults
from lab.testing.wait import wait_until

DEFAULT_MISSION = str(resolve_mission("scene-2"))  # the packaged copy once installed
BLACKOUT = Faults(drop=1.0)
CLEAR = Faults()
_HEARTBEAT, _STATUSTEXT = 0, 253


def scaled_clock(speedup: float) -> Callable[[], float]:
    """A monotonic clock (s) running ``speedup`` times faster than the wall clock."""
    t0 = time.monotonic()
    return lambda: (time.monotonic() - t0) * speedup


class Witness:
    """The emulator's ``--out`` stream on a free loopback port: its STATUSTEXTs and mode/arming
    changes, stamped with seconds of the given clock. Decodes only HEARTBEAT and STATUSTEXT."""

    def __init__(self, clock: Callable[[], float]) -> None:
        from pymavlink.dialects.v20 import ardupilotmega as mavlink

        self._mav = mavlink.MAVLink(None)
        self._mav.robust_parsing = True
        self.clock = clock
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.events: list[tuple[float, str]] = []
        self._mode: tuple[int, bool] | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="witness", daemon=True)
        self._thread.start()

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def _loop(self) -> None:
        from companion.vehicle_state import mode_name

        while not self._stop.is_set():
            try:
                data = self.sock.recv(65535)
            except (socket.timeout, OSError):
                continue
            # One frame per datagram (the emulator sends them so): skip all but two message ids unparsed.
            if len(data) < 10 or data[0] != 0xFD or int.from_bytes(data[7:10], "little") not in (_HEARTBEAT, _STATUSTEXT):
                continue
            try:
                msgs = self._mav.parse_buffer(data) or []
            except Exception:  # noqa: BLE001 - a witness never stops on a bad frame
                continue
            for m in msgs:
                if m.get_srcComponent() != 1:
                    continue
                if m.get_type() == "STATUSTEXT":
                    self.events.append((self.clock(), f"autopilot said {m.text!r}"))
                elif m.get_type() == "HEARTBEAT":
                    now = (int(m.custom_mode), bool(m.base_mode & 128))
                    if self._mode is not None and now != self._mode:
                        self.events.append((self.clock(), f"{mode_name(now[0])}, {'armed' if now[1] else 'disarmed'}"))
                    self._mode = now

    def between(self, t0: float, t1: float) -> list[str]:
        return [text for t, text in self.events if t0 <= t <= t1]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self.sock.close()


class TestGcs:
    """A ground station (pymavlink, ``sysid``) on ``conn``: collects the companion's STATUSTEXTs and,
    with ``heartbeat``, beats every ``1/speedup`` s of wall clock (1 Hz of vehicle time)."""

    def __init__(self, conn: str, *, sysid: int = 255, heartbeat: bool = True, speedup: float = 1.0) -> None:
        from pymavlink import mavutil

        self.conn = mavutil.mavlink_connection(conn, source_system=sysid, source_component=190)
        self.heartbeat = heartbeat
        self.period_s = 1.0 / speedup
        self.texts: list[str] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="test-gcs", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        from pymavlink import mavutil

        m_ = mavutil.mavlink
        last = 0.0
        while not self._stop.is_set():
            if self.heartbeat and time.monotonic() - last >= self.period_s:
                try:
                    self.conn.mav.heartbeat_send(m_.MAV_TYPE_GCS, m_.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                except OSError:
                    pass
                last = time.monotonic()
            try:
                m = self.conn.recv_match(type="STATUSTEXT", blocking=True, timeout=0.02)
            except OSError:
                m = None
            if m is not None and m.get_srcComponent() == 191:
                self.texts.append(m.text)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self.conn.close()


@dataclass
class CutResult:
    """What happened around one cut. Times are vehicle seconds (the companion's scaled clock)."""

    scenario: str
    execute: str
    cut_s: float
    speedup: float
    code: int | None = None                     # Companion.run()'s exit code (None: still running at the end)
    report: Any = None                          # the MissionReport (None: none)
    lines: list[str] = field(default_factory=list)         # the companion's log lines
    gcs_texts: list[str] = field(default_factory=list)     # STATUSTEXTs the GCS got from the companion
    autopilot_during_cut: list[str] = field(default_factory=list)  # the witness, from cut start to recovery + 2 s
    noticed_after_s: float | None = None        # cut start -> the companion's "heartbeat lost"
    sent_while_lost: int = 0                    # setpoints + overrides sent while the watchdog said lost
    frames_to_autopilot_during_cut: int = 0          # the companion's frames to the autopilot during a GCS cut
    summary: dict = field(default_factory=dict)  # the emulator's
    proxy: Any = None                           # ProxyStats of the cut link
    log_path: Path | None = None
    cut_utc_ns: tuple[int, int] = (0, 0)       # the cut in log time (UTC ns)

    @property
    def completed(self) -> bool:
        return self.report is not None and self.report.success

    def said(self, text: str) -> bool:
        return any(text in line for line in self.lines)


def _params_file(params: dict[str, float] | None, tmp: Path) -> tuple[str, ...]:
    if not params:
        return ()
    p = tmp / "cut.parm"
    p.write_text("".join(f"{k} {v}\n" for k, v in params.items()), encoding="ascii")
    return ("--params", str(p))


def run_cut(link: str = "autopilot", execute: str = "auto", *, cut_s: float = 5.0, speedup: float = 5.0,
            mission: str = DEFAULT_MISSION, on_link_loss: str = "resume", params: dict[str, float] | None = None,
            gcs_heartbeat: bool = False, fly_before_s: float = 8.0, seed: int = 1, log_dir: str | None = None,
            wall_timeout_s: float = 180.0) -> CutResult:
    """Fly ``mission`` with ``execute``; after ``fly_before_s`` of flight black out ``link``
    ("autopilot": companion <-> emulator; "gcs": GCS <-> companion) for ``cut_s``, then let the
    mission end (bounded by ``wall_timeout_s``). ``params`` go to the emulator (``--params``)."""
    from companion.mavlink.ports import free_udp_port
    from companion.runtime import Companion, CompanionConfig
    from lab.launch import EmulatorProcess

    if link not in ("autopilot", "gcs"):
        raise ParameterError(f"link must be 'autopilot' or 'gcs', got {link!r}")
    result = CutResult(scenario=f"{link} link cut", execute=execute, cut_s=cut_s, speedup=speedup)
    clock = scaled_clock(speedup)
    tmp = Path(tempfile.mkdtemp(prefix="link-cut-"))
    witness = Witness(clock)
    emulator = EmulatorProcess("--mission", mission, "--seed", str(seed), "--out", f"127.0.0.1:{witness.port}",
                               *_params_file(params, tmp), port=free_udp_port(), speedup=f"{speedup:g}")
    proxies: list[FaultProxy] = []
    gcs: TestGcs | None = None
    recorder = None
    thread: threading.Thread | None = None
    companion = None
    try:
        ap_proxy = FaultProxy(("127.0.0.1", emulator.port), seed=seed).start()
        proxies.append(ap_proxy)
        gcs_port = free_udp_port()
        if link == "gcs":
            gcs_proxy = FaultProxy(("127.0.0.1", gcs_port), seed=seed + 1).start()
            proxies.append(gcs_proxy)
            gcs_links = dict(gcs=(), gcs_listen=(f"udpin:127.0.0.1:{gcs_port}",))
            gcs = TestGcs(f"udpout:127.0.0.1:{gcs_proxy.address[1]}", heartbeat=True, speedup=speedup)
        else:
            gcs_links = dict(gcs=(f"udpout:127.0.0.1:{gcs_port}",), gcs_listen=())
            gcs = TestGcs(f"udpin:127.0.0.1:{gcs_port}", heartbeat=gcs_heartbeat, speedup=speedup)
        cut_proxy = proxies[-1]
        if log_dir is not None:
            from companion.recording.recorder import Recorder

            recorder = Recorder(log_dir, name=f"cut-{link}-{execute}")
            result.log_path = recorder.path
        config = CompanionConfig(master=f"udpout:127.0.0.1:{ap_proxy.address[1]}", mission=mission, execute=execute,
                                 once=True, on_link_loss=on_link_loss, mission_timeout_s=300.0,
                                 connect_timeout_s=60.0, **gcs_links)
        companion = Companion(config, clock=clock, log=result.lines.append, recorder=recorder)
        c = companion
        thread = threading.Thread(target=lambda: setattr(result, "code", c.run()), name="companion", daemon=True)
        thread.start()

        def flown_s() -> float:
            ex = c.executor
            if ex is None or getattr(ex, "started_boot_ms", None) is None or not c.state.armed:
                return 0.0
            return (c.state.time_boot_ms - ex.started_boot_ms) / 1000.0

        if not wait_until(lambda: flown_s() >= fly_before_s or not thread.is_alive(), wall_timeout_s):
            raise HarnessError(f"the mission did not fly {fly_before_s:g} s: " + " | ".join(result.lines[-5:]))
        if not thread.is_alive():
            raise HarnessError("the companion ended before the cut: " + " | ".join(result.lines[-5:]))
        frames_out0 = c.router.master.counters.frames_out
        t_cut, utc0 = clock(), time.time_ns()
        cut_proxy.set_faults(up=BLACKOUT, down=BLACKOUT)
        sent_at_loss = None
        while clock() - t_cut < cut_s:  # the cut lasts cut_s of vehicle time
            if sent_at_loss is None and not c.monitor.alive:
                result.noticed_after_s = clock() - t_cut
                sent_at_loss = c.setpoints_sent + c.overrides_sent
            time.sleep(0.005)
        if sent_at_loss is not None:
            result.sent_while_lost = c.setpoints_sent + c.overrides_sent - sent_at_loss
        result.frames_to_autopilot_during_cut = c.router.master.counters.frames_out - frames_out0
        cut_proxy.set_faults(up=CLEAR, down=CLEAR)
        t_back = clock()
        result.cut_utc_ns = (utc0, time.time_ns())
        thread.join(wall_timeout_s)
        result.autopilot_during_cut = witness.between(t_cut, t_back + 2.0)
    finally:
        if companion is not None and thread is not None and thread.is_alive():
            companion.stop()
            thread.join(10)
        if companion is not None and companion.reports:
            result.report = companion.reports[-1]
        if recorder is not None:
            recorder.close()
        if gcs is not None:
            result.gcs_texts = list(gcs.texts)
            gcs.close()
        summary = emulator.stop()
        result.summary = dict(summary) if summary else {}
        for p in proxies:
            p.stop()
        result.proxy = proxies[-1].stats if proxies else None
        witness.close()
        for f in tmp.iterdir():
            f.unlink()
        os.rmdir(tmp)
    return result
