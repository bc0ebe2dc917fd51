"""In-process fuzzing of both programs' MAVLink edges: the frame parser (every link), the
companion's router and command handling, and the emulator's message handlers.

Frames come from a seeded corpus of *well-formed* frames of the messages the handlers act on
(commands, setpoints, mission items, parameters, pilot input, SETUP_SIGNING ...) whose fields are
drawn from edge values (NaN, +-inf, 0, +-1, extremes of the type, random), from random system,
component and target ids, and from random other messages; each frame is then sent as is or
mutated (bit flips, truncation, extra bytes, random bytes, two frames glued together).

A run fails (``FuzzReport.crashes``) when any handler raises, when a reply cannot be encoded, or
when NaN/inf reaches the emulator's guided targets, mission or physics state. Time is the
emulator's own (one control step every ``step_every`` frames), so timeouts and failsafes run too.
"""

from __future__ import annotations

import math
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from companion.mavlink.link import memory_pair, mavlink
from companion.mavlink.ports import free_udp_port

M = mavlink

#: The messages the two programs act on (weighted in the corpus), then any other message.
HANDLED = ("COMMAND_LONG", "COMMAND_INT", "SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT",
           "SET_ATTITUDE_TARGET", "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_LIST",
           "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT", "MISSION_ACK",
           "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET", "MANUAL_CONTROL", "RC_CHANNELS_OVERRIDE",
           "HEARTBEAT", "SET_MODE", "REQUEST_DATA_STREAM", "SET_GPS_GLOBAL_ORIGIN", "TIMESYNC", "SETUP_SIGNING",
           "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "ATTITUDE", "MISSION_CURRENT", "MISSION_ITEM_REACHED",
           "STATUSTEXT", "GPS_GLOBAL_ORIGIN", "PARAM_VALUE", "COMMAND_ACK", "AUTOPILOT_VERSION_REQUEST")
COMMANDS = (M.MAV_CMD_USER_1, M.MAV_CMD_USER_2, M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_DO_SET_MODE,
            M.MAV_CMD_MISSION_START, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAV_CMD_GET_MESSAGE_INTERVAL,
            M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, M.MAV_CMD_DO_SET_HOME,
            M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_LOITER_UNLIM,
            M.MAV_CMD_DO_SET_MISSION_CURRENT, M.MAV_CMD_CONDITION_YAW, M.MAV_CMD_NAV_WAYPOINT, 0, 65535)
_INT_RANGES = {"uint8_t": (0, 255), "int8_t": (-128, 127), "uint16_t": (0, 65535), "int16_t": (-32768, 32767),
               "uint32_t": (0, 2**32 - 1), "int32_t": (-2**31, 2**31 - 1), "uint64_t": (0, 2**64 - 1),
               "int64_t": (-2**63, 2**63 - 1)}
_FLOATS = (0.0, 1.0, -1.0, math.nan, math.inf, -math.inf, 1e30, -1e30, 3.4e38, 1e-40, 0.5, 1500.0)
_BY_NAME = {cls.msgname: cls for cls in M.mavlink_map.values()}


