"""The recording API the companion types against: one protocol for both recorders.

:class:`~companion.recording.recorder.Recorder` (in process) and
:class:`~companion.recording.process.ProcessRecorder` (the writing in a child process) both
satisfy :class:`LogRecorder`; ``tests/test_recording_process.py`` checks that their signatures
match it, so the two cannot drift apart.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from pymavlink.dialects.v20 import ardupilotmega as mavlink


@runtime_checkable
class LogRecorder(Protocol):
    """One MCAP log of a run. Times are ns since the Unix epoch (default: the recorder's clock)."""

    path: Path | None
    frames_recorded: int

    @property
    def closed(self) -> bool: ...

    def now(self) -> int:
        """The recorder's clock: log time now."""
        ...

    def record_frame(self, link: str, direction: str, raw: bytes | bytearray,
                     msg: mavlink.MAVLink_message | None = None, t_ns: int | None = None) -> None:
        """One MAVLink frame seen on ``link``, ``direction`` ``"in"`` (received) or ``"out"`` (sent)."""
        ...

    def record_json(self, topic: str, payload: Mapping[str, Any], *, schema_name: str,
                    schema: Mapping[str, Any] | None = None, t_ns: int | None = None) -> None:
        """Any JSON payload on ``topic`` (schema registered once per ``schema_name``)."""
        ...

    def record_pose(self, *, north_m: float, east_m: float, down_m: float, roll_rad: float, pitch_rad: float,
                    yaw_rad: float, t_ns: int | None = None, topic: str = "/vehicle/pose",
                    child_frame: str = "base_link") -> None:
        """A pose in the ``ned`` frame (metres, radians)."""
        ...

    def record_event(self, text: str, level: str = "info", t_ns: int | None = None, name: str = "companion") -> None:
        """A log line on ``/log``."""
        ...

    def record_params(self, params: Mapping[str, float], t_ns: int | None = None,
                      types: Mapping[str, int] | None = None) -> None:
        """The vehicle's parameter set."""
        ...

    def record_mission(self, items: Sequence[Any], t_ns: int | None = None, mission_type: int = 0) -> None:
        """The vehicle's mission items (item 0 = home)."""
        ...

    def record_control(self, axis: str, reference: float, measurement: float, eso: Sequence[float],
                       output: float, t_ns: int | None = None, *, detail: Mapping[str, Any] | None = None) -> None:
        """One controller step of ``axis`` (``detail``: shaped reference, disturbance estimate, ...)."""
        ...

    def record_planner(self, *, result: Any = None, algorithm: str = "", grid: Any = None,
                       path_cells: Sequence[Sequence[int]] | None = None,
                       waypoints_ned: Sequence[Sequence[float]] = (), metrics: Mapping[str, Any] | None = None,
                       convergence: Sequence[float] | None = None, depth_m: float = 0.0,
                       t_ns: int | None = None) -> None:
        """A planner run: result, grid and scene."""
        ...

    def flush(self) -> None:
        """Write what was recorded out to the file now."""
        ...

    def close(self) -> None:
        """Finish the file (summary, footer). Idempotent."""
        ...
