"""ADRC: the companion closes yaw, depth, roll and pitch itself and flies the route in MANUAL.

The autopilot only mixes: in MANUAL its pilot inputs go straight to the thrusters. The executor
asks for ATTITUDE, GLOBAL_POSITION_INT (depth) and LOCAL_POSITION_NED (position, velocity) at
``rate_hz``, switches to MANUAL, arms, and steps once per tick on the newest ATTITUDE sample when
it is due (vehicle time, from its ``time_boot_ms``: the loop runs at the same rate in real time and
in lockstep with an emulator; a backlog after a stall gives one step on fresh data, not a burst)

* line-of-sight guidance along the route gives the heading reference and the target point; the
  surge/sway efforts come from the body-frame velocity towards it (feed-forward plus P);
* one single-axis controller per axis (:mod:`companion.control`: linear ADRC by default,
  nonlinear ADRC or ArduSub-structured PID) gives the yaw, depth, roll and pitch efforts;
* the efforts go out as one RC_CHANNELS_OVERRIDE (ArduSub RCMAP: 1 pitch, 2 roll, 3 throttle,
  4 yaw, 5 forward, 6 lateral; 1500 neutral; every other channel UINT16_MAX = "ignore", never 0)
  or, as an option, MANUAL_CONTROL (x, y, z, r plus the s/t pitch/roll extensions).

The run loop sends these pilot-input messages under ``gcs_sysid`` (ArduSub accepts them only from
SYSID_MYGCS, default 255) and never a HEARTBEAT under that id. Because the autopilot takes them as
ground-station contact, its GCS failsafe cannot see the real GCS go quiet while we override: this
executor watches the real GCS's heartbeat (``on_gcs_heartbeat``) itself and applies
``gcs_loss_action`` after ``gcs_timeout_s`` (companion clock): ``stop`` overriding (neutral once,
then the autopilot's own failsafes decide), ``hold`` depth (ALT_HOLD) or ``surface`` (SURFACE).
As in ArduSub, the watch starts only once that GCS was heard. On autopilot link loss or a mode
change by anyone else the overrides stop at once (no ATTITUDE, no override; a stopped executor
sends nothing); when the link is back they resume (controllers re-engaged where the vehicle is) or
the vehicle holds position (``on_link_loss``). A cut longer than FS_PILOT_TIMEOUT (3 s) lets the
autopilot's pilot-input failsafe act (FS_PILOT_INPUT 2 disarms): that ends the mission, reported as a
disarm during the link loss. At the goal: neutral sticks, then POSHOLD (else ALT_HOLD) so the autopilot holds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from companion.control.controller import clamp, wrap_pi
from companion.control.deadband import deadband_inverse
from companion.control.plant import AXIS_EFFORT, AxisPlant
from companion.control.vehicles import VehicleControl, vehicle_control
from companion.control.rc_override import effort_channels
from companion.executors.base import ExecutorError, FlightExecutor, Route
from companion.mavlink.link import mavlink
from companion.executors.guidance import LosGuidance, LosParams
from companion.vehicle_state import MODES

OVERRIDE_MESSAGES = ("rc", "manual_control")
GCS_LOSS_ACTIONS = ("stop", "hold", "surface")
CONTROLLERS = ("ladrc", "nladrc", "pid")
AXES = ("yaw", "depth", "roll", "pitch")
DEADBAND_INPUTS = ("yaw", "forward", "lateral", "roll", "pitch", "throttle")


@dataclass(frozen=True, kw_only=True)
class AdrcSettings:
    """How the ADRC executor flies (Hz, s, m/s; efforts are ArduSub's normalised -1..1 sticks).

    vehicle: whose constants the controllers use (:mod:`companion.control.vehicles`: b0 per
    axis, the yaw b0's schedule over the forward effort, the surge feed-forward, the horizontal
    effort limit). b0_scale: every b0 times this (1: as identified; the robustness checks fly
    0.5 and 2). speed_kp, speed_ki: the surge PI loop on top of the feed-forward (effort per m/s,
    per m); the lateral loop is the feed-forward and P. approach_gain_1_s: the speed reference
    near the goal is this times the distance to it (m/s per m), so the vehicle slows into the
    acceptance circle. max_horizontal_effort: None = the vehicle's.
    """

    rate_hz: float = 50.0
    message: str = "rc"
    controller: str = "ladrc"
    gcs_sysid: int = 255
    gcs_timeout_s: float = 5.0
    gcs_loss_action: str = "hold"
    vehicle: str = "bluerov2-heavy"
    b0_scale: float = 1.0
    speed_kp: float = 1.0
    speed_ki: float = 0.5
    speed_imax: float = 0.3
    approach_gain_1_s: float = 0.5
    min_speed_m_s: float = 0.1
    max_horizontal_effort: float | None = None
    # Thruster deadband inverse on the horizontal group (yaw, forward, lateral), as control's bench:
    # the T200's +-28 us at a full pack = 0.07 effort, ramped in over 0.01 (0 turns it off).
    deadband_effort: float = 0.07
    deadband_ramp: float = 0.01


def make_controller(kind: str, axis: str, vehicle: VehicleControl | None = None, b0_scale: float = 1.0):
    """The default controller of ``kind`` (ladrc, nladrc, pid) for ``axis`` with ``vehicle``'s b0
    (default: the BlueROV2 Heavy's) times ``b0_scale`` (companion.control)."""
    from companion.control import make_controller as make

    v = vehicle or vehicle_control("bluerov2-heavy")
    p = v.plant(axis)
    return make(kind, axis, AxisPlant(axis=axis, inertia=p.inertia, force_per_effort=p.force_per_effort * b0_scale))


class AdrcExecutor(FlightExecutor):
    """Fly the route in MANUAL with the companion's own attitude/depth control over RC overrides."""

    name = "adrc"
    link_loss_note = ("overrides stopped (the autopilot's pilot-input failsafe acts after FS_PILOT_TIMEOUT, "
                      "FS_PILOT_INPUT says how)")

    def __init__(self, *args, adrc: AdrcSettings = AdrcSettings(), on_control: Callable | None = None,
                 controllers: dict | None = None, **kw) -> None:
        """``controllers`` (axis -> object with update/reset/disturbance) replaces the defaults;
        ``on_control(axis, reference, measurement, eso, output, detail=...)`` is told every step
        (the log; ``detail``: :func:`control_detail`)."""
        super().__init__(*args, **kw)
        self.adrc = adrc
        self.on_control = on_control
        hz = adrc.rate_hz
        for mid in (mavlink.MAVLINK_MSG_ID_ATTITUDE, mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED):
            self.streams_hz[mid] = hz
        self.vehicle = vehicle_control(adrc.vehicle)
        self.controllers = controllers or {axis: make_controller(adrc.controller, axis, self.vehicle, adrc.b0_scale)
                                           for axis in self.vehicle.axes}
        # b0 follows the operating point where the input gain does (yaw: the forward effort)
        self._schedule_yaw = controllers is None
        self._speed_integral = 0.0
        self.period_s = 1.0 / hz
        self.overriding = False
        self.guidance: LosGuidance | None = None
        self.route: Route | None = None
        self.depth_ref_m = 0.0
        self.at_goal = False
        self.gcs_last_s: float | None = None
        self.overrides_sent = 0
        self.steps = 0
        self._last_t: float | None = None
        self._next_t = 0.0
        self._fresh = False
        self._yaw_unwrapped = 0.0
        self.efforts: dict[str, float] = {}
        self.speed_ref_m_s = 0.0
        """The last step's horizontal speed reference (m/s, towards the line-of-sight target)."""

    # -- inputs --------------------------------------------------------------------------------------
    def on_gcs_heartbeat(self, sysid: int, now: float) -> None:
        """A HEARTBEAT from a ground station (any link): only SYSID_MYGCS counts, as in ArduSub."""
        if sysid == self.adrc.gcs_sysid:
            self.gcs_last_s = now

    @property
    def gcs_lost(self) -> bool:
        return self.gcs_last_s is not None and self.now - self.gcs_last_s > self.adrc.gcs_timeout_s

    def handle(self, msg, changed) -> None:
        if "attitude" in changed:
            self._fresh = True

    def tick(self, now: float) -> list:
        """Step the loop once on the newest ATTITUDE (a backlog of samples gives one step, not a burst)."""
        if self._fresh and self.overriding and self.link_alive() and not self.done:
            self._fresh = False
            self._step()
        return super().tick(now)

    def _step(self) -> None:
        t = self.state.attitude_boot_ms / 1000.0
        if self._last_t is None:
            dt = self.period_s
        elif t + 0.25 * self.period_s < self._next_t:
            return  # telemetry faster than the loop: wait for the next slot
        else:
            dt = t - self._last_t
        self._next_t = t + self.period_s if self._last_t is None or self._next_t + self.period_s <= t \
            else self._next_t + self.period_s
        self._last_t = t
        self.emit(self._override(self._control(dt if dt > 0 else self.period_s)))

    def stop(self, reason: str, *, neutral: bool = False) -> list:
        was_overriding = self.overriding
        self.overriding = False
        out = super().stop(reason, neutral=neutral)
        if neutral and was_overriding:
            out.append(self._override(None))
        return out

    # -- control -------------------------------------------------------------------------------------
    def _engage(self) -> None:
        """Bumpless start: every controller from where its axis is, output 0."""
        st = self.state
        self._yaw_unwrapped = st.yaw_rad
        meas = self._measurements()
        for axis, c in self.controllers.items():
            c.reset(meas[axis])
        self._speed_integral = 0.0
        self.efforts = {}
        self._last_t = None
        self._fresh = False
        self.overriding = True

    def _measurements(self) -> dict[str, float]:
        """Axis -> what its controller measures (rad, m positive down; yaw unwrapped)."""
        st = self.state
        return {"yaw": self._yaw_unwrapped, "depth": st.depth_m or 0.0, "roll": st.roll_rad, "pitch": st.pitch_rad}

    def _control(self, dt: float) -> dict[str, float]:
        """One step: efforts (-1..1) for roll, pitch, yaw, throttle, forward, lateral."""
        st, a = self.state, self.adrc
        # Continuous yaw: the controllers never see the +-pi jump.
        self._yaw_unwrapped += wrap_pi(st.yaw_rad - self._yaw_unwrapped)
        sp = self.guidance.update(st.north_m, st.east_m)
        gn, ge, _ = self.route.goal_ned
        to_goal = math.hypot(gn - st.north_m, ge - st.east_m)
        near_depth = st.depth_m is not None and abs(st.depth_m - self.depth_ref_m) <= max(
            0.5, self.route.acceptance_radius_m)
        if sp.done and near_depth:
            self.at_goal = True
        yaw_ref = self._yaw_unwrapped + wrap_pi(sp.yaw_rad - self._yaw_unwrapped)
        refs = {"yaw": yaw_ref, "depth": self.depth_ref_m, "roll": 0.0, "pitch": 0.0}
        measured = self._measurements()
        if self._schedule_yaw:
            self.controllers["yaw"].schedule_b0(self.vehicle.yaw_b0(self.efforts.get("forward", 0.0)) * a.b0_scale)
        out: dict[str, float] = {}
        for axis, c in self.controllers.items():
            meas = measured[axis]
            u = clamp(float(c.update(refs[axis], meas, dt)), -1.0, 1.0)
            out[axis] = u
            if self.on_control is not None:
                snap = c.snapshot() if hasattr(c, "snapshot") else None
                eso = tuple(getattr(snap, "eso", ()))
                self.on_control(axis, refs[axis], meas, eso, u, detail=control_detail(c, snap))
        # Horizontal: speed towards the LOS target, slowing into the goal, in body axes.
        speed = clamp(a.approach_gain_1_s * to_goal, a.min_speed_m_s, self.route.cruise_speed_m_s)
        if sp.done:
            speed = 0.0
        bearing = math.atan2(sp.east_m - st.east_m, sp.north_m - st.north_m)
        heading_err = wrap_pi(sp.yaw_rad - st.yaw_rad)
        speed *= max(0.0, math.cos(heading_err))  # turn first, then go
        rel = bearing - st.yaw_rad
        u_ref, v_ref = speed * math.cos(rel), speed * math.sin(rel)
        self.speed_ref_m_s = speed
        c, s = math.cos(st.yaw_rad), math.sin(st.yaw_rad)
        u = st.vn_m_s * c + st.ve_m_s * s
        v = -st.vn_m_s * s + st.ve_m_s * c
        lim = a.max_horizontal_effort if a.max_horizontal_effort is not None else self.vehicle.max_horizontal_effort
        ff = self.vehicle.forward_effort_for
        e_u = u_ref - u
        raw = ff(u_ref) + a.speed_kp * e_u + self._speed_integral
        forward = clamp(raw, -lim, lim)
        if forward == raw or (self._speed_integral > 0.0 > e_u) or (self._speed_integral < 0.0 < e_u):
            # anti-windup: the integral only grows while the effort is not limited
            self._speed_integral = clamp(self._speed_integral + a.speed_ki * e_u * dt, -a.speed_imax, a.speed_imax)
        lateral = clamp(ff(v_ref) + a.speed_kp * (v_ref - v), -lim, lim)
        self.steps += 1
        efforts = {"forward": forward, "lateral": lateral}
        for axis, u in out.items():
            name, sign = AXIS_EFFORT[axis]  # e.g. depth (positive down) drives throttle (+1 up) negated
            efforts[name] = sign * u
        if a.deadband_effort > 0:
            efforts = deadband_inverse(efforts, a.deadband_effort, a.deadband_ramp)
        self.efforts = efforts
        return efforts

    def _override(self, efforts: dict[str, float] | None):
        """The pilot-input message for ``efforts`` (None: neutral sticks)."""
        self.overrides_sent += 1
        return pilot_input(efforts or {}, message=self.adrc.message, target_system=self.target[0],
                           target_component=self.target[1])

    # -- the flight ----------------------------------------------------------------------------------
    def fly(self, route: Route):
        st = self.state
        self.route = route
        yield from self.wait(lambda: st.local_ned is not None and st.attitude_boot_ms is not None, 3.0)
        self.guidance = LosGuidance([(n, e) for n, e, _ in route.waypoints_ned],
                                    LosParams(lookahead_m=self.settings.lookahead_m,
                                              acceptance_radius_m=route.acceptance_radius_m))
        self.depth_ref_m = route.goal_ned[2]
        yield from self.set_mode("MANUAL")
        yield from self.arm()
        self.expected_mode = MODES["MANUAL"]
        self._engage()
        self.log(f"ADRC: flying in MANUAL, {self.adrc.controller} at {self.adrc.rate_hz:g} Hz, pilot input as "
                 f"system {self.adrc.gcs_sysid}", gcs=True)
        deadline = self.now + self.settings.mission_timeout_s
        while not self.at_goal:
            if not self.link_alive():
                self.overriding = False
                self.log("ADRC: autopilot link lost: overrides stopped", "warning")
                yield from self.wait(self.link_alive)
                if self.settings.on_link_loss == "hold" and self.state.armed:
                    self.emit(self._override(None))  # neutral sticks before the hold mode takes over
                self.after_link_loss(deadline, "overrides")
                self._engage()
                continue
            self.check_flying(deadline)
            if self.gcs_lost:
                yield from self._on_gcs_loss()
            yield from self.wait(lambda: self.at_goal or not self.link_alive() or self.gcs_lost or not st.armed, 0.1)
        self.overriding = False
        self.emit(self._override(None))
        self.log("ADRC: at the goal: neutral sticks, handing over to the autopilot to hold")
        try:
            yield from self.set_mode("POSHOLD")
        except ExecutorError:
            yield from self.set_mode("ALT_HOLD")

    def _on_gcs_loss(self):
        action = self.adrc.gcs_loss_action
        self.overriding = False
        self.emit(self._override(None))
        lost = f"ground station {self.adrc.gcs_sysid} lost (> {self.adrc.gcs_timeout_s:g} s)"
        self.log(f"{lost}: {action}", "warning", gcs=True)
        if action == "hold":
            yield from self.set_mode("ALT_HOLD")
            raise ExecutorError(f"{lost}: holding depth (ALT_HOLD)")
        if action == "surface":
            yield from self.set_mode("SURFACE")
            raise ExecutorError(f"{lost}: surfacing (SURFACE)")
        raise ExecutorError(f"{lost}: stopped overriding (the autopilot's failsafes decide)")


def control_detail(controller, snap) -> dict:
    """What explains a controller's step in the log: the shaped reference (``tracked_reference``),
    the disturbance estimate (``disturbance``, axis units / s^2: the ESO's z3, 0 for a PID) and its
    effort (``disturbance_effort`` = -z3 / b0: what the law spends against it), the effort before
    (``raw_output``) and after (``output``) the controller's limit, ``saturated``, and the ``b0`` in
    use (scheduled)."""
    if snap is None:
        return {}
    b0 = getattr(controller, "b0", None)
    return {"tracked_reference": snap.tracked_reference, "disturbance": snap.disturbance,
            "disturbance_effort": -snap.disturbance / b0 if b0 else 0.0, "raw_output": snap.raw_output,
            "saturated": bool(snap.saturated), "b0": b0 if b0 is not None else math.nan}


# -- pilot-input messages (pure) ---------------------------------------------------------------------
INPUTS = ("pitch", "roll", "throttle", "yaw", "forward", "lateral")


def pilot_input(efforts: dict[str, float], *, message: str = "rc", target_system: int = 1,
                target_component: int = 1):
    """The pilot-input message for ``efforts`` (ArduSub input name -> -1..1; missing = neutral).

    ``rc``: RC_CHANNELS_OVERRIDE with every channel set: 1..6 driven (1500 neutral), 7..18
    UINT16_MAX ("ignore"), never 0. ``manual_control``: MANUAL_CONTROL x, y, z (0..1000, 500
    neutral), r and the s (pitch) / t (roll) extensions; ArduSub scales these by its joystick
    gain (JS_GAIN_DEFAULT 0.5: +-200 us), so they carry less authority than overrides.
    """
    e = {}
    for name in INPUTS:
        v = float(efforts.get(name, 0.0))
        e[name] = clamp(v, -1.0, 1.0) if math.isfinite(v) else 0.0
    if message == "manual_control":
        def axis(name: str) -> int:
            return int(round(e[name] * 1000))

        return mavlink.MAVLink_manual_control_message(
            target_system, axis("forward"), axis("lateral"), 500 + int(round(e["throttle"] * 500)), axis("yaw"), 0,
            buttons2=0, enabled_extensions=0b11, s=axis("pitch"), t=axis("roll"))
    chans = effort_channels(e)
    return mavlink.MAVLink_rc_channels_override_message(target_system, target_component, *chans)
