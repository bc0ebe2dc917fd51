"""What the companion answers a ground station's command to its component 191 (pure).

MAV_CMD_USER_1 is a new goal (param5 lat, param6 lon in degrees, param7 depth in metres positive
down, NaN = the mission's cruise depth; COMMAND_INT: x/y in degE7, z); MAV_CMD_USER_2 aborts and
holds position; anything else is MAV_RESULT_UNSUPPORTED. :func:`answer` decides from what the run
loop knows (a mission loaded, a flight running, why the planner would refuse a goal) and returns
a :class:`Reply`: the COMMAND_ACK result, the line to say, and what to do. The run loop does it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

from companion.mavlink.link import mavlink

Goal = tuple[float, float, float]  # lat deg, lon deg, depth m (positive down; NaN: cruise depth)


@dataclass(frozen=True, kw_only=True)
class Reply:
    """``result``: MAV_RESULT for the ACK; ``text``/``level``: said on stderr, in the log and as
    STATUSTEXT; ``fly``: plan and fly this goal (depth None: the cruise depth); ``abort``: stop
    the running flight and hold position."""

    result: int
    text: str = ""
    level: str = "info"
    fly: tuple[float, float, float | None] | None = None
    abort: bool = False


def goal_of(msg: Any) -> Goal:
    """(lat, lon, depth) of a USER_1 COMMAND_LONG or COMMAND_INT."""
    if msg.get_type() == "COMMAND_INT":
        return msg.x / 1e7, msg.y / 1e7, float(msg.z)
    return float(msg.param5), float(msg.param6), float(msg.param7)


def answer(command: int, goal: Goal, *, refusal: Callable[[float, float, float], str | None] | None,
           flying: bool) -> Reply:
    """The reply to ``command``; ``refusal`` is the planner's ``goal_refusal`` (None: no mission
    loaded), ``flying``: a flight (not a hold) is running."""
    if command == mavlink.MAV_CMD_USER_1:
        lat, lon, depth = goal
        if refusal is None:
            return Reply(result=mavlink.MAV_RESULT_DENIED, level="warning",
                         text="USER_1 goal refused: no mission/map loaded (start with --mission FILE)")
        why = refusal(lat, lon, depth)  # a bad goal is refused whatever is running
        if why is not None:
            return Reply(result=mavlink.MAV_RESULT_DENIED, text=f"USER_1 goal refused: {why}", level="warning")
        if flying:
            return Reply(result=mavlink.MAV_RESULT_TEMPORARILY_REJECTED, level="warning",
                         text="USER_1 goal refused: a mission is running (send USER_2 to abort first)")
        return Reply(result=mavlink.MAV_RESULT_ACCEPTED, text=f"USER_1 goal {lat:.7f},{lon:.7f} depth {depth:g} m: "
                     "planning", fly=(lat, lon, None if not math.isfinite(depth) else depth))
    if command == mavlink.MAV_CMD_USER_2:
        return Reply(result=mavlink.MAV_RESULT_ACCEPTED, abort=flying,
                     text="USER_2 abort: holding position" if flying else "USER_2 abort: nothing running")
    return Reply(result=mavlink.MAV_RESULT_UNSUPPORTED)
