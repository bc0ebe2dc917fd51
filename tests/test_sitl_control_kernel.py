"""The autopilot's compiled control arithmetic (sitl.autopilot.control_kernel): Python's rounding
where numba's would differ, the one-call waypoint step against the controllers run one by one, and
parameters taking effect mid-flight."""

from __future__ import annotations

import math

import pytest

from sitl.autopilot import control_kernel as K
from sitl.autopilot.context import ModeContext
from sitl.autopilot.controllers import DepthController, HorizontalController, MotorCommand
from sitl.autopilot.events import EventSink
from sitl.autopilot.modes.nav import YAW_TO_TARGET_MIN_M, NavMode
from sitl.autopilot.navigation import WaypointNav
from sitl.autopilot.params import Params
from sitl.autopilot.state import Estimate, GuidedTarget, PilotInput


def test_hypot_is_rounded_as_python_rounds_it(rng):
    # libm's hypot (what numba calls) differs from CPython's in ~1 case in 200
    n = 20000
    scales = 10.0 ** rng.integers(-8, 8, size=n)
    xs = (rng.normal(size=n) * scales).tolist()
    ys = (rng.normal(size=n) * scales * rng.choice([1e-9, 1e-3, 1.0, 1e3], size=n)).tolist()
    assert [K.py_hypot(x, y) for x, y in zip(xs, ys)] == [math.hypot(x, y) for x, y in zip(xs, ys)]
    for x, y in [(0.0, 0.0), (-0.0, 3.0), (3.0, -4.0), (math.inf, 1.0), (1.0, -math.inf), (5e-324, 1e-320),
                 (1e308, 1e308)]:
        assert K.py_hypot(x, y) == math.hypot(x, y)
    assert math.isnan(K.py_hypot(math.nan, 1.0))


def test_the_navigator_squares_and_measures_as_python_does(rng):
    # Python's x ** 2 is libm's pow(x, 2.0), not x * x (they differ in ~1 case in 1000)
    nav = WaypointNav()
    nav.set_destination(origin_ne=(0.0, 0.0), north_m=30.0, east_m=-12.0, depth_m=5.0, speed_m_s=1.0,
                        accel_m_s2=2.5, pos_p=1.0)
    for north, east, depth in rng.normal(0.0, 20.0, size=(20000, 3)).tolist():
        t = nav.update(north, east, depth)
        assert t.horizontal_distance_m == math.hypot(30.0 - north, -12.0 - east)
        assert t.distance_m == math.sqrt(t.horizontal_distance_m * t.horizontal_distance_m + (5.0 - depth) ** 2)


def _context() -> ModeContext:
    return ModeContext(Params(), est=Estimate(), pilot=PilotInput(), guided=GuidedTarget(), events=EventSink())


def _one_by_one(mode: NavMode, dt: float) -> MotorCommand:
    """The waypoint step composed of the navigator's and the controllers' own methods."""
    ctx, e, p = mode.ctx, mode.ctx.est, mode.ctx.params.values
    ne, vel = (e.north_m, e.east_m), (e.vn_m_s, e.ve_m_s)
    if mode.nav_active:
        t = ctx.nav.update(e.north_m, e.east_m, e.depth_m)
        mode.last_nav = t
        if mode.fixed_yaw is not None:
            mode.yaw_target = mode.fixed_yaw
        elif t.horizontal_distance_m > YAW_TO_TARGET_MIN_M:
            mode.yaw_target = t.bearing_rad
        fwd, lat = ctx.xy.update(target_ne_m=(t.north_m, t.east_m), ne_m=ne, vel_ne_m_s=vel, yaw_rad=e.yaw_rad,
                                 dt=dt, vel_ff_ne_m_s=(t.vn_ff_m_s, t.ve_ff_m_s),
                                 speed_max_cm_s=ctx.wp_speed_cm_s * 1.5)
        depth_target = t.depth_m
    else:
        fwd, lat = ctx.xy.update(target_ne_m=mode.xy_target, ne_m=ne, vel_ne_m_s=vel, yaw_rad=e.yaw_rad, dt=dt)
        depth_target = mode.depth_target_m
    thr = ctx.zc.update(target_depth_m=depth_target, depth_m=e.depth_m, down_speed_m_s=e.vd_m_s, dt=dt,
                        speed_up_cm_s=p["WPNAV_SPEED_UP"], speed_dn_cm_s=p["WPNAV_SPEED_DN"])
    r, pi, y = ctx.att.update(roll_target_rad=0.0, pitch_target_rad=0.0, yaw_target_rad=mode.yaw_target,
                              roll_rad=e.roll_rad, pitch_rad=e.pitch_rad, yaw_rad=e.yaw_rad, p_rad_s=e.p_rad_s,
                              q_rad_s=e.q_rad_s, r_rad_s=e.r_rad_s, dt=dt)
    return MotorCommand(roll=r, pitch=pi, yaw=y, throttle=thr, forward=fwd, lateral=lat)


@pytest.mark.parametrize("case", ["leg", "fixed_heading", "hold", "no_heading", "no_targets"])
def test_the_one_call_waypoint_step_is_the_controllers_one_by_one(rng, case):
    fused, reference = NavMode(_context()), NavMode(_context())
    for mode in (fused, reference):
        mode.enter()
        if case in ("leg", "fixed_heading"):
            mode.start_waypoint(25.0, -8.0, 6.0, yaw_rad=0.7 if case == "fixed_heading" else None)
        if case == "no_heading":
            mode.yaw_target = None
        if case == "no_targets":
            mode.xy_target = mode.depth_target_m = None
    for _ in range(300):
        n, e, d, yaw, vn, ve, vd, roll, pitch, p, q, r = rng.normal(0.0, [10, 10, 3, 2, 1, 1, 0.3, 0.2, 0.2, 0.5,
                                                                          0.5, 0.5]).tolist()
        for mode in (fused, reference):
            mode.ctx.est = Estimate(north_m=n, east_m=e, depth_m=d, yaw_rad=yaw, vn_m_s=vn, ve_m_s=ve, vd_m_s=vd,
                                    roll_rad=roll, pitch_rad=pitch, p_rad_s=p, q_rad_s=q, r_rad_s=r)
        assert fused._nav_update(0.01) == _one_by_one(reference, 0.01)
        assert fused.yaw_target == reference.yaw_target and fused.last_nav == reference.last_nav
        assert fused.ctx.block.tolist()[:K.B_OUT] == reference.ctx.block.tolist()[:K.B_OUT]


def test_parameters_set_in_flight_take_effect_at_the_next_step():
    for make, names in ((DepthController, K.Z_PARAMS), (HorizontalController, K.X_PARAMS)):
        for name in names:
            live, fresh = Params(), Params()
            ctl = make(live)
            live.set(name, live[name] * 1.5 + 0.1)
            fresh.set(name, live[name])
            assert ctl.slots.tolist() == make(fresh).slots.tolist()
