"""GUIDED: GUIDED mode, arm, stream SET_POSITION_TARGET_LOCAL_NED look-ahead targets to the goal.

Line-of-sight guidance (:class:`~companion.executors.guidance.LosGuidance`) gives the target point
and heading each period (``setpoint_rate_hz`` of the injected clock). While the autopilot's
heartbeat is lost no setpoint is sent; when it is back they resume, or the vehicle holds position
(``on_link_loss``: resume, hold). Setpoints never get an ACK.
"""

from __future__ import annotations

from companion.executors.base import FlightExecutor, Route, mission_to_local
from companion.mavlink.link import mavlink
from companion.executors.guidance import LosGuidance, LosParams
from companion.vehicle_state import MODES

# Position-only + yaw SET_POSITION_TARGET type mask: ignore velocity, acceleration, yaw rate.
TYPE_MASK_POS_YAW = (mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
                     | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
                     | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
                     | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)


def position_target(state, x_m: float, y_m: float, depth_m: float, yaw_rad: float):
    """SET_POSITION_TARGET_LOCAL_NED (autopilot local frame, +z down) with position and yaw."""
    ts, tc = (state.sysid or 1), state.compid
    return mavlink.MAVLink_set_position_target_local_ned_message(
        state.time_boot_ms, ts, tc, mavlink.MAV_FRAME_LOCAL_NED, TYPE_MASK_POS_YAW,
        x_m, y_m, depth_m, 0, 0, 0, 0, 0, 0, yaw_rad, 0)


class GuidedExecutor(FlightExecutor):
    """Stream look-ahead position targets in GUIDED until at the goal (horizontal and depth)."""

    name = "guided"
    link_loss_note = "setpoints stopped (the autopilot holds its last target)"

    def __init__(self, *args, **kw) -> None:
        super().__init__(*args, **kw)
        self.setpoints_sent = 0

    def _send_target(self, north_m: float, east_m: float, depth_m: float, yaw_rad: float) -> None:
        x, y = mission_to_local(self.state, self.mission_origin, north_m, east_m)
        self.emit(position_target(self.state, x, y, depth_m, yaw_rad))
        self.setpoints_sent += 1

    def guidance_for(self, waypoints_ned, acceptance_radius_m: float) -> LosGuidance:
        """Line-of-sight guidance along ``waypoints_ned`` ((north, east, depth) metres); the depth
        of each point is kept for :meth:`depth_target`."""
        self._point_depths = {(float(w[0]), float(w[1])): float(w[2]) for w in waypoints_ned}
        return LosGuidance([(w[0], w[1]) for w in waypoints_ned],
                           LosParams(lookahead_m=self.settings.lookahead_m, acceptance_radius_m=acceptance_radius_m))

    def depth_target(self, guidance: LosGuidance, default_m: float) -> float:
        """The depth (m) to hold on the current segment: its end point's (a planned climb over a
        low obstacle, or to keep the altitude over a shoal, is flown on the way to it)."""
        k = min(guidance.segment + 1, len(guidance.points) - 1)
        n, e = guidance.points[k]
        return self._point_depths.get((float(n), float(e)), default_m)

    def steer(self) -> tuple[float, float] | None:
        """Called every setpoint period before the target is computed: a subclass may swap
        :attr:`guidance` (a new path) or return a point (north_m, east_m) to hold at instead."""
        return None

    def fly(self, route: Route):
        st = self.state
        yield from self.wait(lambda: st.local_ned is not None, 3.0)
        self.guidance = guidance = self.guidance_for(route.waypoints_ned, route.acceptance_radius_m)
        depth = route.goal_ned[2]
        yield from self.set_mode("GUIDED")
        # GUIDED position targets are flown at the waypoint speed: set it to the mission's cruise
        # speed, as the AUTO mission's DO_CHANGE_SPEED item does (WPNAV_SPEED may exceed what the
        # vehicle can reach, which winds up its velocity loop and overshoots corners).
        result = yield from self.command(mavlink.MAV_CMD_DO_CHANGE_SPEED, 1, route.cruise_speed_m_s, -1)
        if not result.accepted:
            self.log(f"DO_CHANGE_SPEED {route.cruise_speed_m_s:g} m/s: {result.name}; "
                     "flying at the autopilot's WPNAV_SPEED", "warning")
        yield from self.arm()
        self.expected_mode = MODES["GUIDED"]
        period = 1.0 / self.settings.setpoint_rate_hz
        deadline = self.now + self.settings.mission_timeout_s
        next_t = self.now
        while True:
            if not self.link_alive():
                # The run loop's watchdog already said so (STATUSTEXT + log line).
                yield from self.wait(self.link_alive)
                self.after_link_loss(deadline, "setpoints")
                next_t = self.now
                continue
            self.check_flying(deadline)
            hold = self.steer()
            if hold is not None:  # a subclass holds here (its reason said once, by itself)
                self._send_target(hold[0], hold[1], depth, st.yaw_rad or 0.0)
                next_t = max(next_t + period, self.now)
                yield from self.wait(lambda: not self.link_alive(), next_t - self.now)
                continue
            guidance = self.guidance  # a subclass may have swapped the path (replanning)
            sp = guidance.update(st.north_m, st.east_m)
            depth = self.depth_target(guidance, route.goal_ned[2])
            near_depth = st.depth_m is not None and abs(st.depth_m - depth) <= max(0.5, route.acceptance_radius_m)
            if sp.done and near_depth:
                self._send_target(float(guidance.goal[0]), float(guidance.goal[1]), depth, sp.yaw_rad)
                return
            self._send_target(sp.north_m, sp.east_m, depth, sp.yaw_rad)
            next_t += period
            if next_t < self.now - period:
                next_t = self.now  # fell behind (a stall): do not catch up in a burst
            yield from self.wait(lambda: not self.link_alive(), next_t - self.now)
