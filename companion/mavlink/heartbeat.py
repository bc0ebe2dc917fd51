"""The companion's own HEARTBEAT and autopilot heartbeat-loss detection (pure, clock injected).

The companion is MAV_TYPE_ONBOARD_CONTROLLER with MAV_AUTOPILOT_INVALID, the vehicle's system id
and component 191 (MAV_COMP_ID_ONBOARD_COMPUTER), as BlueOS services announce themselves, so
ground stations and pymavlink never take it for the vehicle. It must **never** heartbeat under a
ground station's system id: that would keep the autopilot's GCS failsafe from firing when the
operator's link drops (the mavlink2rest / ArduSub pitfall).
"""

from __future__ import annotations

from dataclasses import dataclass

from companion.errors import LinkError, ParameterError
from companion.mavlink.link import mavlink

OWN_COMPONENT = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER  # 191

#: Heartbeat types that are never "the vehicle" (pymavlink ignores the same ones).
NON_VEHICLE_TYPES = frozenset({
    mavlink.MAV_TYPE_GCS, mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_TYPE_GIMBAL,
    mavlink.MAV_TYPE_ADSB, mavlink.MAV_TYPE_CAMERA,
})


def is_autopilot_heartbeat(msg: mavlink.MAVLink_message) -> bool:
    """True for a HEARTBEAT sent by a flight controller (not a GCS, companion, gimbal ...)."""
    return bool(msg.get_type() == "HEARTBEAT" and msg.type not in NON_VEHICLE_TYPES
                and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID)


def is_gcs_heartbeat(msg: mavlink.MAVLink_message) -> bool:
    return bool(msg.get_type() == "HEARTBEAT" and msg.type == mavlink.MAV_TYPE_GCS)


def check_own_sysid(own_sysid: int, gcs_sysids: set[int] | frozenset[int]) -> None:
    """Refuse to heartbeat under a GCS system id (would mask the autopilot's GCS failsafe)."""
    if own_sysid in gcs_sysids:
        raise LinkError(f"refusing to send HEARTBEAT as system {own_sysid}: that is a ground station's "
                        "system id and would mask the autopilot's GCS failsafe")


def companion_heartbeat() -> "mavlink.MAVLink_heartbeat_message":
    """Our HEARTBEAT message (encode it with a MAVLink instance of sysid = vehicle, compid 191)."""
    return mavlink.MAVLink_heartbeat_message(
        type=mavlink.MAV_TYPE_ONBOARD_CONTROLLER, autopilot=mavlink.MAV_AUTOPILOT_INVALID,
        base_mode=0, custom_mode=0, system_status=mavlink.MAV_STATE_ACTIVE, mavlink_version=3)


@dataclass(kw_only=True)
class Periodic:
    """Fires every ``period_s`` seconds of the injected clock (first call fires at once)."""

    period_s: float = 1.0
    _next: float | None = None

    def due(self, now: float) -> bool:
        if self._next is None or now >= self._next:
            # Schedule from the previous slot so the rate does not drift, but never catch up in bursts.
            self._next = now + self.period_s if self._next is None or now - self._next > self.period_s \
                else self._next + self.period_s
            return True
        return False


class HeartbeatMonitor:
    """Tracks the autopilot's heartbeat: ``lost`` after ``timeout_s`` without one, then recovery.

    ``on_heartbeat(now)`` returns "recovered" on the first heartbeat after a loss (or "first" for
    the very first); ``check(now)`` returns "lost" once when the timeout elapses. Times in seconds.
    """

    def __init__(self, *, timeout_s: float = 3.0) -> None:
        if not timeout_s > 0:
            raise ParameterError(f"heartbeat timeout must be positive, got {timeout_s}")
        self.timeout_s = timeout_s
        self.last_s: float | None = None
        self.alive = False
        self.losses = 0

    def on_heartbeat(self, now: float) -> str | None:
        first = self.last_s is None
        self.last_s = now
        if not self.alive:
            self.alive = True
            return "first" if first else "recovered"
        return None

    def check(self, now: float) -> str | None:
        if self.alive and self.last_s is not None and now - self.last_s > self.timeout_s:
            self.alive = False
            self.losses += 1
            return "lost"
        return None
