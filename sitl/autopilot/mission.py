"""The mission: stored items and a sequencer that knows no vehicle (as ArduPilot's AP_Mission).

Items are kept in MISSION_ITEM_INT form: ``x``/``y`` are latitude/longitude in degE7 for global
frames, ``z`` is altitude in metres (up positive, so negative under water). Index 0 is home.
The vehicle passes ``start`` (begin executing an item) and ``verify`` (is it complete?) callbacks;
the sequencer reports reached items and the end of the mission through two more callbacks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable

from sitl.autopilot import mav_numbers as mav

# Commands the emulated Sub executes (NAV, DO) and the ones it stores but skips.
NAV_COMMANDS = {
    mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_LOITER_UNLIM, mav.MAV_CMD_NAV_LOITER_TURNS,
    mav.MAV_CMD_NAV_LOITER_TIME, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, mav.MAV_CMD_NAV_LAND,
    mav.MAV_CMD_NAV_GUIDED_ENABLE, mav.MAV_CMD_NAV_DELAY,
}
# Items whose param4 is a yaw angle, where MAVLink allows NaN ("keep the current yaw behaviour").
YAW_PARAM4 = {mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_LOITER_UNLIM, mav.MAV_CMD_NAV_LOITER_TIME,
              mav.MAV_CMD_NAV_LAND, mav.MAV_CMD_NAV_LOITER_TURNS}
# Frames whose x/y are latitude/longitude and whose z is an altitude.
GLOBAL_FRAMES = {
    mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_FRAME_GLOBAL_INT,
    mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mav.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
}
ACCEPTED_FRAMES = GLOBAL_FRAMES | {mav.MAV_FRAME_MISSION}
KNOWN_COMMANDS = mav.KNOWN_COMMANDS


@dataclass(frozen=True, kw_only=True)
class MissionItem:
    """One stored item (MISSION_ITEM_INT fields; ``x``/``y`` degE7 in global frames, ``z`` metres up)."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0

    @property
    def lat_deg(self) -> float:
        return self.x * 1e-7

    @property
    def lon_deg(self) -> float:
        return self.y * 1e-7


#: Largest altitude magnitude (m) an ArduPilot Location holds (AP_Common/Location.h): AP_Mission
#: refuses an item at or beyond it with MAV_MISSION_INVALID_PARAM7; anything smaller is stored, and a
#: depth the vehicle cannot reach ends at the seabed (ArduSub sets no depth bound of its own).
LOCATION_ALT_MAX_M = 83000.0


def validate_item(item: MissionItem) -> int:
    """MAV_MISSION_RESULT for storing ``item`` (MAV_MISSION_ACCEPTED when it is fine)."""
    if item.command not in KNOWN_COMMANDS:
        return mav.MAV_MISSION_UNSUPPORTED
    if item.frame not in ACCEPTED_FRAMES and item.command in NAV_COMMANDS:
        return mav.MAV_MISSION_UNSUPPORTED_FRAME
    params = (item.param1, item.param2, item.param3, item.param4)
    errors = (mav.MAV_MISSION_INVALID_PARAM1, mav.MAV_MISSION_INVALID_PARAM2,
              mav.MAV_MISSION_INVALID_PARAM3, mav.MAV_MISSION_INVALID_PARAM4)
    for i, (value, code) in enumerate(zip(params, errors)):
        if math.isnan(value):
            if i == 3 and item.command in YAW_PARAM4:
                continue
            return code
        if math.isinf(value):
            return code
    if item.command in (mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_LOITER_TIME):
        if item.param1 < 0 or item.param1 > 65535:
            return mav.MAV_MISSION_INVALID_PARAM1
    if item.command == mav.MAV_CMD_NAV_WAYPOINT and item.param2 < 0:
        return mav.MAV_MISSION_INVALID_PARAM2
    if item.frame in GLOBAL_FRAMES:
        if not (-900_000_000 <= item.x <= 900_000_000):
            return mav.MAV_MISSION_INVALID_PARAM5_X
        if not (-1_800_000_000 <= item.y <= 1_800_000_000):
            return mav.MAV_MISSION_INVALID_PARAM6_Y
    if (item.frame in GLOBAL_FRAMES or item.command in NAV_COMMANDS) and not abs(item.z) < LOCATION_ALT_MAX_M:
        return mav.MAV_MISSION_INVALID_PARAM7  # NaN, inf, or more than a Location holds (AP_Mission)
    return mav.MAV_MISSION_ACCEPTED


