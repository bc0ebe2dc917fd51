"""ArduSub-like PID controllers: the baseline the ADRC work compares against.

Structure follows ArduPilot:

* attitude (AC_AttitudeControl_Sub): angle error (rad) x ATC_ANG_*_P -> body-rate target (rad/s),
  rate error -> rate PID (ATC_RAT_*) -> normalised roll/pitch/yaw command (-1..1);
* depth (AC_PosControl_Sub, z): position error (cm) x PSC_POSZ_P -> climb-rate target (cm/s, up
  positive, clipped to the speed limits), rate error x PSC_VELZ_P -> acceleration target (cm/s^2),
  x PSC_ACCZ_P / 1000 plus an integrator (PSC_ACCZ_I, PSC_ACCZ_IMAX) -> throttle (-1..1, up positive);
* horizontal (AC_PosControl, xy): position error (cm) x PSC_POSXY_P -> velocity target (cm/s,
  clipped to the speed limit, plus a feed-forward) -> velocity PID (PSC_VELXY_*) -> acceleration
  target (cm/s^2) -> lean angle atan(a/g) -> forward/lateral command = angle / ANGLE_MAX (30 deg), as
  ArduSub's ``translate_wpnav_rp`` does.

Pure: every controller takes dt (s) from the caller; gains come from a :class:`Params` table.
The arithmetic is compiled (:mod:`sitl.autopilot.control_kernel`): each controller keeps its gains,
filter states and the parameters it reads every step in a float64 array, which AUTO/GUIDED's
one-call waypoint step (:func:`~sitl.autopilot.control_kernel.nav_step`) works on as well.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sitl.autopilot import control_kernel as K
from sitl.autopilot.control_kernel import GRAVITY_CM_S2, MAX_RATE_RAD_S
from sitl.autopilot.params import Params
from sitl.autopilot.slots import Slot

__all__ = ["GRAVITY_CM_S2", "MAX_RATE_RAD_S", "NEUTRAL", "AttitudeController", "DepthController",
           "HorizontalController", "MotorCommand", "Pid", "PidGains", "clamp"]


def clamp(value: float, lo: float, hi: float) -> float:
    return lo if value < lo else hi if value > hi else value


@dataclass(kw_only=True, slots=True)
class MotorCommand:
    """The six mixer inputs, each -1..1: roll/pitch/yaw torque (right-hand body FRD, yaw +1 clockwise),
    throttle +1 ascend, forward +1 ahead, lateral +1 right. Built every control step: a slots
    class, not frozen (a frozen init costs twice as much); treat it as a value, never mutate it."""

    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    throttle: float = 0.0
    forward: float = 0.0
    lateral: float = 0.0


NEUTRAL = MotorCommand()


@dataclass(frozen=True, kw_only=True)
class PidGains:
    """AC_PID gains: output = kp*e + ki*integral(e) + kd*de/dt + ff*target; |I| <= imax.

    Filters (Hz, 0 = off) as AC_PID's FLTT / FLTE / FLTD: ``filt_t_hz`` low-passes the target,
    ``filt_e_hz`` the error (target - measurement), ``filt_d_hz`` the error's derivative.
    """

    kp: float
    ki: float = 0.0
    kd: float = 0.0
    ff: float = 0.0
    imax: float = 0.0
    filt_t_hz: float = 0.0
    filt_e_hz: float = 0.0
    filt_d_hz: float = 0.0


class Pid:
    """A step PID like ArduPilot's AC_PID: target filter, error filter, D filter, integrator clamp.

    :meth:`update_all` is AC_PID::update_all (target and measurement); :meth:`update` feeds a
    ready-made error (the target filter then does not apply). Gains and state live in
    ``slots[offset:offset + PID_SIZE]`` (layout ``control_kernel.PID_*``): the owning controller's
    array, or an array of its own.
    """

    __slots__ = ("gains", "_s", "_o")

    def __init__(self, gains: PidGains, *, slots: np.ndarray | None = None, offset: int = 0) -> None:
        self.gains = gains  # fixed for this Pid (the controllers' rebuild() makes new ones)
        if slots is None:
            slots, offset = np.zeros(K.PID_SIZE), 0
        self._s, self._o = slots, offset
        o = offset
        slots[o + K.PID_KP], slots[o + K.PID_KI], slots[o + K.PID_KD] = gains.kp, gains.ki, gains.kd
        slots[o + K.PID_FF], slots[o + K.PID_IMAX] = gains.ff, gains.imax
        slots[o + K.PID_FLTT], slots[o + K.PID_FLTE] = gains.filt_t_hz, gains.filt_e_hz
        slots[o + K.PID_FLTD] = gains.filt_d_hz
        self.reset()

    @property
    def integrator(self) -> float:
        """The integrator's value (output units)."""
        return float(self._s[self._o + K.PID_INTEG])

    def reset(self) -> None:
        o = self._o
        self._s[o + K.PID_TARGET:o + K.PID_SIZE] = 0.0  # target, error, derivative, integrator, primed

    def update_all(self, target: float, measurement: float, dt: float, *, freeze_integrator: bool = False) -> float:
        """One step on ``target`` and ``measurement`` (same units), as AC_PID::update_all."""
        return K.pid_update_all(self._s, self._o, target, measurement, dt, freeze_integrator)

    def update(self, error: float, dt: float, *, freeze_integrator: bool = False) -> float:
        """One step on an error (target - measurement)."""
        return K.pid_step(self._s, self._o, error, dt, freeze_integrator)


