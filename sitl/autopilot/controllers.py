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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sitl.autopilot.params import Params

GRAVITY_CM_S2 = 980.665
MAX_RATE_RAD_S = math.radians(90.0)
_PI, _TWO_PI = math.pi, 2.0 * math.pi  # sitl.geodesy.wrap_pi's constants (inlined in the attitude loop)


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


def _lowpass_alpha(cutoff_hz: float, dt: float) -> float:
    if cutoff_hz <= 0.0:
        return 1.0
    rc = 1.0 / (2.0 * math.pi * cutoff_hz)
    return dt / (dt + rc)


class Pid:
    """A step PID like ArduPilot's AC_PID: target filter, error filter, D filter, integrator clamp.

    :meth:`update_all` is AC_PID::update_all (target and measurement); :meth:`update` feeds a
    ready-made error (the target filter then does not apply).
    """

    # Five of these run every control step: slots make their many attribute reads cheaper.
    __slots__ = ("gains", "_kp", "_ki", "_kd", "_ff", "_imax", "_alpha_dt", "_alpha_t", "_alpha_e", "_alpha_d",
                 "_target", "_error", "_deriv", "integrator", "_primed")

    def __init__(self, gains: PidGains) -> None:
        self.gains = gains  # fixed for this Pid (the controllers' rebuild() makes new ones)
        self._kp, self._ki, self._kd, self._ff, self._imax = gains.kp, gains.ki, gains.kd, gains.ff, gains.imax
        self._alpha_dt = -1.0  # the filter gains below are for this dt (the control period is fixed)
        self._alpha_t = self._alpha_e = self._alpha_d = 1.0
        self.reset()

    def _alphas(self, dt: float) -> None:
        g = self.gains
        self._alpha_t = _lowpass_alpha(g.filt_t_hz, dt)
        self._alpha_e = _lowpass_alpha(g.filt_e_hz, dt)
        self._alpha_d = _lowpass_alpha(g.filt_d_hz, dt)
        self._alpha_dt = dt

    def reset(self) -> None:
        self._target = 0.0
        self._error = 0.0
        self._deriv = 0.0
        self.integrator = 0.0
        self._primed = False

    def update_all(self, target: float, measurement: float, dt: float, *, freeze_integrator: bool = False) -> float:
        """One step on ``target`` and ``measurement`` (same units), as AC_PID::update_all."""
        if dt <= 0.0:
            return self._step(self._target - measurement, dt, freeze_integrator) + self._ff * self._target
        # _step written out (three of these run every control step): the same operations in the same order.
        if dt != self._alpha_dt:
            self._alphas(dt)
        if not self._primed:
            self._target = target
            error = target - measurement
            self._error = error
            self._primed = True
        else:
            target = self._target = self._target + self._alpha_t * (target - self._target)
            error = target - measurement
        previous = self._error
        err = self._error = previous + self._alpha_e * (error - previous)
        kd = self._kd
        if kd:
            self._deriv += self._alpha_d * ((err - previous) / dt - self._deriv)
        ki = self._ki
        if ki and not freeze_integrator:
            i = self.integrator + ki * err * dt
            lim = self._imax
            self.integrator = -lim if i < -lim else lim if i > lim else i
        return self._kp * err + self.integrator + kd * self._deriv + self._ff * target

    def update(self, error: float, dt: float, *, freeze_integrator: bool = False) -> float:
        """One step on an error (target - measurement)."""
        return self._step(error, dt, freeze_integrator)

    def _step(self, error: float, dt: float, freeze_integrator: bool) -> float:
        if dt <= 0.0:
            return self._kp * self._error + self.integrator + self._kd * self._deriv
        if not self._primed:
            self._error = error
            self._primed = True
        if dt != self._alpha_dt:
            self._alphas(dt)
        previous = self._error
        err = self._error = previous + self._alpha_e * (error - previous)
        kd = self._kd
        if kd:
            self._deriv += self._alpha_d * ((err - previous) / dt - self._deriv)
        ki = self._ki
        if ki and not freeze_integrator:
            i = self.integrator + ki * err * dt
            lim = self._imax
            self.integrator = -lim if i < -lim else lim if i > lim else i
        return self._kp * err + self.integrator + kd * self._deriv


