"""What the autopilot knows, as plain data: the estimate, the battery reading, the pilot's RC
channels, the GUIDED setpoints as decoded from the link and the latest one kept.

Depth is metres positive down; local NED metres from the EKF origin; angles radians (ZYX Euler,
yaw 0 = north, clockwise positive); rates rad/s; velocities NED m/s.
"""

from __future__ import annotations

from dataclasses import dataclass

from sitl.autopilot.controllers import clamp

#: The pilot PWM range the vehicle applies (us): (v - 1500) / 400 is clamped to +-1.
PILOT_PWM_MIN, PILOT_PWM_MAX = 1100, 1900


@dataclass(slots=True)
class Estimate:
    """What the autopilot believes (from the sensors). NED metres from the EKF origin, depth positive
    down, angles rad (ZYX Euler, yaw 0 = north, clockwise positive), rates rad/s, velocity NED m/s.

    Positional in the field order below: the emulator builds one every control step, and sixteen
    keywords cost twice the call of sixteen positions; elsewhere keywords read better."""

    time_s: float = 0.0
    depth_m: float = 0.0
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    p_rad_s: float = 0.0
    q_rad_s: float = 0.0
    r_rad_s: float = 0.0
    north_m: float = 0.0
    east_m: float = 0.0
    vn_m_s: float = 0.0
    ve_m_s: float = 0.0
    vd_m_s: float = 0.0
    pressure_pa: float = 101325.0
    temperature_c: float = 15.0
    position_ok: bool = True


@dataclass(kw_only=True)
class BatteryReading:
    """Battery monitor reading: volts, amps, mAh used, percent remaining (by BATT_CAPACITY)."""

    voltage_v: float = 16.8
    current_a: float = 0.0
    consumed_mah: float = 0.0
    consumed_wh: float = 0.0


class PilotInput:
    """RC channels 1..16 in microseconds (ArduSub RCMAP: 1 pitch, 2 roll, 3 throttle, 4 yaw,
    5 forward, 6 lateral); normalised axes are (pwm - 1500) / 400."""

    def __init__(self) -> None:
        self.channels = [1500] * 16
        self.last_s: float | None = None

    def neutral(self) -> None:
        self.channels[:8] = [1500] * 8

    def apply(self, channels: dict[int, int]) -> None:
        """Set the given channels (0-based index -> us), held to the 1100..1900 us the vehicle
        applies (an override of 50000 acts as 1900; RC_CHANNELS reports what is applied); the
        others keep their value."""
        for i, value in channels.items():
            self.channels[i] = min(max(int(value), PILOT_PWM_MIN), PILOT_PWM_MAX)

    def _norm(self, ch: int) -> float:
        return clamp((self.channels[ch] - 1500) / 400.0, -1.0, 1.0)

    @property
    def pitch(self) -> float:
        return self._norm(0)

    @property
    def roll(self) -> float:
        return self._norm(1)

    @property
    def throttle(self) -> float:
        return self._norm(2)

    @property
    def yaw(self) -> float:
        return self._norm(3)

    @property
    def forward(self) -> float:
        return self._norm(4)

    @property
    def lateral(self) -> float:
        return self._norm(5)


@dataclass(frozen=True, kw_only=True)
class PositionTarget:
    """A GUIDED position (``kind`` "position"), velocity ("velocity") or both ("posvel") target.
    Fields the setpoint's type mask ignores are zero (never the sender's values)."""

    kind: str
    north_m: float = 0.0
    east_m: float = 0.0
    depth_m: float = 0.0
    vn_m_s: float = 0.0
    ve_m_s: float = 0.0
    vd_m_s: float = 0.0
    yaw_rad: float | None = None
    yaw_rate_rad_s: float | None = None


@dataclass(frozen=True, kw_only=True)
class AttitudeTarget:
    """Euler angles of the target quaternion; ``thrust`` 0..1 (0.5 holds depth), None when ignored."""

    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    thrust: float | None


@dataclass(kw_only=True)
class GuidedTarget:
    """The latest GUIDED setpoint (``kind``: position, velocity, posvel, attitude or None), and the
    two ALT_HOLD extras a GCS may send: a depth target and a 5 s attitude override."""

    kind: str | None = None
    fresh: bool = False
    time_s: float = -1e9
    north_m: float = 0.0
    east_m: float = 0.0
    depth_m: float = 0.0
    vn_m_s: float = 0.0
    ve_m_s: float = 0.0
    vd_m_s: float = 0.0
    yaw_rad: float | None = None
    yaw_rate_rad_s: float | None = None
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    thrust: float = 0.5
    althold_depth_m: float | None = None
    att_override_until_s: float = -1e9

    def clear(self) -> None:
        self.kind = None
        self.fresh = False

    def set_target(self, t: PositionTarget, *, now_s: float) -> None:
        """A new position/velocity/posvel setpoint, taken by GUIDED on its next update."""
        self.kind, self.fresh, self.time_s = t.kind, True, now_s
        self.north_m, self.east_m, self.depth_m = t.north_m, t.east_m, t.depth_m
        self.vn_m_s, self.ve_m_s, self.vd_m_s = t.vn_m_s, t.ve_m_s, t.vd_m_s
        self.yaw_rad, self.yaw_rate_rad_s = t.yaw_rad, t.yaw_rate_rad_s

    def set_attitude(self, *, now_s: float, yaw_rad: float, thrust: float) -> None:
        """A GUIDED attitude setpoint (roll/pitch set with :meth:`set_lean`); thrust 0..1."""
        self.kind, self.fresh, self.time_s = "attitude", True, now_s
        self.yaw_rad, self.thrust = yaw_rad, clamp(thrust, 0.0, 1.0)

    def set_lean(self, roll_rad: float, pitch_rad: float) -> None:
        self.roll_rad, self.pitch_rad = roll_rad, pitch_rad

    def override_attitude(self, *, now_s: float, yaw_rad: float, duration_s: float = 5.0) -> None:
        """ALT_HOLD: hold the lean (:meth:`set_lean`) and ``yaw_rad`` for ``duration_s``."""
        self.yaw_rad = yaw_rad
        self.att_override_until_s = now_s + duration_s

    def set_althold_depth(self, depth_m: float) -> None:
        """ALT_HOLD: a new depth target, taken (and cleared) by the mode on its next update."""
        self.althold_depth_m = depth_m

    def take_althold_depth(self) -> float | None:
        depth, self.althold_depth_m = self.althold_depth_m, None
        return depth

    def attitude_override(self, now_s: float) -> tuple[float, float, float | None] | None:
        if now_s < self.att_override_until_s:
            return self.roll_rad, self.pitch_rad, self.yaw_rad
        return None
