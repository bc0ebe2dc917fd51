"""Fixed-step simulation of one vehicle: thrusters -> 6-DOF dynamics -> battery, current, world.

No sockets, no clocks: the caller (the emulator's autopilot loop) holds motor PWMs and calls
:meth:`Simulation.step` / :meth:`Simulation.advance`; time only advances by ``dt_s`` per step.

The per-step loop is compiled (:mod:`sitl.kernel`); this class holds its state arrays and does
what needs Python between its calls (obstacle queries, events, a new thrust curve).

Integration: semi-implicit (symplectic) Euler at 400 Hz by default: nu_{k+1} = nu_k + h nu_dot(eta_k,
nu_k), then eta_{k+1} = eta_k + h J(eta_k) nu_{k+1}. One model evaluation per step (RK4 needs four),
and unlike explicit Euler it does not pump energy into the lightly damped roll/pitch restoring
oscillation (omega_n ~ 2 rad/s). The fastest model time constants (thruster lag 0.076 s, quadratic
damping at full speed ~0.1 s) are >= 30 steps long, so h = 2.5 ms is accurate to well below 1 %.

Per step: first-order thruster lag (exact discretisation) towards the T200 thrust of the held PWM
at the battery's terminal voltage, wrench tau = B @ thrust, power = sum k |T|^1.5 + hotel load.
Slow processes run on a coarser, fixed sub-rate of whole steps: battery (voltage sag, charge) and
the Gauss-Markov current every ``slow_update_steps`` steps (default 10 = 25 ms), energy exactly
summed per step in between.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from companion.mission.spec import DEFAULT_DANGER_CLEARANCE_M
from sitl import battery as battery_model
from sitl import kernel as K
from sitl.battery import BatteryState
from sitl.disturbances import Disturbances, Tether
from sitl.dynamics import model_array, seabed_limit
from sitl.environment import SURFACE_PRESSURE_PA, CurrentProcess, EnvironmentParams, World
from sitl.errors import SimulationError
from sitl.geodesy import wrap_pi
from sitl.sensors import Measurement, SensorParams
from sitl.thrusters import curve_array, lag_factor, t200_curve
from sitl.vehicle import VehicleParams

NOISE_BLOCK = 1024  # the current's normals drawn ahead at a time (512 slow updates of 2 axes)
SENSOR_BLOCK_ROWS = 256  # sensor samples drawn ahead at a time (one generator call ~1 us, whatever its size)


class Simulation:
    """One vehicle in the water, advanced in fixed steps of ``dt_s`` seconds.

    Ground truth attributes (read-only views, fresh arrays): ``eta`` (north, east, down m; roll,
    pitch, yaw rad), ``nu`` (body u, v, w m/s; p, q, r rad/s), ``velocity_ned`` (m/s),
    ``acceleration_body`` (m/s^2, nu_dot linear part), ``thrust_n`` (per thruster, N),
    ``power_w`` (electrical, W), ``current_ned_m_s``, ``battery``; counters ``distance_m``,
    ``collisions``, ``dangerous_passes``, ``min_clearance_m`` (hull-to-obstacle gap, m: centre
    clearance minus the vehicle's collision radius; inf without obstacles; recorded to within
    5 mm + 2 % of its value) and ``seabed_contacts``. A collision is the hull (a disc of
    ``collision_radius_m``) overlapping an obstacle cell; a dangerous pass is entering the zone
    where the gap is below ``danger_clearance_m``; each entry counts once and is listed in
    ``events`` (kind, time_s, north_m, east_m, gap_m at its closest recorded point). Obstacles exert no
    contact force: a colliding vehicle passes through and the event is only recorded.

    Randomness: ``rng`` is split into independent streams for the current and the sensors, so
    the current's realisation does not depend on how often :meth:`sense` is called.
    """

    def __init__(self, vehicle: VehicleParams, env: EnvironmentParams, rng: np.random.Generator, *,
                 world: World | None = None, north_m: float = 0.0, east_m: float = 0.0,
                 depth_m: float = 0.0, yaw_rad: float = 0.0, dt_s: float = 1.0 / 400.0,
                 sensors: SensorParams | None = None, danger_clearance_m: float = DEFAULT_DANGER_CLEARANCE_M,
                 slow_update_steps: int = 10) -> None:
        if not (0.0 < dt_s <= 1.0 / 200.0):
            raise SimulationError(f"physics step must be within 0..1/200 s (>= 200 Hz), got {dt_s}")
        if slow_update_steps < 1:
            raise SimulationError(f"slow_update_steps must be >= 1, got {slow_update_steps}")
        for name, value in (("north_m", north_m), ("east_m", east_m), ("depth_m", depth_m), ("yaw_rad", yaw_rad)):
            if not math.isfinite(value):
                raise SimulationError(f"initial {name} must be finite, got {value}")
        self.vehicle = vehicle
        self.env = env
        self.rng = rng
        current_rng, self._sensor_rng = rng.spawn(2)
        # The sensors' only use of their stream: rows of 14 normals drawn ahead in blocks, read by the
        # kernel. A Generator fills an array one normal after another from its bit stream (C order),
        # so a block's rows are exactly the values of one standard_normal(14) call per sample.
        self.sensor_normals = np.empty((0, K.SENSOR_NORMALS))
        """The sensors' normals drawn ahead: rows of 14, the next unused at ``I[I_SENSOR_ROW]``."""
        self.world = world
        self.sensor_params = sp = sensors or SensorParams()
        self._Q = np.array([sp.depth_offset_m, sp.depth_noise_m, sp.attitude_noise_rad, sp.gyro_noise_rad_s,
                            sp.position_noise_m, sp.velocity_noise_m_s, sp.temperature_noise_c,
                            env.water_density_kg_m3, env.gravity_m_s2, env.water_temperature_c, SURFACE_PRESSURE_PA],
                           dtype=float)
        self._sample = np.empty(K.E_SIZE)
        self.dt_s = float(dt_s)
        self.n_thrusters = vehicle.n_thrusters
        self._pwm_shape = (self.n_thrusters,)
        self.danger_clearance_m = float(danger_clearance_m)
        self.collision_radius_m = vehicle.collision_radius_m
        self._slow_steps = int(slow_update_steps)
        self._seabed_down = seabed_limit(env.seabed_depth_m, vehicle.height_m)
        # The current's constants and first value; the compiled loop steps it (kernel.slow_update)
        # on normals drawn ahead from its own generator (``_noise``, next unused at I[I_NOISE]).
        cur = CurrentProcess(env, current_rng)
        self._current_rng = current_rng
        self._current_std = float(env.current_std_m_s)
        self._start_ne = (float(north_m), float(east_m))
        self._disturbances = Disturbances(payload_kg=0.0, cop_offset_m=(0.0, 0.0, 0.0), tether=False)
        self._noise = np.zeros(0)
        self._battery_params = bp = vehicle.battery
        battery0 = battery_model.initial_state(bp)
        # The compiled loop's arrays (layouts: sitl.kernel): constants P, state S, counters I.
        ocv_table = [float(len(battery_model.CELL_OCV_SOC)), *battery_model.CELL_OCV_SOC, *battery_model.CELL_OCV_V]
        self._P = np.concatenate([model_array(vehicle), [self.dt_s, lag_factor(self.dt_s, vehicle.thruster_time_constant_s),
                                                         self._seabed_down, float(vehicle.hotel_load_w),
                                                         self.danger_clearance_m, float(bp.cells), bp.capacity_ah,
                                                         bp.internal_resistance_ohm, bp.initial_soc, cur.mu, cur.sigma,
                                                         float(cur.axes), *cur.mean.tolist()], ocv_table,
                                  # the thrusters: signs, the curve (set by _set_curve), allocation
                                  vehicle.propeller_sign_array, np.zeros(K.C_SIZE),
                                  np.ascontiguousarray(vehicle.allocation()).ravel()])
        m = self.n_thrusters
        c0 = K.P_OCV + 2 * len(battery_model.CELL_OCV_SOC) + m  # kernel.thrusters_at(P) + the signs
        self._curve_array = self._P[c0:c0 + K.C_SIZE]  # views into the kernel's arrays
        S = self._S = np.zeros(K.S_SIZE + 2 * m)
        self._thrust = S[K.S_SIZE:K.S_SIZE + m]
        S[K.S_BAT_V:K.S_BAT_PCT + 1] = (battery0.voltage_v, battery0.current_a, battery0.consumed_mah,
                                        battery0.consumed_wh, battery0.remaining_pct)
        self._battery, self._battery_count = battery0, 0
        self.slow_updates = 0
        """Slow updates so far (the battery state changes only at one), as of the last step."""
        S[K.S_ETA:K.S_ETA + 6] = (float(north_m), float(east_m), min(float(depth_m), self._seabed_down), 0.0, 0.0,
                                  wrap_pi(float(yaw_rad)))
        S[K.S_POWER] = float(vehicle.hotel_load_w)
        S[K.S_CURRENT:K.S_CURRENT + 3] = cur.value
        S[K.S_MIN_GAP] = math.inf
        self._I = np.zeros(K.I_SIZE, dtype=np.int64)
        self._I[K.I_SLOW] = self._slow_steps
        self._set_curve(t200_curve(battery0.voltage_v))
        self.steps = 0
        self.time_s = 0.0
        self.collisions = 0
        self.dangerous_passes = 0
        self._in_collision = False
        self._in_danger = False
        self.events: list[dict] = []  # collisions and dangerous passes: where, when, closest gap
        # Load (or, on a fresh install, compile) the kernel now, not in the first control period:
        # a 0-step call with neutral PWMs changes no state.
        K.advance(self._P, S, self._I, np.full(self.n_thrusters, 1500.0), self._noise, 0)
        self._check_world()

    # ----------------------------------------------------------------- state views
    @property
    def eta(self) -> np.ndarray:
        return self._S[K.S_ETA:K.S_ETA + 6].copy()

    @property
    def _eta(self) -> list[float]:
        """eta as Python floats (the emulator's per-step reads)."""
        return self._S[K.S_ETA:K.S_ETA + 6].tolist()

    @property
    def nu(self) -> np.ndarray:
        return self._S[K.S_NU:K.S_NU + 6].copy()

    @property
    def velocity_ned(self) -> np.ndarray:
        return self._S[K.S_VEL:K.S_VEL + 3].copy()

    @property
    def acceleration_body(self) -> np.ndarray:
        return self._S[K.S_NU_DOT:K.S_NU_DOT + 3].copy()

    @property
    def thrust_n(self) -> np.ndarray:
        """Per-thruster thrust (N) along each thruster's direction."""
        return self._thrust.copy()

    @property
    def wrench(self) -> np.ndarray:
        """Current thruster wrench tau (X, Y, Z N; K, M, N N m), fully submerged."""
        return self._S[K.S_TAU:K.S_TAU + 6].copy()

    @property
    def current_ned_m_s(self) -> np.ndarray:
        return self._S[K.S_CURRENT:K.S_CURRENT + 3].copy()

    @property
    def battery(self) -> BatteryState:
        """The battery as of the last slow update (a new record only when it changed)."""
        count = self.slow_updates
        if count != self._battery_count:
            v, i, mah, wh, pct = self._S[K.S_BAT_V:K.S_BAT_PCT + 1].tolist()
            self._battery = BatteryState(voltage_v=v, current_a=i, consumed_mah=mah, consumed_wh=wh, remaining_pct=pct)
            self._battery_count = count
        return self._battery

    @property
    def power_w(self) -> float:
        """Electrical power of the last step (W): thrusters + hotel load."""
        return float(self._S[K.S_POWER])

    @property
    def distance_m(self) -> float:
        return float(self._S[K.S_DIST])

    @property
    def min_clearance_m(self) -> float:
        return float(self._S[K.S_MIN_GAP])

    @property
    def seabed_contacts(self) -> int:
        return int(self._I[K.I_SEABED])

    @property
    def on_seabed(self) -> bool:
        return bool(self._I[K.I_ON_SEABED])

    # ----------------------------------------------------------------- disturbances
    @property
    def disturbances(self) -> Disturbances:
        """What is set now: payload, centre of pressure, tether (False: none), the current's mean
        (north, east m/s), std (m/s) and time constant (s)."""
        P = self._P
        return replace(self._disturbances, current_ne_m_s=(float(P[K.P_CUR_MEAN]), float(P[K.P_CUR_MEAN + 1])),
                       current_std_m_s=self._current_std, current_time_constant_s=1.0 / float(P[K.P_CUR_MU]))

    @property
    def disturbance_wrench(self) -> np.ndarray:
        """The last step's disturbance wrench on the hull (X, Y, Z N; K, M, N N m; body frame):
        payload weight, tether drag and the centre-of-pressure moment (the current acts through the
        relative velocity in the model itself)."""
        return self._S[K.S_DIST_WRENCH:K.S_DIST_WRENCH + 6].copy()

    def set_current(self, north_m_s: float, east_m_s: float, down_m_s: float = 0.0, *,
                    std_m_s: float | None = None, time_constant_s: float | None = None, step: bool = True) -> None:
        """The water current's Gauss-Markov mean (NED m/s) from now on; ``step``: its present value
        jumps there too (a current step), else it relaxes towards it with the time constant.
        ``std_m_s`` / ``time_constant_s`` (None: unchanged) set the process's stationary standard
        deviation (m/s) and time constant (s)."""
        values = (north_m_s, east_m_s, down_m_s)
        if not all(math.isfinite(v) for v in values):
            raise SimulationError(f"current must be finite NED m/s, got {values!r}")
        P, S = self._P, self._S
        if time_constant_s is not None:
            if not (math.isfinite(time_constant_s) and time_constant_s > 0.0):
                raise SimulationError(f"current time constant must be > 0 s, got {time_constant_s!r}")
            P[K.P_CUR_MU] = 1.0 / time_constant_s
        if std_m_s is not None:
            if not (math.isfinite(std_m_s) and std_m_s >= 0.0):
                raise SimulationError(f"current std must be >= 0 m/s, got {std_m_s!r}")
            self._current_std = float(std_m_s)
        P[K.P_CUR_SIGMA] = self._current_std * math.sqrt(2.0 * P[K.P_CUR_MU])
        P[K.P_CUR_MEAN:K.P_CUR_MEAN + 3] = values
        if step:
            S[K.S_CURRENT:K.S_CURRENT + 3] = values

    def set_payload(self, kg: float) -> None:
        """A net buoyancy change: ``kg`` of extra weight in water at the centre of gravity (0.5 = a
        0.5 kg payload picked up; negative = weight dropped; 0 = none)."""
        if not math.isfinite(kg):
            raise SimulationError(f"payload must be a finite mass in kg, got {kg!r}")
        self._S[K.S_PAYLOAD_N] = float(kg) * self.env.gravity_m_s2
        self._disturbances = replace(self._disturbances, payload_kg=float(kg))
        self._update_disturbance_flag()

    def set_cop_offset(self, x_m: float, y_m: float, z_m: float) -> None:
        """The hull drag's centre of pressure (body m from the origin; 0, 0, 0 = none)."""
        xyz = (float(x_m), float(y_m), float(z_m))
        if not all(math.isfinite(v) for v in xyz):
            raise SimulationError(f"centre of pressure offset must be finite m, got {xyz!r}")
        self._S[K.S_COP:K.S_COP + 3] = xyz
        self._disturbances = replace(self._disturbances, cop_offset_m=xyz)
        self._update_disturbance_flag()

    def set_tether(self, tether: Tether | None) -> None:
        """Attach ``tether`` (its anchor None: above the start position) or detach (None)."""
        S = self._S
        if tether is None:
            S[K.S_TETHER_ON] = 0.0
            self._disturbances = replace(self._disturbances, tether=False)
        else:
            anchor = tether.anchor_ne_m if tether.anchor_ne_m is not None else self._start_ne
            S[K.S_TETHER_ANCHOR:K.S_TETHER_ANCHOR + 2] = anchor
            S[K.S_TETHER_K] = 0.5 * self.env.water_density_kg_m3 * tether.drag_coefficient * tether.diameter_m
            S[K.S_TETHER_LEN] = tether.length_m
            S[K.S_TETHER_ATTACH:K.S_TETHER_ATTACH + 3] = tether.attach_body_m
            S[K.S_TETHER_ON] = 1.0
            self._disturbances = replace(self._disturbances, tether=replace(tether, anchor_ne_m=tuple(anchor)))
        self._update_disturbance_flag()

    def apply(self, change: Disturbances) -> None:
        """Set every field of ``change`` that is not None (a current is applied as a step)."""
        if change.current_ne_m_s is not None or change.current_std_m_s is not None \
                or change.current_time_constant_s is not None:
            P = self._P
            n, e = change.current_ne_m_s if change.current_ne_m_s is not None else (P[K.P_CUR_MEAN], P[K.P_CUR_MEAN + 1])
            self.set_current(float(n), float(e), float(P[K.P_CUR_MEAN + 2]), std_m_s=change.current_std_m_s,
                             time_constant_s=change.current_time_constant_s, step=change.current_ne_m_s is not None)
        if change.payload_kg is not None:
            self.set_payload(change.payload_kg)
        if change.cop_offset_m is not None:
            self.set_cop_offset(*change.cop_offset_m)
        if change.tether is not None:
            self.set_tether(change.tether or None)

    def _update_disturbance_flag(self) -> None:
        S = self._S
        on = S[K.S_PAYLOAD_N] != 0.0 or S[K.S_TETHER_ON] != 0.0 or any(S[K.S_COP:K.S_COP + 3] != 0.0)
        S[K.S_DIST_ON] = 1.0 if on else 0.0
        if not on:
            S[K.S_DIST_WRENCH:K.S_DIST_WRENCH + 6] = 0.0

    # ----------------------------------------------------------------- stepping
    def _set_curve(self, curve) -> None:
        self._curve = curve
        self._curve_array[:] = curve_array(curve)
        self._S[K.S_K_FWD] = curve.k_fwd
        self._S[K.S_K_REV] = curve.k_rev
        self._S[K.S_CURVE_V] = curve.voltage_v

    def step(self, pwm_us) -> None:
        """Advance one fixed step with these motor PWMs (us, one per thruster, held for the step)."""
        self._run(pwm_us, 1)

    def advance(self, pwm_us, duration_s: float) -> int:
        """Advance as many whole fixed steps as fit in ``duration_s`` with the PWMs held;
        returns the number of steps taken (the caller carries any remainder)."""
        n = self.steps_in(duration_s)
        self._run(pwm_us, n)
        return n

    def steps_in(self, duration_s: float) -> int:
        """How many whole fixed steps fit in ``duration_s`` (s): what :meth:`advance` takes."""
        return int(duration_s / self.dt_s + 1e-9)

    def advance_steps(self, pwm_us, n: int) -> None:
        """Advance ``n`` fixed steps with the PWMs held (a caller with a fixed period counts its
        steps once, :meth:`steps_in`)."""
        self._run(pwm_us, n)

    def _run(self, pwm_us, n: int) -> None:
        """``n`` steps: the compiled loop, stopping for more noise, a new thrust curve and obstacle
        queries. The thrust targets are recomputed from the PWMs at every call (cheaper than
        comparing them)."""
        pwm = np.asarray(pwm_us, dtype=float)
        if pwm.shape != self._pwm_shape:
            raise SimulationError(f"expected {self.n_thrusters} motor PWMs, got {pwm.size}")
        S, I = self._S, self._I
        # The counters come back as one list per kernel call (one read, not one numpy scalar each).
        counts = None
        while n > 0:
            taken = K.advance(self._P, S, I, pwm, self._noise, n)
            if taken < 0:
                raise SimulationError(f"motor PWMs must be finite, got {pwm.tolist()}")
            n -= taken
            counts = I.tolist()
            if counts[K.I_NEED_NOISE]:
                I[K.I_NEED_NOISE] = 0
                self._draw_noise()
            if counts[K.I_NEED_CURVE]:
                I[K.I_NEED_CURVE] = 0
                self._set_curve(t200_curve(float(S[K.S_BAT_V])))
            if counts[K.I_NEED_WORLD]:  # only ever set with obstacles (I_WORLD)
                I[K.I_NEED_WORLD] = 0
                self._sync_time(counts)
                self._check_world()
        self._sync_time(I.tolist() if counts is None else counts)

    def _sync_time(self, counts: list[int]) -> None:
        # Plain attributes, not properties: time is read many times per control period.
        self.steps = counts[K.I_STEPS]
        self.time_s = self.steps * self.dt_s
        self.slow_updates = counts[K.I_SLOW_COUNT]

    def _draw_noise(self) -> None:
        """More of the current's normals for the compiled loop's slow updates, drawn ahead in
        blocks: the same values, in the same order, as one ``standard_normal(axes)`` per update
        (a generator's draws concatenate)."""
        j = int(self._I[K.I_NOISE])
        self._noise = np.concatenate([self._noise[j:], self._current_rng.standard_normal(NOISE_BLOCK)])
        self._I[K.I_NOISE] = 0

    def _check_world(self) -> None:
        """Exact clearance (KD-tree) at the current position: minimum, collisions, dangerous passes.
        The compiled loop calls for it only when the clearance band could matter (kernel's
        ``band_needs_query``)."""
        world = self.world
        if world is None or not world.has_obstacles:
            return
        S = self._S
        n_, e_ = float(S[K.S_ETA]), float(S[K.S_ETA + 1])
        gap = world.clearance_m(n_, e_) - self.collision_radius_m
        S[K.S_GAP:K.S_GAP + 3] = (gap, n_, e_)
        self._I[K.I_WORLD] = 1
        if gap < S[K.S_MIN_GAP]:
            S[K.S_MIN_GAP] = gap
        colliding = gap < 0.0
        if colliding and not self._in_collision:
            self.collisions += 1
            self._event("collision", gap, n_, e_)
        elif colliding:
            self._closer("collision", gap, n_, e_)
        self._in_collision = colliding
        danger = gap < self.danger_clearance_m
        if danger and not self._in_danger:
            self.dangerous_passes += 1
            self._event("dangerous_pass", gap, n_, e_)
        elif danger:
            self._closer("dangerous_pass", gap, n_, e_)
        self._in_danger = danger

    def recheck_world(self) -> None:
        """Query the obstacle clearance now: for a world whose obstacles move (the compiled loop
        asks only when the vehicle's own motion could change it)."""
        self._check_world()

    MAX_EVENTS = 200  # a vehicle grinding along a wall must not grow the summary without bound

    def _event(self, kind: str, gap: float, n_: float, e_: float) -> None:
        if len(self.events) < self.MAX_EVENTS:
            self.events.append({"kind": kind, "time_s": round(self.time_s, 3), "north_m": round(n_, 3),
                                "east_m": round(e_, 3), "gap_m": round(gap, 4)})

    def _closer(self, kind: str, gap: float, n_: float, e_: float) -> None:
        """Move the current event of ``kind`` to this point if the hull came closer here."""
        for ev in reversed(self.events):
            if ev["kind"] == kind:
                if gap < ev["gap_m"]:
                    ev.update(time_s=round(self.time_s, 3), north_m=round(n_, 3), east_m=round(e_, 3),
                              gap_m=round(gap, 4))
                return

    # ----------------------------------------------------------------- outputs
    def sense(self) -> Measurement:
        """One noisy sample of every sensor (uses the simulation's generator)."""
        return Measurement(*self.sense_values())

    def sense_values(self) -> tuple[float, ...]:
        """:meth:`sense` as a tuple in :class:`~sitl.sensors.Measurement`'s field order."""
        out = self._sample
        self.sample_with(K.sample_next, out)
        return tuple(out.tolist()[:15])

    def sample_with(self, sampler, *args) -> None:
        """Call a compiled sensor sampler, ``sampler(S, I, Q, normals, *args)`` (:func:`sitl.kernel.sample_next`,
        or the emulator's :func:`sitl.kernel.estimate`), on this simulation's state, sensor constants
        and drawn-ahead normals. A sampler does nothing and returns False when the block of normals
        is used up: the next block is drawn then, and it is called again."""
        if not sampler(self._S, self._I, self._Q, self.sensor_normals, *args):
            self._draw_sensor_normals()
            sampler(self._S, self._I, self._Q, self.sensor_normals, *args)

    def _draw_sensor_normals(self) -> None:
        self.sensor_normals = self._sensor_rng.standard_normal((SENSOR_BLOCK_ROWS, K.SENSOR_NORMALS))
        self._I[K.I_SENSOR_ROW] = 0

    def summary(self) -> dict:
        """JSON-able ground-truth summary of the run so far (``min_clearance_m`` is None without
        obstacles; energy in Wh delivered to the load; pose in metres and degrees)."""
        n_, e_, d_, phi, theta, psi = self._eta
        b = self.battery
        finite = math.isfinite(self.min_clearance_m)
        return {
            "time_s": round(self.time_s, 4),
            "distance_m": round(self.distance_m, 4),
            "energy_wh": round(b.consumed_wh, 5),
            "collisions": self.collisions,
            "dangerous_passes": self.dangerous_passes,
            "min_clearance_m": round(self.min_clearance_m, 4) if finite else None,
            "danger_clearance_m": self.danger_clearance_m,
            "collision_radius_m": round(self.collision_radius_m, 4),
            "seabed_contacts": self.seabed_contacts,
            "events": [dict(ev) for ev in self.events],
            "final_pose": {
                "north_m": round(n_, 4), "east_m": round(e_, 4), "depth_m": round(d_, 4),
                "roll_deg": round(math.degrees(phi), 3), "pitch_deg": round(math.degrees(theta), 3),
                "yaw_deg": round(math.degrees(psi), 3),
            },
            "battery": {
                "voltage_v": round(b.voltage_v, 4), "current_a": round(b.current_a, 4),
                "consumed_mah": round(b.consumed_mah, 3), "consumed_wh": round(b.consumed_wh, 5),
                "remaining_pct": round(b.remaining_pct, 4),
            },
            "vehicle": self.vehicle.name,
        }
