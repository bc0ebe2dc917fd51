"""The emulator's ground-truth log: true pose, velocities, currents, thrust, power, collisions.

Written with the companion's MCAP :class:`~companion.recording.recorder.Recorder`, with the same
clock (wall time, ns since the Unix epoch) as the companion's log, so both files line up on one
timeline in Foxglove (open them together) or in a script. The simulation time stays in the payload.

Channels:
- ``/truth/pose`` (foxglove.PoseInFrame, frame ``ned``) and ``/tf`` ``ned`` -> ``truth_link``;
- ``/truth/state`` (``sitl.TruthState``): sim time, eta, nu, NED velocity, water current, thrust per
  thruster, wrench, electrical power, battery, distance, collisions, dangerous passes, clearance;
- ``/log`` (foxglove.Log): one line per new collision / dangerous pass / seabed contact;
- ``/truth/summary`` (``sitl.TruthSummary``): the emulator's final JSON summary, on close.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from companion.recording.recorder import Recorder
from companion.recording.schemas import free_object, generic_schema

_STATE_SCHEMA = generic_schema("sitl.TruthState", "emulator ground truth (NED metres, radians, body frame FRD)", {
    "time_s": {"type": "number", "description": "simulation time, s"},
    "eta": {"type": "array", "items": {"type": "number"}, "description": "north, east, down (m); roll, pitch, yaw (rad)"},
    "nu": {"type": "array", "items": {"type": "number"}, "description": "body u, v, w (m/s); p, q, r (rad/s)"},
    "velocity_ned_m_s": {"type": "array", "items": {"type": "number"}},
    "current_ned_m_s": {"type": "array", "items": {"type": "number"}, "description": "water current"},
    "thrust_n": {"type": "array", "items": {"type": "number"}, "description": "per thruster, N"},
    "wrench": {"type": "array", "items": {"type": "number"}, "description": "X, Y, Z (N); K, M, N (N m)"},
    "power_w": {"type": "number"},
    "battery": {"type": "object", "properties": {k: {"type": "number"} for k in (
        "voltage_v", "current_a", "consumed_mah", "consumed_wh", "remaining_pct")}},
    "distance_m": {"type": "number"}, "collisions": {"type": "integer"}, "dangerous_passes": {"type": "integer"},
    "seabed_contacts": {"type": "integer"}, "min_clearance_m": {"type": "number", "description": "null before any obstacle is near (inf)"},
})


class TruthLogger:
    """Samples a :class:`sitl.simulation.Simulation` into an MCAP at ``rate_hz`` of simulation time."""

    def __init__(self, recorder: Recorder, *, rate_hz: float = 20.0) -> None:
        self.recorder = recorder
        self.period_s = 1.0 / rate_hz
        self._next_s = 0.0
        self._counts = (0, 0, 0)

    @classmethod
    def open(cls, log_dir: str | Path, *, name: str = "sitl-truth", rate_hz: float = 20.0,
             clock: Callable[[], int] = time.time_ns) -> TruthLogger:
        """A logger writing ``{log_dir}/YYYYmmdd-HHMMSS-{name}.mcap``."""
        return cls(Recorder(log_dir, name=name, clock=clock, metadata={"source": "sitl ground truth"}),
                   rate_hz=rate_hz)

    def maybe_record(self, sim: Any, t_ns: int | None = None) -> bool:
        """Record if a sample period of simulation time has passed since the last sample, and
        always when a collision, dangerous pass or seabed contact was counted."""
        counts = (sim.collisions, sim.dangerous_passes, sim.seabed_contacts)
        if sim.time_s + 1e-9 < self._next_s and counts == self._counts:
            return False
        self.record(sim, t_ns)
        return True

    def record(self, sim: Any, t_ns: int | None = None) -> None:
        """One ground-truth sample (plus log lines for new collisions / dangerous passes)."""
        rec = self.recorder
        if t_ns is None:
            t_ns = rec.now()
        eta = sim.eta.tolist()
        rec.record_pose(north_m=eta[0], east_m=eta[1], down_m=eta[2], roll_rad=eta[3], pitch_rad=eta[4],
                        yaw_rad=eta[5], t_ns=t_ns, topic="/truth/pose", child_frame="truth_link")
        b = sim.battery
        rec.record_json("/truth/state", {
            "time_s": sim.time_s, "eta": eta, "nu": sim.nu.tolist(), "velocity_ned_m_s": sim.velocity_ned.tolist(),
            "current_ned_m_s": sim.current_ned_m_s.tolist(), "thrust_n": sim.thrust_n.tolist(),
            "wrench": sim.wrench.tolist(), "power_w": sim.power_w,
            "battery": {"voltage_v": b.voltage_v, "current_a": b.current_a, "consumed_mah": b.consumed_mah,
                        "consumed_wh": b.consumed_wh, "remaining_pct": b.remaining_pct},
            "distance_m": sim.distance_m, "collisions": sim.collisions, "dangerous_passes": sim.dangerous_passes,
            "seabed_contacts": sim.seabed_contacts, "min_clearance_m": sim.min_clearance_m,
        }, schema_name="sitl.TruthState", schema=_STATE_SCHEMA, t_ns=t_ns)
        counts = (sim.collisions, sim.dangerous_passes, sim.seabed_contacts)
        where = f"at N {eta[0]:.2f} E {eta[1]:.2f} D {eta[2]:.2f} m, t {sim.time_s:.2f} s"
        for (label, level), new, old in zip((("collision", "error"), ("dangerous pass", "warning"),
                                             ("seabed contact", "warning")), counts, self._counts):
            if new > old:
                rec.record_event(f"{label} #{new} {where}", level=level, t_ns=t_ns, name="sitl")
        self._counts = counts
        self._next_s = sim.time_s + self.period_s

    def close(self, summary: dict | None = None) -> None:
        """Store the final summary (if given) and close the file."""
        if summary is not None:
            self.recorder.record_json("/truth/summary", summary, schema_name="sitl.TruthSummary",
                                      schema=generic_schema("sitl.TruthSummary", "the emulator's final summary", {
                                          "final_pose": free_object(), "battery": free_object()}))
        self.recorder.close()

    @property
    def path(self) -> Path | None:
        return self.recorder.path