@dataclass
class FuzzReport:
    """Outcome of :func:`fuzz`. ``crashes`` must stay empty."""

    frames: int = 0
    delivered: dict[str, int] = field(default_factory=dict)  # frames that reached the handlers, per program
    rejected: dict[str, int] = field(default_factory=dict)   # the programs' own malformed-input counters
    bad_crc: dict[str, int] = field(default_factory=dict)
    crashes: list[str] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def frames_per_s(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0


def _value(rng: np.random.Generator, ftype: str, name: str, n: int) -> Any:
    if n:  # arrays
        if ftype == "char":
            return bytes(rng.integers(0, 256, int(rng.integers(0, n + 1))).astype(np.uint8))
        return [_value(rng, ftype, name, 0) for _ in range(n)]
    if ftype in ("float", "double"):
        r = rng.random()
        return _FLOATS[int(rng.integers(len(_FLOATS)))] if r < 0.6 else float(rng.normal(0, 100))
    if ftype == "char":
        return bytes([int(rng.integers(0, 256))])
    lo, hi = _INT_RANGES.get(ftype, (0, 255))
    if name in ("target_system",):
        return int(rng.choice([0, 1, 1, 1, 2, 255]))
    if name in ("target_component",):
        return int(rng.choice([0, 1, 1, 191, 191, 190, 255]))
    if name == "command":
        return int(COMMANDS[int(rng.integers(len(COMMANDS)))])
    if name == "type_mask":  # mostly the accepted setpoint masks (position, velocity, both; yaw kept or not)
        return int(rng.choice([0b110111111000, 0b110111000111, 0b110111000000, 0b100111111000, 0b010111000111,
                               0b0000111111000, 64, 0, int(rng.integers(0, 65536))]))
    if name in ("coordinate_frame", "frame"):
        return int(rng.choice([1, 7, 8, 9, 12, 0, 3, 5, 6, 10, 2, int(rng.integers(0, 256))]))
    if name == "mission_type":
        return int(rng.choice([0, 0, 0, 0, 1, 2, 255]))
    if name == "seq":
        return int(rng.choice([1, 1, 1, 0, 2, 3, 65535]))
    if name == "count":
        return int(rng.choice([0, 1, 3, 5, 725, 65535]))
    r = rng.random()
    if r < 0.3:
        return int(rng.choice([lo, hi, 0, 1]))
    return int(rng.integers(lo, hi, endpoint=True, dtype=np.uint64 if lo >= 0 else np.int64))


def random_message(rng: np.random.Generator):
    """One message with edge-valued fields; mostly the handled types, sometimes any type."""
    if rng.random() < 0.85:
        cls = _BY_NAME[HANDLED[int(rng.integers(len(HANDLED)))]]
    else:
        cls = list(M.mavlink_map.values())[int(rng.integers(len(M.mavlink_map)))]
    values = [_value(rng, t, n, L) for n, t, L in zip(cls.fieldnames, cls.fieldtypes, cls.array_lengths)]
    return cls(*values)


def frame_corpus(rng: np.random.Generator, n: int) -> list[bytes]:
    """``n`` well-formed frames (MAVLink 2 mostly, some MAVLink 1) from random sources."""
    out: list[bytes] = []
    encoders = {}
    while len(out) < n:
        msg = random_message(rng)
        src = (int(rng.choice([255, 255, 255, 1, 254, 7])), int(rng.choice([190, 1, 0, 191, 250])))
        mav = encoders.get(src)
        if mav is None:
            mav = encoders[src] = M.MAVLink(None, *src)
        try:
            raw = bytes(msg.pack(mav, force_mavlink1=bool(rng.random() < 0.05) and msg.id < 256))
        except Exception:  # a value the wire type cannot carry (e.g. huge float to int field)
            continue
        mav.seq = (mav.seq + 1) % 256
        out.append(raw)
    return out


def mutate(rng: np.random.Generator, frame: bytes, other: bytes) -> bytes:
    """``frame`` unchanged (half the time) or damaged in one of several ways."""
    r = rng.random()
    if r < 0.5:
        return frame
    b = bytearray(frame)
    if r < 0.65:  # bit flips
        for _ in range(int(rng.integers(1, 4))):
            i = int(rng.integers(len(b)))
            b[i] ^= 1 << int(rng.integers(8))
        return bytes(b)
    if r < 0.75:  # truncated
        return bytes(b[: int(rng.integers(0, len(b)))])
    if r < 0.82:  # trailing garbage
        return bytes(b) + bytes(rng.integers(0, 256, int(rng.integers(1, 40))).astype(np.uint8))
    if r < 0.9:  # random bytes, sometimes starting with a magic byte
        junk = bytearray(rng.integers(0, 256, int(rng.integers(1, 300))).astype(np.uint8))
        if rng.random() < 0.5:
            junk[0] = 0xFD if rng.random() < 0.7 else 0xFE
        return bytes(junk)
    if r < 0.95:  # wrong length byte
        b[1] = int(rng.integers(256))
        return bytes(b)
    return bytes(b) + other  # two frames in one datagram


class _EmulatorTarget:
    """The emulator's MAVLink edge in process (the server's link and handlers, no socket traffic)."""

    def __init__(self, mission: str | None, seed: int) -> None:
        from sitl.emulator import Emulator, EmulatorConfig
        from sitl.server import ServerConfig, UdpServer

        self.emu = Emulator(EmulatorConfig(seed=seed, mission_file=Path(mission) if mission else None))
        self.server = UdpServer(self.emu, ServerConfig(listen=("127.0.0.1", 0)))
        self.link = self.server.link
        self._gcs = M.MAVLink(None, 255, 190)

    def _as_gcs(self, msg):
        raw = bytes(msg.pack(self._gcs))
        return M.MAVLink(None).parse_buffer(raw)[0]

    def feed(self, data: bytes, report: FuzzReport) -> None:
        for _, msg, _, _ in self.link.ingest(data):
            report.delivered["emulator"] = report.delivered.get("emulator", 0) + 1
            try:
                if msg.get_type() == "SETUP_SIGNING":
                    replies = self.server._setup_signing(msg)
                else:
                    replies = self.emu.handle(msg)
                for reply in replies:
                    self.link.pack(reply)
            except Exception:
                report.crashes.append(f"emulator {msg.get_type()}: {traceback.format_exc(limit=3)}")

    def step(self, report: FuzzReport) -> None:
        try:
            # Open an upload from the corpus's usual GCS (255/190) so fuzzed items with seq 0..3 are judged,
            # and go back to armed GUIDED, the state in which setpoints are acted on.
            self.emu.handle(self._as_gcs(M.MAVLink_mission_count_message(1, 1, 4, 0)))
            self.emu.handle(self._as_gcs(M.MAVLink_mission_item_int_message(1, 1, 0, 0, 16, 0, 1, 0, 0, 0, 0, 0, 0, 0,
                                                                             0)))  # home: next is seq 1
            self.emu.handle(self._as_gcs(M.MAVLink_command_long_message(
                1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 2989, 0, 0, 0, 0, 0)))
            self.emu.handle(self._as_gcs(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0,
                                                                         0, 0)))
            for reply in self.emu.step():
                self.link.pack(reply)
        except Exception:
            report.crashes.append(f"emulator step: {traceback.format_exc(limit=3)}")
        self.check(report)

    def check(self, report: FuzzReport) -> None:
        """NaN/inf must never reach guided targets, stored mission items or the physics state."""
        ap = self.emu.ap
        g = ap.guided
        named = {"guided." + k: getattr(g, k) for k in ("north_m", "east_m", "depth_m", "vn_m_s", "ve_m_s", "vd_m_s",
                                                         "thrust", "roll_rad", "pitch_rad", "yaw_rad", "yaw_rate_rad_s",
                                                         "althold_depth_m")}
        for it in ap.mission.items:  # param4 NaN = "keep yaw" is legal
            named.update({f"item{it.seq}.{k}": getattr(it, k) for k in ("param1", "param2", "param3", "z")})
        named.update({f"sim.eta{i}": float(v) for i, v in enumerate(self.emu.sim.eta)})
        named.update({f"sim.nu{i}": float(v) for i, v in enumerate(self.emu.sim.nu)})
        bad = {k: v for k, v in named.items() if v is not None and not math.isfinite(float(v))}
        if bad:
            report.crashes.append(f"emulator state not finite: {bad}")

    def counters(self) -> dict[str, int]:
        return {**self.emu.link.rejected, "mission_items": self.emu.link.missions.rejected_items}

    def close(self) -> None:
        self.server.close()