class AttitudeController:
    """Angle P -> body-rate PID for roll, pitch and yaw. Angles in rad, rates in rad/s (FRD body)."""

    def __init__(self, params: Params) -> None:
        self.params = params
        self.rebuild()

    def rebuild(self) -> None:
        p = self.params
        self.ang_p = (p["ATC_ANG_RLL_P"], p["ATC_ANG_PIT_P"], p["ATC_ANG_YAW_P"])
        self.rate = []
        for axis in ("RLL", "PIT", "YAW"):
            pre = f"ATC_RAT_{axis}_"
            gains = PidGains(kp=p[pre + "P"], ki=p[pre + "I"], kd=p[pre + "D"], ff=p[pre + "FF"],
                             imax=p[pre + "IMAX"], filt_t_hz=p[pre + "FLTT"], filt_e_hz=p[pre + "FLTE"],
                             filt_d_hz=p[pre + "FLTD"])
            self.rate.append(Pid(gains))

    def reset(self) -> None:
        for pid in self.rate:
            pid.reset()

    def update(self, *, roll_target_rad: float, pitch_target_rad: float, yaw_target_rad: float | None,
               yaw_rate_target_rad_s: float = 0.0, roll_rad: float, pitch_rad: float, yaw_rad: float,
               p_rad_s: float, q_rad_s: float, r_rad_s: float, dt: float) -> tuple[float, float, float]:
        """Returns (roll, pitch, yaw) commands -1..1. ``yaw_target_rad=None`` means rate control."""
        # clamp() and wrap_pi() written out: the same operations, without six calls every step.
        lim = MAX_RATE_RAD_S
        kr, kp, ky = self.ang_p
        t = kr * ((roll_target_rad - roll_rad + _PI) % _TWO_PI - _PI)
        roll_rate_t = -lim if t < -lim else lim if t > lim else t
        t = kp * ((pitch_target_rad - pitch_rad + _PI) % _TWO_PI - _PI)
        pitch_rate_t = -lim if t < -lim else lim if t > lim else t
        if yaw_target_rad is None:
            t = yaw_rate_target_rad_s
        else:
            t = ky * ((yaw_target_rad - yaw_rad + _PI) % _TWO_PI - _PI) + yaw_rate_target_rad_s
        yaw_rate_t = -lim if t < -lim else lim if t > lim else t
        return self.update_rates(roll_rate_t, pitch_rate_t, yaw_rate_t, p_rad_s, q_rad_s, r_rad_s, dt)

    def update_rates(self, p_target: float, q_target: float, r_target: float, p_rad_s: float, q_rad_s: float,
                     r_rad_s: float, dt: float) -> tuple[float, float, float]:
        # AC_AttitudeControl_Sub::rate_controller_run: the rate *target* is filtered (FLTT), the
        # gyro goes into the error unfiltered, so the loop sees no extra lag on the measurement.
        rp, rq, rr = self.rate
        p = rp.update_all(p_target, p_rad_s, dt)
        q = rq.update_all(q_target, q_rad_s, dt)
        r = rr.update_all(r_target, r_rad_s, dt)
        return (-1.0 if p < -1.0 else 1.0 if p > 1.0 else p, -1.0 if q < -1.0 else 1.0 if q > 1.0 else q,
                -1.0 if r < -1.0 else 1.0 if r > 1.0 else r)


class DepthController:
    """Depth (m, positive down) -> throttle (-1..1, +1 ascend), ArduSub PSC z in cm, up positive."""

    def __init__(self, params: Params) -> None:
        self.params = params
        self.integrator = 0.0
        self.climb_target_cm_s = 0.0

    def reset(self) -> None:
        self.integrator = 0.0
        self.climb_target_cm_s = 0.0

    def update(self, *, target_depth_m: float | None, depth_m: float, down_speed_m_s: float, dt: float,
               climb_rate_cm_s: float = 0.0, speed_up_cm_s: float | None = None,
               speed_dn_cm_s: float | None = None) -> float:
        """Hold ``target_depth_m`` (with ``climb_rate_cm_s`` as feed-forward), or, when it is None,
        track the climb rate ``climb_rate_cm_s`` (up positive)."""
        p = self.params.values
        up = speed_up_cm_s if speed_up_cm_s is not None else p["PILOT_SPEED_UP"]
        dn = speed_dn_cm_s if speed_dn_cm_s is not None else (p["PILOT_SPEED_DN"] or p["PILOT_SPEED_UP"])
        if target_depth_m is None:
            climb_t = climb_rate_cm_s
        else:
            pos_err_cm = (depth_m - target_depth_m) * 100.0  # altitude error: target alt - alt
            climb_t = p["PSC_POSZ_P"] * pos_err_cm + climb_rate_cm_s
        climb_t = clamp(climb_t, -dn, up)
        self.climb_target_cm_s = climb_t
        accel_t = p["PSC_VELZ_P"] * (climb_t - (-down_speed_m_s * 100.0))
        imax = p["PSC_ACCZ_IMAX"] / 1000.0
        self.integrator = clamp(self.integrator + p["PSC_ACCZ_I"] * accel_t / 1000.0 * dt, -imax, imax)
        return clamp(p["PSC_ACCZ_P"] * accel_t / 1000.0 + self.integrator, -1.0, 1.0)


