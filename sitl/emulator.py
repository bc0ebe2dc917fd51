"""The emulated vehicle without I/O: physics (:class:`sitl.simulation.Simulation`) + autopilot +
its MAVLink interface, advanced one control period at a time by the caller.

Time is the simulation's: ``time_s`` since boot. The server feeds decoded messages to
:meth:`Emulator.handle` and sends whatever :meth:`Emulator.handle` and :meth:`Emulator.step` return.
The local frames: the simulation's is the map's (origin at the map's south-west corner, or at home
without a mission); the autopilot's is the EKF origin = home at boot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.mission.spec import DEFAULT_DANGER_CLEARANCE_M
from sitl.autopilot.autopilot import Autopilot, BatteryReading, Estimate
from sitl.autopilot.interface import MavlinkInterface
from sitl.autopilot.params import Params, read_param_file, write_param_file
from sitl.autopilot.position_filter import PositionFilter
from sitl.disturbances import Disturbances, DisturbanceStep, from_mapping, merge
from sitl.environment import EnvironmentParams, World
from sitl.errors import SimulationError
from sitl.geodesy import GeoOrigin, cell_to_ned, ned_to_geodetic
from sitl import kernel as K
from sitl.simulation import Simulation
from sitl.autopilot.motors import make_mixer
from sitl.vehicle import preset
from sitl.world_unknown import UnknownWorld

#: ArduSub autotest home (Tools/autotest/ardusub.py): lat, lon (deg), altitude 0 m, heading 185 deg.
DEFAULT_HOME = GeoOrigin(lat_deg=33.810313, lon_deg=-118.393867, alt_m=0.0)
DEFAULT_HEADING_DEG = 185.0
FRAME_CONFIG = {"vectored": 1, "vectored_6dof": 2}
#: Changed parameters are written to the --params file this long (vehicle time, s) after the first change.
PARAM_SAVE_DELAY_S = 2.0


class Device(Protocol):
    """A sensor served beside MAVLink (its own socket), stepped after every control period."""

    def step(self, emulator: "Emulator") -> None: ...


class TruthRecorder(Protocol):
    """Hook for a ground-truth logger (``sitl.truth_log.TruthLogger`` fits): offered the simulation
    after every control period (it samples at its own rate) and closed with the final summary."""

    def maybe_record(self, sim: Simulation) -> bool: ...

    def close(self, summary: dict | None = None) -> None: ...


@dataclass(frozen=True, kw_only=True)
class EmulatorConfig:
    """How to build the emulated vehicle (units: m/s, degrees, Hz, s)."""

    vehicle: str = "bluerov2-heavy"
    seed: int = 0
    current_ne_m_s: tuple[float, float] = (0.0, 0.0)
    current_std_m_s: float | None = None
    no_position: bool = False
    params_file: Path | None = None
    mission_file: Path | None = None
    heading_deg: float | None = None
    physics_hz: float = 400.0
    control_hz: float = 100.0
    danger_clearance_m: float | None = None  # None: the mission's [vehicle] danger_clearance_m, else the missions' default
    unix_time_at_boot_s: float = 0.0
    param_overrides: dict[str, float] = field(default_factory=dict)
    #: set from boot (on top of the mission file's ``[disturbances]``; its fields win where set)
    disturbances: Disturbances | None = None
    #: changes at given vehicle times (after the mission file's steps of the same time)
    disturbance_steps: tuple[DisturbanceStep, ...] = ()


MAX_PHYSICS_HZ = 10000.0


class Emulator:
    """Physics + autopilot + MAVLink interface. One :meth:`step` = one control period."""

    def __init__(self, config: EmulatorConfig, *, recorder: TruthRecorder | None = None) -> None:
        self.config = config
        self.recorder = recorder
        steps = config.physics_hz / config.control_hz
        # Upper bound: beyond 10 kHz a step gains nothing and a typo (1e12) would stall the loop for hours.
        if not (200.0 <= config.physics_hz <= MAX_PHYSICS_HZ and abs(steps - round(steps)) < 1e-9 and steps >= 1):
            raise SimulationError(f"physics rate must be 200..{MAX_PHYSICS_HZ:g} Hz and a whole multiple of the "
                                  f"{config.control_hz:g} Hz control rate, got {config.physics_hz:g} Hz")
        vehicle = preset(config.vehicle)
        env_kwargs: dict[str, Any] = {"current_mean_ned_m_s": (config.current_ne_m_s[0], config.current_ne_m_s[1], 0.0)}
        if config.current_std_m_s is not None:
            env_kwargs["current_std_m_s"] = config.current_std_m_s
        world = None
        self.unknown: UnknownWorld | None = None
        start_n = start_e = 0.0
        heading = DEFAULT_HEADING_DEG
        home = DEFAULT_HOME
        self.mission_spec = None
        danger = config.danger_clearance_m
        if config.mission_file is not None:
            from companion.mission.spec import load_mission

            spec = load_mission(config.mission_file)
            self.mission_spec = spec
            if danger is None:
                danger = spec.danger_clearance_m
            # The true world: the map file's obstacles (those hidden from the companion too) and
            # the [world] ones its map lacks (sitl.world_unknown).
            self.unknown = UnknownWorld(spec.world, half_height_m=0.5 * vehicle.height_m,
                                        radius_m=vehicle.collision_radius_m)
            world = World(spec.true_grid(), unknown=self.unknown)
            seabed = spec.world.seabed
            if seabed.grid_m is None and seabed.slope_north == 0.0 and seabed.slope_east == 0.0:
                env_kwargs["seabed_depth_m"] = seabed.depth_m  # flat: the physics' own seabed
            # The mission file's cells, placed with the emulator's own frames (sitl.geodesy).
            start_n, start_e = cell_to_ned(spec.start[0], spec.start[1], spec.rows, spec.cell_size_m)
            goal_n, goal_e = cell_to_ned(spec.goal[0], spec.goal[1], spec.rows, spec.cell_size_m)
            heading = math.degrees(math.atan2(goal_e - start_e, goal_n - start_n))
            map_origin = GeoOrigin(lat_deg=spec.origin.lat_deg, lon_deg=spec.origin.lon_deg, alt_m=spec.origin.alt_m)
            lat, lon, _ = ned_to_geodetic(start_n, start_e, 0.0, map_origin)
            home = GeoOrigin(lat_deg=lat, lon_deg=lon, alt_m=0.0)
        start_d, steps = Disturbances(), ()
        if self.mission_spec is not None and self.mission_spec.disturbances:
            start_d, steps = from_mapping(self.mission_spec.disturbances, f"{config.mission_file}: [disturbances]")
        if config.disturbances is not None:
            start_d = merge(start_d, config.disturbances)
        self._disturbance_steps = sorted(steps + tuple(config.disturbance_steps), key=lambda s: s.at_s)
        if start_d.current_std_m_s is not None:
            env_kwargs["current_std_m_s"] = start_d.current_std_m_s
        if start_d.current_time_constant_s is not None:
            env_kwargs["current_time_constant_s"] = start_d.current_time_constant_s
        if start_d.current_ne_m_s is not None:
            env_kwargs["current_mean_ned_m_s"] = (*start_d.current_ne_m_s, 0.0)
        env = EnvironmentParams(**env_kwargs)
        if config.heading_deg is not None:
            heading = config.heading_deg
        self.start_ne = (start_n, start_e)
        self.home = home
        self.sim = Simulation(vehicle, env, np.random.default_rng(config.seed), world=world, north_m=start_n,
                              east_m=start_e, depth_m=0.0, yaw_rad=math.radians(heading),
                              dt_s=1.0 / config.physics_hz,
                              danger_clearance_m=DEFAULT_DANGER_CLEARANCE_M if danger is None else danger)
        self.sim.apply(replace(start_d, current_ne_m_s=None, current_std_m_s=None, current_time_constant_s=None))
        self.warnings: list[str] = []
        """What the user should hear about at startup (unknown names in the --params file)."""
        overrides = {"FRAME_CONFIG": FRAME_CONFIG.get(vehicle.frame, 1),
                     "BATT_CAPACITY": round(vehicle.battery.capacity_ah * 1000)}
        if config.params_file is not None and Path(config.params_file).exists():
            overrides.update(read_param_file(config.params_file, known=Params(), warnings=self.warnings))
        overrides.update(config.param_overrides)
        self.params = Params(overrides={k: v for k, v in overrides.items() if k in Params()})
        self.frame = vehicle.frame
        self.ap = Autopilot(self.params, mix=make_mixer(vehicle.frame), home=home,
                            position_available=not config.no_position, sysid=int(self.params["SYSID_THISMAV"]))
        self.link = MavlinkInterface(self.ap, frame=vehicle.frame, unix_time_at_boot_s=config.unix_time_at_boot_s,
                                     on_param_set=self._param_saved if config.params_file else None)
        self.control_dt = 1.0 / config.control_hz
        self._period_steps = self.sim.steps_in(self.control_dt)  # physics steps a control period
        sp = self.sim.sensor_params
        self.position_filter = PositionFilter(velocity_noise_m_s=sp.velocity_noise_m_s,
                                              position_noise_m=sp.position_noise_m)
        self._estimate_time_s: float | None = None
        self._position_ok = not config.no_position
        self._estimate_out = np.zeros(K.E_SIZE)
        self._estimate_out[K.E_ORIGIN_N:K.E_POSITION + 1] = (self.start_ne[0], self.start_ne[1],
                                                              1.0 if self._position_ok else 0.0)
        self._collisions = 0
        self._dangerous = 0
        self.devices: list[Device] = []
        """Sensors served beside MAVLink (the Ping360, :mod:`sitl.sonar`): stepped after each period."""
        self._moving_world = self.unknown is not None and self.unknown.moving
        self._battery_count = -1  # the simulation's slow-update count of the reading (none yet)
        self._battery_reading = BatteryReading()
        self._params_dirty_since: float | None = None  # vehicle time of the first unsaved PARAM_SET
        self.ap.update(0.0, self.control_dt, self.estimate(), self.battery_reading())

    @property
    def time_s(self) -> float:
        return self.sim.time_s

    def _param_saved(self, name: str, value: float) -> None:
        # Written PARAM_SAVE_DELAY_S of vehicle time after the first change (and at exit), not per
        # PARAM_SET: a flood of them must not rewrite the file hundreds of times a second.
        if self._params_dirty_since is None:
            self._params_dirty_since = self.time_s

    def save_params(self) -> None:
        """Write changed parameters to the ``--params`` file now (nothing when none changed)."""
        if self._params_dirty_since is not None:
            self._params_dirty_since = None
            write_param_file(self.config.params_file, self.params)

    def estimate(self) -> Estimate:
        """The autopilot's view: the noisy sensors, positions shifted to the EKF origin (home) and
        filtered with the velocity (:class:`PositionFilter`, as ArduSub's EKF fuses DVL and fix)."""
        sim = self.sim
        now = sim.time_s
        prev = self._estimate_time_s
        dt = 0.0 if prev is None else now - prev
        self._estimate_time_s = now
        f = self.position_filter
        # One compiled call: the sensor sample and the filter step (sitl.kernel.estimate).
        gain = f.gain_for(dt) if dt > 0.0 and self._position_ok else 0.0
        out = self._estimate_out
        sim.sample_with(K.estimate, f.state, out, dt, gain)
        (depth, pressure, temperature, roll, pitch, yaw, gyro_p, gyro_q, gyro_r, _north, _east, _down,
         vn, ve, vd, n, e, _origin_n, _origin_e, _position) = out.tolist()
        # Positional (Estimate's field order): time, depth, roll, pitch, yaw, p, q, r, north, east,
        # vn, ve, vd, pressure, temperature, position_ok.
        return Estimate(now, depth, roll, pitch, yaw, gyro_p, gyro_q, gyro_r, n, e, vn, ve, vd, pressure, temperature,
                        self._position_ok)

    def battery_reading(self) -> BatteryReading:
        """The battery monitor's reading: a new one only when the battery state changed (the
        simulation updates it at its slow sub-rate, not every control step)."""
        sim = self.sim
        count = sim.slow_updates  # a plain int: most steps see no slow update
        if count != self._battery_count:
            self._battery_count = count
            b = sim.battery
            self._battery_reading = BatteryReading(voltage_v=b.voltage_v, current_a=b.current_a,
                                                   consumed_mah=b.consumed_mah, consumed_wh=b.consumed_wh)
        return self._battery_reading

    def handle(self, msg: mavlink.MAVLink_message) -> list[mavlink.MAVLink_message]:
        """One decoded incoming message -> messages to send."""
        return self.link.handle(msg, self.sim.time_s)

    def disturb(self, change: Disturbances) -> None:
        """Change the disturbances now (:mod:`sitl.disturbances`; None fields stay as they are)."""
        self.sim.apply(change)

    def step(self) -> list[mavlink.MAVLink_message]:
        """Advance one control period: due disturbance steps, autopilot on the current sensors,
        physics sub-steps with the PWMs held, then due telemetry. Returns messages to send."""
        sim = self.sim
        if self._params_dirty_since is not None and sim.time_s - self._params_dirty_since >= PARAM_SAVE_DELAY_S:
            self.save_params()
        pending = self._disturbance_steps
        while pending and pending[0].at_s <= sim.time_s + 1e-9:
            sim.apply(pending.pop(0).change)
        pwm = self.ap.update(sim.time_s, self.control_dt, self.estimate(), self.battery_reading())
        unknown = self.unknown
        if unknown is not None:
            unknown.depth_m = float(sim._eta[2])
        sim.advance_steps(pwm, self._period_steps)
        if unknown is not None:
            unknown.time_s = sim.time_s
            if self._moving_world:
                # The obstacles moved, not only the vehicle: the physics' clearance band (which
                # assumes a still world) is refreshed once a period (10 ms: a diver moves 3 mm).
                sim.recheck_world()
        out = self.link.tick(sim.time_s)
        for device in self.devices:
            device.step(self)
        if sim.collisions != self._collisions:
            self._collisions = sim.collisions
            n, e = sim._eta[0], sim._eta[1]
            out.append(mavlink.MAVLink_statustext_message(
                mavlink.MAV_SEVERITY_CRITICAL, f"SIM: collision {sim.collisions} at N{n:.1f} E{e:.1f}".encode()))
        if sim.dangerous_passes != self._dangerous:
            self._dangerous = sim.dangerous_passes
            out.append(mavlink.MAVLink_statustext_message(
                mavlink.MAV_SEVERITY_WARNING,
                f"SIM: dangerous pass {sim.dangerous_passes}, gap<{sim.danger_clearance_m:.2f}m".encode()))
        if self.recorder is not None:
            self.recorder.maybe_record(sim)
        return out

    def summary(self) -> dict[str, Any]:
        s = self.sim.summary()
        s["mode"] = self.ap.mode.name
        s["armed"] = self.ap.armed
        return s