class _CompanionTarget:
    """The companion's router and own-component command handling in process (links to nobody)."""

    def __init__(self, mission: str | None) -> None:
        from companion.runtime import Companion, CompanionConfig

        # Real UDP links to ports nobody listens on: replies and forwards go nowhere, cheaply.
        self.companion = Companion(CompanionConfig(master=f"udpout:127.0.0.1:{free_udp_port()}",
                                                   gcs=(f"udpout:127.0.0.1:{free_udp_port()}",), mission=mission),
                                   log=lambda text: None)
        self.router = self.companion.router
        self.sides = [self.router.master, *self.router.gcs_links]

    def feed(self, data: bytes, report: FuzzReport, side: int) -> None:
        link = self.sides[side % len(self.sides)]
        for frame in link.ingest(data):
            report.delivered["companion"] = report.delivered.get("companion", 0) + 1
            try:
                self.router.route_frame(*frame)
            except Exception:
                report.crashes.append(f"companion {frame[1].get_type()}: {traceback.format_exc(limit=3)}")

    def tick(self, report: FuzzReport) -> None:
        try:
            self.companion.tick(time.monotonic())
        except Exception:
            report.crashes.append(f"companion tick: {traceback.format_exc(limit=3)}")

    def counters(self) -> dict[str, int]:
        return {"refused_commands": self.router.refused_commands}

    def close(self) -> None:
        self.companion.stop()
        ex = getattr(self.companion, "_executor", None)
        if ex is not None:
            ex.join(5.0)
        self.router.close()