class HorizontalController:
    """North/east position (m) -> body forward/lateral commands (-1..1). ArduPilot PSC xy in cm."""

    def __init__(self, params: Params) -> None:
        self.params = params
        self.rebuild()

    def rebuild(self) -> None:
        p = self.params
        gains = PidGains(kp=p["PSC_VELXY_P"], ki=p["PSC_VELXY_I"], kd=p["PSC_VELXY_D"], imax=p["PSC_VELXY_IMAX"],
                         filt_e_hz=p["PSC_VELXY_FLTE"], filt_d_hz=p["PSC_VELXY_FLTD"])
        self.vel_n = Pid(gains)
        self.vel_e = Pid(gains)
        self.saturated = False

    def reset(self) -> None:
        self.vel_n.reset()
        self.vel_e.reset()
        self.saturated = False

    def update(self, *, target_ne_m: tuple[float, float] | None, ne_m: tuple[float, float],
               vel_ne_m_s: tuple[float, float], yaw_rad: float, dt: float,
               vel_ff_ne_m_s: tuple[float, float] = (0.0, 0.0), speed_max_cm_s: float | None = None
               ) -> tuple[float, float]:
        """Returns (forward, lateral). With ``target_ne_m=None`` only the velocity ``vel_ff_ne_m_s`` is tracked."""
        p = self.params.values
        vmax = speed_max_cm_s if speed_max_cm_s is not None else p["WPNAV_SPEED"]
        vn_t = vel_ff_ne_m_s[0] * 100.0
        ve_t = vel_ff_ne_m_s[1] * 100.0
        if target_ne_m is not None:
            kp = p["PSC_POSXY_P"]
            vn_t += kp * (target_ne_m[0] - ne_m[0]) * 100.0
            ve_t += kp * (target_ne_m[1] - ne_m[1]) * 100.0
        speed = math.hypot(vn_t, ve_t)
        if speed > vmax > 0.0:
            vn_t *= vmax / speed
            ve_t *= vmax / speed
        # Anti-windup as AC_PID_2D's limit flag: while the thrusters were saturated last period the
        # integrator holds, so a vehicle asked for more than its top speed does not carry a wound-up
        # push through the next corner.
        an = self.vel_n._step(vn_t - vel_ne_m_s[0] * 100.0, dt, self.saturated)
        ae = self.vel_e._step(ve_t - vel_ne_m_s[1] * 100.0, dt, self.saturated)
        # Velocity feed-forward (AC_PID_2D's FF, PSC_VELXY_FF): the thrust that holds the target speed
        # against drag turns with the target velocity, instead of living in the NE integrator, which
        # would keep pushing the old way through every corner.
        ff = p["PSC_VELXY_FF"]
        an += ff * vn_t
        ae += ff * ve_t
        cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
        a_fwd = an * cy + ae * sy
        a_lat = -an * sy + ae * cy
        # Lean-angle conversion as ArduSub's translate_wpnav_rp: command = atan(a/g) / ANGLE_MAX.
        angle_max_deg = p["ANGLE_MAX"] / 100.0
        fwd = math.degrees(math.atan(a_fwd / GRAVITY_CM_S2)) / angle_max_deg
        lat = math.degrees(math.atan(a_lat / GRAVITY_CM_S2)) / angle_max_deg
        self.saturated = abs(fwd) >= 1.0 or abs(lat) >= 1.0
        return clamp(fwd, -1.0, 1.0), clamp(lat, -1.0, 1.0)
