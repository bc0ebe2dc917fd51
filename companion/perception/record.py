"""What the vehicle saw, into the MCAP log: raw pings, echo points, the occupancy grid.

Topics: ``/sonar/ping`` (companion.SonarPing: each ping's samples and the pose it was placed
with), ``/sonar/points`` (foxglove.PointCloud of the echoes, frame ``ned``) and ``/sonar/grid``
(foxglove.Grid of the occupancy probability, 0..100), the last two at most once a second, so
Foxglove shows the map as the vehicle built it beside ``/planner/grid`` (the map it started with).
"""

from __future__ import annotations

import base64

from companion.recording import foxglove, schemas


def record_sonar(recorder, pings, view, now_s: float, *, full: bool) -> None:
    """Log ``pings`` (placed by ``view``, a :class:`~companion.executors.replan.SonarView`);
    with ``full`` also the echo points since the last full record and the grid."""
    t_ns = recorder.now() if hasattr(recorder, "now") else int(now_s * 1e9)
    for ping in pings:
        pose = view.poses.at(ping.time_s)
        payload = {"time_s": ping.time_s, "angle_grad": ping.angle_grad, "bin_m": ping.bin_m,
                   "gain_setting": ping.gain_setting, "samples": base64.b64encode(ping.samples.tobytes()).decode()}
        if pose is not None:
            payload["pose"] = {"north_m": pose.north_m, "east_m": pose.east_m, "depth_m": pose.depth_m,
                               "yaw_rad": pose.yaw_rad}
        recorder.record_json("/sonar/ping", payload, schema_name="companion.SonarPing",
                             schema=schemas.SONAR_PING_SCHEMA, t_ns=t_ns)
    if not full:
        return
    depth = view.poses.at(now_s)
    down = depth.depth_m if depth is not None else 0.0
    points = [(n, e, down) for n, e in view.take_points()]
    recorder.record_json("/sonar/points", foxglove.point_cloud_message(points, t_ns), schema_name="foxglove.PointCloud",
                         t_ns=t_ns)
    recorder.record_json("/sonar/grid", foxglove.occupancy_message(view.grid.probability(), view.grid.cell_size_m,
                                                                    t_ns), schema_name="foxglove.Grid", t_ns=t_ns)