class MissionSequencer:
    """Runs the stored items from ``current_seq`` on: DO items run at once, NAV items until verified.

    ``start(item) -> None`` begins an item, ``verify(item) -> bool`` says it is complete,
    ``reached(seq)`` is called for each completed item and ``finished()`` after the last one.
    DO_JUMP is handled here (param1 target, param2 repeats, -1 = forever), as AP_Mission does.
    """

    def __init__(self, *, start: Callable[[MissionItem], None], verify: Callable[[MissionItem], bool],
                 reached: Callable[[int], None], finished: Callable[[], None]) -> None:
        self._start = start
        self._verify = verify
        self._reached = reached
        self._finished = finished
        self.items: list[MissionItem] = []
        self.current_seq = 0
        self.running = False
        self.complete = False
        self._jumps_done: dict[int, int] = {}
        self._active: MissionItem | None = None

    # -- storage ----------------------------------------------------------------------------
    def replace_items(self, items: list[MissionItem]) -> None:
        """Store a whole new mission (index 0 = home); a running mission restarts at item 1."""
        self.items = [replace(it, seq=i) for i, it in enumerate(items)]
        self.current_seq = 1 if len(self.items) > 1 else 0
        self._active = None
        self._jumps_done.clear()
        self.complete = False
        if self.running:
            if len(self.items) > 1:
                self._begin(self.current_seq)
            else:
                self._end()

    def set_home(self, home: MissionItem) -> None:
        if self.items:
            self.items[0] = replace(home, seq=0)
        else:
            self.items = [replace(home, seq=0)]

    @property
    def count(self) -> int:
        return len(self.items)

    def has_commands(self) -> bool:
        return len(self.items) > 1

    def set_current(self, seq: int) -> bool:
        if not (0 <= seq < len(self.items)):
            return False
        self.current_seq = max(seq, 1) if len(self.items) > 1 else 0
        self.complete = False
        if self.running:
            self._begin(self.current_seq)
        return True

    # -- running ----------------------------------------------------------------------------
    def start_mission(self, *, restart: bool) -> bool:
        """Start (or resume) the mission; False when there are no commands."""
        if not self.has_commands():
            return False
        if restart or self.complete or self.current_seq < 1:
            self.current_seq = 1
            self._jumps_done.clear()
        self.complete = False
        self.running = True
        self._begin(self.current_seq)
        return True

    def stop(self) -> None:
        self.running = False
        self._active = None

    def _begin(self, seq: int) -> None:
        # Skip through DO items (and jumps) until a NAV item is active or the mission ends.
        guard = 0
        while self.running and guard < 4 * max(len(self.items), 1) + 16:
            guard += 1
            if seq >= len(self.items):
                self._end()
                return
            item = self.items[seq]
            if item.command == mav.MAV_CMD_DO_JUMP:
                target = int(item.param1)
                repeats = int(item.param2)
                done = self._jumps_done.get(seq, 0)
                if 1 <= target < len(self.items) and (repeats < 0 or done < repeats):
                    self._jumps_done[seq] = done + 1
                    seq = target
                else:
                    seq += 1
                continue
            self.current_seq = seq
            self._active = item
            self._start(item)
            if item.command in NAV_COMMANDS:
                return
            # DO / CONDITION items complete immediately in this emulator.
            self._reached(seq)
            seq += 1
        if self.running:
            self._end()

    def _end(self) -> None:
        self.running = False
        self.complete = True
        self._active = None
        self._finished()

    def update(self) -> None:
        """Verify the active NAV item; advance when it is complete."""
        if not self.running or self._active is None:
            return
        item = self._active
        if self._verify(item):
            self._reached(item.seq)
            self._begin(item.seq + 1)