def fuzz(n_frames: int, *, seed: int = 0, corpus_size: int = 4000, mission: str | None = None,
         step_every: int = 200, programs: tuple[str, ...] = ("parser", "emulator", "companion")) -> FuzzReport:
    """Feed ``n_frames`` (mutated) frames to each program's edge; see the module docstring."""
    rng = np.random.default_rng(seed)
    corpus = frame_corpus(rng, corpus_size)
    report = FuzzReport()
    emulator = _EmulatorTarget(mission, seed) if "emulator" in programs else None
    companion = _CompanionTarget(mission) if "companion" in programs else None
    parser_a, parser_b = memory_pair("fuzz-a", "fuzz-b") if "parser" in programs else (None, None)
    picks = rng.integers(0, len(corpus), size=(n_frames, 2))
    t0 = time.perf_counter()
    try:
        for i in range(n_frames):
            data = mutate(rng, corpus[picks[i, 0]], corpus[picks[i, 1]])
            if parser_b is not None:
                try:
                    for _, msg, raw, _ in parser_b.ingest(data):
                        report.delivered["parser"] = report.delivered.get("parser", 0) + 1
                        if msg.get_type() != "BAD_DATA" and not raw:
                            report.crashes.append("parser delivered an empty frame")
                except Exception:
                    report.crashes.append(f"parser: {traceback.format_exc(limit=3)}")
            if emulator is not None:
                emulator.feed(data, report)
                if i % step_every == step_every - 1:
                    emulator.step(report)
            if companion is not None:
                companion.feed(data, report, i)
                if i % step_every == step_every - 1:
                    companion.tick(report)
            if len(report.crashes) > 20:
                break
        report.frames = i + 1 if n_frames else 0
    finally:
        report.seconds = time.perf_counter() - t0
        if emulator is not None:
            emulator.check(report)
            report.rejected.update({f"emulator {k}": v for k, v in emulator.counters().items()})
            report.bad_crc["emulator"] = emulator.link.counters.bad_crc
            emulator.close()
        if companion is not None:
            report.rejected.update({f"companion {k}": v for k, v in companion.counters().items()})
            report.bad_crc["companion"] = sum(link.counters.bad_crc for link in companion.sides)
            companion.close()
        if parser_b is not None:
            report.bad_crc["parser"] = parser_b.counters.bad_crc
            parser_a.close()
            parser_b.close()
    return report
