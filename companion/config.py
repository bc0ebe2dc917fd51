"""What ``companion run`` is told (:class:`CompanionConfig`: flags and TOML config keys use these
names) and what it reports per flown goal (:class:`MissionReport`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from companion.errors import CompanionError
from companion.executors import EXECUTORS, GCS_LOSS_ACTIONS, OVERRIDE_MESSAGES
from companion.executors.base import LINK_LOSS_ACTIONS, ExecutorSettings

EXECUTE_CHOICES = tuple(EXECUTORS)


@dataclass(frozen=True, kw_only=True)
class CompanionConfig:
    """Everything ``companion run`` takes (flags and TOML config use these names)."""

    master: str = "udpout:127.0.0.1:14551"
    gcs: tuple[str, ...] = ("udpout:127.0.0.1:14550",)
    gcs_listen: tuple[str, ...] = ()
    mission: str | None = None
    execute: str = "auto"
    once: bool = False
    set_origin: bool = False
    sysid: int = 1  # used until the vehicle's heartbeat tells its system id
    heartbeat_timeout_s: float = 3.0
    setpoint_rate_hz: float = 10.0
    lookahead_m: float = 2.0
    position_timeout_s: float = 8.0
    connect_timeout_s: float = 20.0
    mission_timeout_s: float = 900.0
    # adrc: pilot input under the autopilot's SYSID_MYGCS, and what to do when the real GCS goes quiet.
    override_sysid: int | None = None  # None: the GCS id below (the autopilot's SYSID_MYGCS), else 255
    override_message: str = "rc"
    control_rate_hz: float = 50.0
    controller: str = "ladrc"
    vehicle: str = "bluerov2-heavy"  # whose control constants (companion.control.vehicles)
    gcs_loss_action: str = "hold"
    gcs_timeout_s: float = 5.0
    on_link_loss: str = "resume"  # GUIDED/ADRC when the autopilot link is back: resume or hold position
    statustext: bool = True
    signing: Any = None  # companion.mavlink.signing.Signing for every link (None: no signing)
    gcs_sysid: int | None = 255  # commands to component 191 only from this system (None: anyone)
    # An operator's stop of the startup mission is kept here across restarts (None: not kept).
    state_file: str | None = None
    fly_again: bool = False  # fly the startup mission even if an operator stopped it before a restart
    sonar: str | None = None  # HOST:PORT of a Ping360 (UDP): guided/auto replan on its echoes (docs/sonar.md)
    echosounder: str | None = None  # HOST:PORT of a Ping2 (UDP): its altitude to the autopilot as DISTANCE_SENSOR

    def __post_init__(self) -> None:
        if self.execute not in EXECUTE_CHOICES:
            raise CompanionError(f"--execute must be one of {', '.join(EXECUTE_CHOICES)}, got {self.execute!r}")
        for name in ("heartbeat_timeout_s", "setpoint_rate_hz", "lookahead_m", "position_timeout_s",
                     "connect_timeout_s", "mission_timeout_s", "control_rate_hz", "gcs_timeout_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (v > 0 and math.isfinite(v)):
                flag = name.rsplit("_", 1)[0].replace("_", "-")  # heartbeat_timeout_s -> --heartbeat-timeout
                raise CompanionError(f"--{flag} must be a positive number, got {v!r}")
        if isinstance(self.sysid, bool) or not (isinstance(self.sysid, int) and 1 <= self.sysid <= 254):
            raise CompanionError(f"--sysid must be 1..254, got {self.sysid!r}")
        pilot = self.pilot_sysid
        if isinstance(pilot, bool) or not (isinstance(pilot, int) and 1 <= pilot <= 255):
            raise CompanionError(f"--override-sysid must be 1..255, got {pilot!r}")
        if pilot == self.sysid:
            raise CompanionError(f"--override-sysid {pilot} is the vehicle's system id; use the "
                                 "autopilot's SYSID_MYGCS (default 255)")
        if self.override_message not in OVERRIDE_MESSAGES:
            raise CompanionError(f"--override-message must be one of {', '.join(OVERRIDE_MESSAGES)}, "
                                 f"got {self.override_message!r}")
        if self.on_link_loss not in LINK_LOSS_ACTIONS:
            raise CompanionError(f"--on-link-loss must be one of {', '.join(LINK_LOSS_ACTIONS)}, "
                                 f"got {self.on_link_loss!r}")
        from companion.control.vehicles import VEHICLES

        if self.vehicle not in VEHICLES:
            raise CompanionError(f"--vehicle must be one of {', '.join(VEHICLES)}, got {self.vehicle!r}")
        if self.gcs_loss_action not in GCS_LOSS_ACTIONS:
            raise CompanionError(f"--gcs-loss-action must be one of {', '.join(GCS_LOSS_ACTIONS)}, "
                                 f"got {self.gcs_loss_action!r}")
        from companion.executors.adrc import CONTROLLERS

        if self.controller not in CONTROLLERS:
            raise CompanionError(f"--controller must be one of {', '.join(CONTROLLERS)}, got {self.controller!r}")
        if self.once and not self.mission:
            # Without a mission there is nothing to finish: --once would route forever.
            raise CompanionError("--once needs --mission FILE (it exits when that mission is done)")

    @property
    def pilot_sysid(self) -> int:
        """System id for adrc's pilot input and the GCS it watches: one SYSID_MYGCS with --gcs-sysid."""
        if self.override_sysid is not None:
            return self.override_sysid
        return self.gcs_sysid if self.gcs_sysid is not None else 255

    def executor_settings(self) -> ExecutorSettings:
        return ExecutorSettings(connect_timeout_s=self.connect_timeout_s if self.once else math.inf,
                                position_timeout_s=self.position_timeout_s, mission_timeout_s=self.mission_timeout_s,
                                set_origin=self.set_origin, setpoint_rate_hz=self.setpoint_rate_hz,
                                lookahead_m=self.lookahead_m, on_link_loss=self.on_link_loss)


@dataclass(frozen=True, kw_only=True)
class MissionReport:
    """Outcome of one executed goal (for ``--once`` exit codes and the demo summary)."""

    success: bool
    reason: str
    mode: str
    algorithm: str = ""
    planner: dict[str, Any] = field(default_factory=dict)
    waypoints_ne: tuple[tuple[float, float], ...] = ()
    track_ne: tuple[tuple[float, float, float], ...] = ()
    mission_time_s: float | None = None
    min_clearance_m: float | None = None
    result: int | None = None  # MAV_RESULT of the refused command that ended it, if one did
