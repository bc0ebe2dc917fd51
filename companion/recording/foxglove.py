"""Foxglove messages as plain dicts (JSON encoding): times, poses, transforms, log lines, location,
the planner's grid and 3D scene. Pure functions; the schemas are in :mod:`companion.recording.schemas`.

Frames: ``world`` (x east, y north, z up, Foxglove's convention) and ``ned`` (x north, y east,
z down, origin at the map's south-west corner at the surface); :data:`NED_IN_WORLD` is the
rotation between them, so Foxglove's 3D panel shows the NED data upright.
"""

from __future__ import annotations

import base64
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from companion.planning.geo import cell_to_ned

_SQRT_HALF = math.sqrt(0.5)
# Rotation of the NED frame inside Foxglove's z-up "world" frame (and of a grid's x=east, y=north
# plane inside NED): a half turn about the (1, 1, 0) axis swaps x and y and flips z.
NED_IN_WORLD = {"x": _SQRT_HALF, "y": _SQRT_HALF, "z": 0.0, "w": 0.0}

LEVELS = {"debug": 1, "info": 2, "notice": 2, "warning": 3, "warn": 3, "error": 4, "critical": 5, "fatal": 5}
"""Level names -> foxglove.Log level (0 unknown)."""
SEVERITY_TO_LEVEL = {0: 5, 1: 5, 2: 5, 3: 4, 4: 3, 5: 2, 6: 2, 7: 1}
"""MAV_SEVERITY (0 emergency .. 7 debug) -> foxglove.Log level."""

STATIC_TF_TOPIC = "/tf_static"
"""Topic of transforms that never change (``world`` -> ``ned``), apart from the moving ones on ``/tf``."""

_IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}


def foxglove_time(t_ns: int) -> dict[str, int]:
    """ns since the Unix epoch -> foxglove Time {sec, nsec}."""
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def quaternion_from_euler(roll_rad: float, pitch_rad: float, yaw_rad: float) -> dict[str, float]:
    """ZYX (yaw, pitch, roll) Euler angles of the body frame in NED -> quaternion {x, y, z, w}."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return {
        "x": sr * cp * cy - cr * sp * sy,
        "y": cr * sp * cy + sr * cp * sy,
        "z": cr * cp * sy - sr * sp * cy,
        "w": cr * cp * cy + sr * sp * sy,
    }


def pose_in_frame(t_ns: int, position: dict[str, float], orientation: dict[str, float],
                  frame_id: str = "ned") -> dict[str, Any]:
    """foxglove.PoseInFrame."""
    return {"timestamp": foxglove_time(t_ns), "frame_id": frame_id,
            "pose": {"position": position, "orientation": orientation}}


def frame_transform(t_ns: int, parent: str, child: str, translation: dict[str, float],
                    rotation: dict[str, float]) -> dict[str, Any]:
    """foxglove.FrameTransform ``parent`` -> ``child``."""
    return {"timestamp": foxglove_time(t_ns), "parent_frame_id": parent, "child_frame_id": child,
            "translation": translation, "rotation": rotation}


def world_to_ned(t_ns: int) -> dict[str, Any]:
    """The static transform ``world`` -> ``ned`` (same origin, axes turned)."""
    return frame_transform(t_ns, "world", "ned", {"x": 0.0, "y": 0.0, "z": 0.0}, NED_IN_WORLD)


def log_message(t_ns: int, level: int, message: str, name: str) -> dict[str, Any]:
    """foxglove.Log (``level`` as foxglove's: 1 debug .. 5 fatal)."""
    return {"timestamp": foxglove_time(t_ns), "level": level, "message": message, "name": name,
            "file": "", "line": 0}


def location_fix(t_ns: int, lat_deg: float, lon_deg: float, alt_m: float) -> dict[str, Any]:
    """foxglove.LocationFix of ``base_link`` (no covariance)."""
    return {"timestamp": foxglove_time(t_ns), "frame_id": "base_link", "latitude": lat_deg,
            "longitude": lon_deg, "altitude": alt_m, "position_covariance": [0.0] * 9,
            "position_covariance_type": 0}


def grid_message(grid: Any, t_ns: int) -> dict[str, Any]:
    """foxglove.Grid of the inflated occupancy (0 free, 100 obstacle, 50 inflation margin): columns
    run east, rows north from the south-west corner (data row 0 = the map's southern row)."""
    occ = np.asarray(grid.occupied, bool)[::-1]
    infl = np.asarray(grid.inflated, bool)[::-1]
    values = np.where(occ, 100, np.where(infl, 50, 0)).astype(np.uint8)
    return {
        "timestamp": foxglove_time(t_ns), "frame_id": "ned",
        "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": NED_IN_WORLD},
        "column_count": int(values.shape[1]),
        "cell_size": {"x": float(grid.cell_size_m), "y": float(grid.cell_size_m)},
        "row_stride": int(values.shape[1]), "cell_stride": 1,
        "fields": [{"name": "occupancy", "offset": 0, "type": 1}],  # NumericType UINT8
        "data": base64.b64encode(values.tobytes()).decode(),
    }