def _mirror(params: Params, slots: np.ndarray, names: dict[str, int]) -> None:
    """Keep ``slots[names[n]]`` equal to parameter ``n``: copied now and at every ``params.set``
    (its listeners), so the compiled step reads each value as live as a table lookup every step."""
    values = params.values
    for name, index in names.items():
        slots[index] = values[name]

    def changed(name: str, value: float) -> None:
        index = names.get(name)
        if index is not None:
            slots[index] = value

    params.subscribe(changed)


class AttitudeController:
    """Angle P -> body-rate PID for roll, pitch and yaw. Angles in rad, rates in rad/s (FRD body).

    Gains (ATC_*) are taken at :meth:`rebuild`; they and the rate PIDs' states live in ``slots``
    (``control_kernel.A_SIZE`` values; a fresh array when not given)."""

    def __init__(self, params: Params, *, slots: np.ndarray | None = None) -> None:
        self.params = params
        self.slots = slots if slots is not None else np.zeros(K.A_SIZE)
        self.rebuild()

    def rebuild(self) -> None:
        p = self.params
        self.ang_p = (p["ATC_ANG_RLL_P"], p["ATC_ANG_PIT_P"], p["ATC_ANG_YAW_P"])
        self.slots[K.A_ANG_P:K.A_ANG_P + 3] = self.ang_p
        self.rate = []
        for k, axis in enumerate(("RLL", "PIT", "YAW")):
            pre = f"ATC_RAT_{axis}_"
            gains = PidGains(kp=p[pre + "P"], ki=p[pre + "I"], kd=p[pre + "D"], ff=p[pre + "FF"],
                             imax=p[pre + "IMAX"], filt_t_hz=p[pre + "FLTT"], filt_e_hz=p[pre + "FLTE"],
                             filt_d_hz=p[pre + "FLTD"])
            self.rate.append(Pid(gains, slots=self.slots, offset=K.A_RATE + k * K.PID_SIZE))

    def reset(self) -> None:
        for pid in self.rate:
            pid.reset()

    def update(self, *, roll_target_rad: float, pitch_target_rad: float, yaw_target_rad: float | None,
               yaw_rate_target_rad_s: float = 0.0, roll_rad: float, pitch_rad: float, yaw_rad: float,
               p_rad_s: float, q_rad_s: float, r_rad_s: float, dt: float) -> tuple[float, float, float]:
        """Returns (roll, pitch, yaw) commands -1..1. ``yaw_target_rad=None`` means rate control."""
        has_yaw = yaw_target_rad is not None
        return K.attitude(self.slots, roll_target_rad, pitch_target_rad, has_yaw, yaw_target_rad if has_yaw else 0.0,
                          yaw_rate_target_rad_s, roll_rad, pitch_rad, yaw_rad, p_rad_s, q_rad_s, r_rad_s, dt)

    def update_rates(self, p_target: float, q_target: float, r_target: float, p_rad_s: float, q_rad_s: float,
                     r_rad_s: float, dt: float) -> tuple[float, float, float]:
        """Body-rate targets (rad/s) -> (roll, pitch, yaw) commands -1..1 (the rate loop alone)."""
        return K.attitude_rates(self.slots, p_target, q_target, r_target, p_rad_s, q_rad_s, r_rad_s, dt)


