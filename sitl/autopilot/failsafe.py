"""Failsafes as ArduSub's ``failsafe.cpp``: GCS heartbeat loss, pilot-input timeout, low battery.

Pure: :meth:`Failsafes.update` takes the time (s) and the vehicle's state, and returns the events
to act on; the Autopilot performs the actions (disarm, mode change, neutral sticks) and sends the
STATUSTEXT. Action numbers follow ArduSub: FS_GCS_ENABLE 0 off, 1 warn, 2 disarm, 3 ALT_HOLD,
4 SURFACE; BATT_FS_*_ACT 0 none, 1 warn, 2 disarm, 3 SURFACE; FS_PILOT_INPUT 0 off, 1 warn, 2 disarm.
"""

from __future__ import annotations

from dataclasses import dataclass

from sitl.autopilot.params import Params

WARN, DISARM, ALT_HOLD, SURFACE, NEUTRAL_STICKS, NONE = "warn", "disarm", "alt_hold", "surface", "neutral", "none"
GCS_WARN_INTERVAL_S = 30.0
BATT_LOW_TIMER_S = 10.0  # BATT_LOW_TIMER default: the voltage must stay low this long
BATT_ACTIONS = {1: WARN, 2: DISARM, 3: SURFACE}  # BATT_FS_*_ACT


@dataclass(frozen=True, kw_only=True)
class FailsafeEvent:
    """One thing to announce (``text``, MAV_SEVERITY ``severity``) and do (``action``)."""

    text: str
    severity: int
    action: str


class Failsafes:
    """State of the three failsafes; ``active`` makes HEARTBEAT.system_status CRITICAL."""

    def __init__(self, params: Params) -> None:
        self.params = params
        self.gcs = False
        self.pilot = False
        self.battery_low = False
        self.battery_critical = False
        self._gcs_warned_s = -1e9
        self._batt_low_since: float | None = None
        self._batt_crit_since: float | None = None

    @property
    def active(self) -> bool:
        return self.gcs or self.pilot or self.battery_low or self.battery_critical

    def update(self, now_s: float, *, armed: bool, gcs_last_s: float | None, pilot_last_s: float | None,
               voltage_v: float, consumed_mah: float) -> list[FailsafeEvent]:
        p = self.params.values
        events: list[FailsafeEvent] = []
        # GCS: only after the GCS (SYSID_MYGCS) was seen, only while armed.
        enable = int(p["FS_GCS_ENABLE"])
        lost = (enable != 0 and armed and gcs_last_s is not None and now_s - gcs_last_s > p["FS_GCS_TIMEOUT"])
        if lost:
            if now_s - self._gcs_warned_s >= GCS_WARN_INTERVAL_S:
                self._gcs_warned_s = now_s
                events.append(FailsafeEvent(text=f"MYGCS: {int(p['SYSID_MYGCS'])}, heartbeat lost", severity=2,
                                            action=NONE))
            if not self.gcs:
                action = {1: WARN, 2: DISARM, 3: ALT_HOLD, 4: SURFACE}.get(enable, WARN)
                events.append(FailsafeEvent(text="GCS Failsafe", severity=2, action=action))
            self.gcs = True
        elif self.gcs and (gcs_last_s is not None and now_s - gcs_last_s <= p["FS_GCS_TIMEOUT"] or not armed):
            self.gcs = False
            self._gcs_warned_s = -1e9
            events.append(FailsafeEvent(text="GCS Failsafe Cleared", severity=6, action=NONE))
        # Pilot input: only once pilot input has been seen (the autopilot resets it on arming).
        fs_pilot = int(p["FS_PILOT_INPUT"])
        timed_out = (fs_pilot != 0 and armed and pilot_last_s is not None
                     and now_s - pilot_last_s > p["FS_PILOT_TIMEOUT"])
        if timed_out and not self.pilot:
            self.pilot = True
            events.append(FailsafeEvent(text="Lost manual control", severity=2,
                                        action=DISARM if fs_pilot == 2 else NEUTRAL_STICKS))
        elif not timed_out and self.pilot:
            self.pilot = False
        # Battery: low/critical voltage held for BATT_LOW_TIMER, or remaining capacity below *_MAH.
        remaining = p["BATT_CAPACITY"] - consumed_mah
        low_v, crt_v = p["BATT_LOW_VOLT"], p["BATT_CRT_VOLT"]
        is_low = (0 < low_v and voltage_v < low_v) or (p["BATT_LOW_MAH"] > 0 and remaining < p["BATT_LOW_MAH"])
        is_crt = 0 < crt_v and voltage_v < crt_v
        self._batt_low_since = (self._batt_low_since if self._batt_low_since is not None else now_s) if is_low else None
        self._batt_crit_since = (self._batt_crit_since if self._batt_crit_since is not None else now_s) if is_crt else None
        batt_action = BATT_ACTIONS
        if (not self.battery_critical and self._batt_crit_since is not None
                and now_s - self._batt_crit_since >= BATT_LOW_TIMER_S):
            self.battery_critical = True
            events.append(FailsafeEvent(text=f"Battery 1 is critical {voltage_v:.2f}V used {consumed_mah:.0f} mAh",
                                        severity=2, action=batt_action.get(int(p["BATT_FS_CRT_ACT"]), WARN)))
        if (not self.battery_low and self._batt_low_since is not None
                and now_s - self._batt_low_since >= BATT_LOW_TIMER_S):
            self.battery_low = True
            events.append(FailsafeEvent(text=f"Battery 1 is low {voltage_v:.2f}V used {consumed_mah:.0f} mAh",
                                        severity=2, action=batt_action.get(int(p["BATT_FS_LOW_ACT"]), WARN)))
        return events
