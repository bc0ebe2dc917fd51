"""What the autopilot core has to tell the ground station, as plain records.

The core appends these to its :class:`EventSink`; the MAVLink interface drains the sink and builds
the messages (STATUSTEXT, HOME_POSITION, GPS_GLOBAL_ORIGIN, MISSION_ITEM_REACHED). Each record
carries the values of its moment, so a message built later still says what was true then.
Angles are not used here; positions are degrees, metres (altitude up), local NED metres.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class StatusText:
    """A text for the operator; ``severity`` is a MAV_SEVERITY (0 emergency .. 7 debug)."""

    severity: int
    text: str


@dataclass(frozen=True, slots=True, kw_only=True)
class HomeChanged:
    """Home was set: geodetic position and its local NED offset from the EKF origin, at ``time_s``."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    ned_m: tuple[float, float, float]
    time_s: float


@dataclass(frozen=True, slots=True, kw_only=True)
class OriginSet:
    """The EKF origin was set (once per boot), at ``time_s``."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    time_s: float


@dataclass(frozen=True, slots=True)
class MissionItemReached:
    """Mission item ``seq`` completed."""

    seq: int


Event = StatusText | HomeChanged | OriginSet | MissionItemReached


class EventSink:
    """The queue of core events, drained by the interface after every message and control step."""

    def __init__(self) -> None:
        self._events: list[Event] = []

    def emit(self, event: Event) -> None:
        self._events.append(event)

    def text(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT (the interface truncates it to MAVLink's 50 characters)."""
        self._events.append(StatusText(severity, text))

    @property
    def pending(self) -> bool:
        """Whether any event is queued."""
        return bool(self._events)

    def drain(self) -> list[Event]:
        out, self._events = self._events, []
        return out