class DepthController:
    """Depth (m, positive down) -> throttle (-1..1, +1 ascend), ArduSub PSC z in cm, up positive.

    PSC_POSZ_P, PSC_VELZ_P and PSC_ACCZ_* are read every step (mirrored into ``slots``,
    ``control_kernel.Z_SIZE`` values, with the integrator and the last climb target)."""

    def __init__(self, params: Params, *, slots: np.ndarray | None = None) -> None:
        self.params = params
        self.slots = slots if slots is not None else np.zeros(K.Z_SIZE)
        _mirror(params, self.slots, K.Z_PARAMS)
        self.reset()

    integrator = Slot(K.Z_INTEG, "The acceleration integrator (throttle units).")
    climb_target_cm_s = Slot(K.Z_CLIMB_T, "The last step's climb-rate target (cm/s, up positive).")

    def reset(self) -> None:
        self.slots[K.Z_INTEG] = 0.0
        self.slots[K.Z_CLIMB_T] = 0.0

    def update(self, *, target_depth_m: float | None, depth_m: float, down_speed_m_s: float, dt: float,
               climb_rate_cm_s: float = 0.0, speed_up_cm_s: float | None = None,
               speed_dn_cm_s: float | None = None) -> float:
        """Hold ``target_depth_m`` (with ``climb_rate_cm_s`` as feed-forward), or, when it is None,
        track the climb rate ``climb_rate_cm_s`` (up positive). Climb limits default to PILOT_SPEED_*."""
        p = self.params.values
        up = speed_up_cm_s if speed_up_cm_s is not None else p["PILOT_SPEED_UP"]
        dn = speed_dn_cm_s if speed_dn_cm_s is not None else (p["PILOT_SPEED_DN"] or p["PILOT_SPEED_UP"])
        has_target = target_depth_m is not None
        return K.depth(self.slots, has_target, target_depth_m if has_target else 0.0, depth_m, down_speed_m_s, dt,
                       climb_rate_cm_s, up, dn)


class HorizontalController:
    """North/east position (m) -> body forward/lateral commands (-1..1). ArduPilot PSC xy in cm.

    The velocity PID gains (PSC_VELXY_*) are taken at :meth:`rebuild`; PSC_POSXY_P, PSC_VELXY_FF and
    ANGLE_MAX are read every step (mirrored into ``slots``, ``control_kernel.X_SIZE`` values)."""

    def __init__(self, params: Params, *, slots: np.ndarray | None = None) -> None:
        self.params = params
        self.slots = slots if slots is not None else np.zeros(K.X_SIZE)
        _mirror(params, self.slots, K.X_PARAMS)
        self.rebuild()

    @property
    def saturated(self) -> bool:
        """A command reached +-1 last step: the velocity integrators hold this step (anti-windup)."""
        return bool(self.slots[K.X_SAT])

    def rebuild(self) -> None:
        p = self.params
        gains = PidGains(kp=p["PSC_VELXY_P"], ki=p["PSC_VELXY_I"], kd=p["PSC_VELXY_D"], imax=p["PSC_VELXY_IMAX"],
                         filt_e_hz=p["PSC_VELXY_FLTE"], filt_d_hz=p["PSC_VELXY_FLTD"])
        self.vel_n = Pid(gains, slots=self.slots, offset=K.X_VEL_N)
        self.vel_e = Pid(gains, slots=self.slots, offset=K.X_VEL_E)
        self.slots[K.X_SAT] = 0.0

    def reset(self) -> None:
        self.vel_n.reset()
        self.vel_e.reset()
        self.slots[K.X_SAT] = 0.0

    def update(self, *, target_ne_m: tuple[float, float] | None, ne_m: tuple[float, float],
               vel_ne_m_s: tuple[float, float], yaw_rad: float, dt: float,
               vel_ff_ne_m_s: tuple[float, float] = (0.0, 0.0), speed_max_cm_s: float | None = None
               ) -> tuple[float, float]:
        """Returns (forward, lateral). With ``target_ne_m=None`` only the velocity ``vel_ff_ne_m_s`` is
        tracked. The speed limit ``speed_max_cm_s`` defaults to WPNAV_SPEED."""
        vmax = speed_max_cm_s if speed_max_cm_s is not None else self.params.values["WPNAV_SPEED"]
        tn, te = target_ne_m if target_ne_m is not None else (0.0, 0.0)
        return K.horizontal(self.slots, target_ne_m is not None, tn, te, ne_m[0], ne_m[1], vel_ne_m_s[0],
                            vel_ne_m_s[1], yaw_rad, dt, vel_ff_ne_m_s[0], vel_ff_ne_m_s[1], vmax)