MAX_SCENE_CUBES = 20_000
"""Above this many obstacle cells the scene leaves the cubes out (the grid still shows them)."""


def scene_message(grid: Any, path_ned: Sequence[Sequence[float]], waypoints: Sequence[Sequence[float]],
                  t_ns: int) -> dict[str, Any]:
    """foxglove.SceneUpdate: obstacles as cubes (cell centres, frame ``ned``), the planned path
    (north, east, down points) as a line strip and the waypoints as spheres."""
    stamp = foxglove_time(t_ns)

    def entity(eid: str, **prims: Any) -> dict[str, Any]:
        return {"timestamp": stamp, "frame_id": "ned", "id": eid, "lifetime": {"sec": 0, "nsec": 0},
                "frame_locked": False, "metadata": [], "arrows": [], "cubes": [], "spheres": [], "cylinders": [],
                "lines": [], "triangles": [], "texts": [], "models": [], **prims}

    entities = []
    if grid is not None:
        rows_idx, cols_idx = np.nonzero(np.asarray(grid.occupied, bool))
        if len(rows_idx) <= MAX_SCENE_CUBES:
            size = float(grid.cell_size_m)
            north, east = cell_to_ned(rows_idx, cols_idx, grid.rows, size)
            cubes = [{"pose": {"position": {"x": n, "y": e, "z": 0.0}, "orientation": _IDENTITY},
                      "size": {"x": size, "y": size, "z": 0.2 * size}, "color": {"r": 0.5, "g": 0.5, "b": 0.5, "a": 0.8}}
                     for n, e in zip(np.atleast_1d(north).tolist(), np.atleast_1d(east).tolist())]
            entities.append(entity("obstacles", cubes=cubes))
    origin_pose = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": _IDENTITY}
    if path_ned:
        entities.append(entity("planned_path", lines=[{
            "type": 0, "pose": origin_pose, "thickness": 0.1, "scale_invariant": False,
            "points": [{"x": n, "y": e, "z": d} for n, e, d in path_ned],
            "color": {"r": 0.1, "g": 0.6, "b": 1.0, "a": 1.0}, "colors": [], "indices": []}]))
    if waypoints:
        entities.append(entity("waypoints", spheres=[{
            "pose": {"position": {"x": w[0], "y": w[1], "z": w[2] if len(w) > 2 else 0.0}, "orientation": _IDENTITY},
            "size": {"x": 0.4, "y": 0.4, "z": 0.4}, "color": {"r": 1.0, "g": 0.5, "b": 0.0, "a": 1.0}}
            for w in waypoints]))
    return {"deletions": [], "entities": entities}


def path_cells_to_ned(path_cells: Sequence[tuple[int, int]], rows: int, cell_size_m: float,
                      depth_m: float) -> list[list[float]]:
    """Cell centres of a path -> [north_m, east_m, down_m] points at ``depth_m``."""
    if not path_cells:
        return []
    north, east = cell_to_ned([r for r, _ in path_cells], [c for _, c in path_cells], rows, cell_size_m)
    return [[n, e, float(depth_m)] for n, e in zip(np.atleast_1d(north).tolist(), np.atleast_1d(east).tolist())]


def occupancy_message(probability: np.ndarray, cell_size_m: float, t_ns: int) -> dict[str, Any]:
    """foxglove.Grid of an occupancy probability grid (``[rows, cols]``, row 0 = north, 0..1) as
    0..100, laid out as :func:`grid_message` (data row 0 = the southern row)."""
    values = np.clip(np.rint(np.asarray(probability, dtype=float)[::-1] * 100.0), 0, 100).astype(np.uint8)
    return {
        "timestamp": foxglove_time(t_ns), "frame_id": "ned",
        "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": NED_IN_WORLD},
        "column_count": int(values.shape[1]),
        "cell_size": {"x": float(cell_size_m), "y": float(cell_size_m)},
        "row_stride": int(values.shape[1]), "cell_stride": 1,
        "fields": [{"name": "occupancy", "offset": 0, "type": 1}],  # NumericType UINT8
        "data": base64.b64encode(values.tobytes()).decode(),
    }


def point_cloud_message(points_ned: Sequence[Sequence[float]], t_ns: int) -> dict[str, Any]:
    """foxglove.PointCloud of points (north_m, east_m, down_m) in frame ``ned``: x, y, z float32."""
    pts = np.asarray(points_ned, dtype=np.float32).reshape(-1, 3)
    return {
        "timestamp": foxglove_time(t_ns), "frame_id": "ned",
        "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": _IDENTITY},
        "point_stride": 12,
        "fields": [{"name": "x", "offset": 0, "type": 7}, {"name": "y", "offset": 4, "type": 7},
                   {"name": "z", "offset": 8, "type": 7}],  # NumericType FLOAT32
        "data": base64.b64encode(pts.tobytes()).decode(),
    }
