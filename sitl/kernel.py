"""The simulation's inner loop compiled (numba): thruster lag and power, the 6-DOF model of
:mod:`sitl.dynamics`, semi-implicit Euler, seabed contact and distance, for several fixed steps in
one call.

Why compiled: one physics step is ~200 scalar operations; as Python floats they cost ~13 us, and
the emulator takes 4 steps per 10 ms control period, so physics alone capped an in-process trial
near 80x real time. In machine code a step costs well under a microsecond and the call overhead is
paid once per control period.

The loop only does what needs no Python: it stops after the step where the simulation must act
(the obstacle clearance band needs an exact query: :meth:`sitl.simulation.Simulation._check_world`,
or the battery voltage moved enough for a new thrust curve), and the caller continues it. The
slow sub-rate (battery, Gauss-Markov current: :func:`slow_update`) runs inside it, on standard
normals the caller draws ahead from the current's generator. The operations are
those of the pure-Python formulation it replaced, in the same order, without fast-math, so a flight
is reproduced to rounding (the tests compare it with :func:`sitl.dynamics.derivative`).

State lives in flat float64 / int64 arrays (layout constants below) owned by the simulation.
Without numba, :data:`AVAILABLE` is False and the same functions run as plain Python (same results, slow).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from companion.planning.jit import AVAILABLE as AVAILABLE  # re-exported: kernels.AVAILABLE
from companion.planning.jit import njit

# -- model parameters P (float64): see sitl.dynamics.model_array
P_M = 0          # mass matrix M, 36 values row-major
P_MINV = 36      # M^-1, 36 values row-major
P_DLIN = 72      # linear damping, 6
P_DQUAD = 78     # quadratic damping, 6
P_WEIGHT = 84
P_BUOY = 85
P_COG = 86       # 3
P_COB = 89       # 3
P_HEIGHT = 92
P_MODEL_SIZE = 93
# simulation constants appended after the model
P_H = 93         # step (s)
P_ALPHA = 94     # thruster lag factor per step
P_SEABED = 95    # deepest centre depth (m)
P_HOTEL = 96     # hotel load (W)
P_DANGER = 97    # danger clearance (m)
# battery (sitl.battery.BatteryParams) and current (sitl.environment.CurrentProcess) constants
P_BAT_CELLS = 98
P_BAT_CAP_AH = 99
P_BAT_R = 100
P_BAT_SOC0 = 101
P_CUR_MU = 102
P_CUR_SIGMA = 103
P_CUR_AXES = 104
P_CUR_MEAN = 105  # 3
P_OCV_N = 108     # table length n, then n states of charge, then n cell voltages
P_OCV = 109
# then the thrusters (m of them, :func:`thrusters_at` = P_OCV + 2 n): m propeller signs, the
# thrust curve C (C_SIZE), the allocation matrix (6 x m, row-major)

# -- state S (float64)
S_ETA = 0        # north, east, down, roll, pitch, yaw
S_NU = 6         # u, v, w, p, q, r
S_NU_DOT = 12
S_VEL = 18       # NED velocity, 3
S_TAU = 21       # wrench, 6
S_POWER = 27
S_ENERGY = 28    # J accumulated since the last slow update
S_DIST = 29
S_CURRENT = 30   # water velocity NED, 3
S_TAU_TARGET = 33  # 6
S_K_FWD = 39
S_K_REV = 40
S_GAP = 41       # clearance band reference: gap (m), north, east
S_MIN_GAP = 44
S_BAT_V = 45     # battery (sitl.battery.BatteryState): terminal voltage (V), current (A),
S_BAT_I = 46     # charge used (mAh), energy delivered (Wh), remaining (%)
S_BAT_MAH = 47
S_BAT_WH = 48
S_BAT_PCT = 49
S_CURVE_V = 50   # the voltage the thrust curve C was evaluated at
# disturbances (sitl.disturbances; set through Simulation's public setters, read every step)
S_DIST_ON = 51   # 1.0 when any of the payload, centre-of-pressure or tether terms is set
S_PAYLOAD_N = 52  # extra weight (N, + = down in NED), acting at the centre of gravity
S_COP = 53       # centre of pressure of the hull's drag (m, body, from the body origin), 3
S_TETHER_ON = 56  # 1.0: the tether is attached
S_TETHER_ANCHOR = 57  # its surface end (north, east m; down 0), 2
S_TETHER_K = 59  # 0.5 rho Cd diameter (N s^2/m^3): drag per metre per (m/s)^2
S_TETHER_LEN = 60  # wetted length (m); the straight line from anchor to vehicle when longer
S_TETHER_ATTACH = 61  # attachment point (m, body), 3
S_DIST_WRENCH = 64  # the last step's disturbance wrench (X, Y, Z N; K, M, N N m; body), 6
S_SIZE = 70      # then the thrusters' thrust (m values, N) and steady-state targets (m values, N)

# -- counters I (int64)
I_STEPS = 0
I_ACC = 1        # steps since the last slow update
I_SEABED = 2     # seabed contacts
I_ON_SEABED = 3
I_SLOW = 4       # slow update every this many steps
I_WORLD = 5      # 1: check the clearance band after every step
I_NEED_WORLD = 6  # set by the loop: the band needs an exact query now
I_NEED_CURVE = 7  # set by the loop: the voltage moved >= CURVE_STEP_V from the curve's
I_NOISE = 8       # next unused normal in the caller's noise array
I_SLOW_COUNT = 9  # slow updates so far (the battery reading changes only then)
I_NEED_NOISE = 10  # set by the loop: the next step's slow update needs more of the current's normals
I_SENSOR_ROW = 11  # next unused row of the sensors' normals (sample_next)
I_SIZE = 12

CURVE_STEP_V = 0.02  # re-evaluate the thrust curve once the voltage moved 20 mV (0.15 % of thrust)

# -- sensor constants Q (float64): sitl.sensors.SensorParams and the water (sitl.environment)
Q_DEPTH_OFFSET = 0  # m
Q_DEPTH_NOISE = 1   # m
Q_ATTITUDE = 2      # rad
Q_GYRO = 3          # rad/s
Q_POSITION = 4      # m
Q_VELOCITY = 5      # m/s
Q_TEMPERATURE = 6   # degC (noise)
Q_RHO = 7           # water density kg/m^3
Q_G = 8             # gravity m/s^2
Q_WATER_T = 9       # water temperature degC
Q_SURFACE_PA = 10   # surface pressure Pa (sitl.environment.SURFACE_PRESSURE_PA)
Q_SIZE = 11
SENSOR_NORMALS = 14  # standard normals per sample (sitl.sensors.sample_values' n)

# -- position filter state F (float64): sitl.autopilot.position_filter.PositionFilter
F_NORTH = 0      # estimate (m)
F_EAST = 1
F_PRIMED = 2     # 1 once the first fix was taken
F_SIZE = 3

# -- estimate E (float64): written by estimate(): the sample (sitl.sensors.Measurement's field
# order, 15 values), the filtered north/east (m from the fix's origin); read by it: that origin
# (m, in the sensors' frame) and whether there is a position system (1.0) or not (0.0)
E_NORTH = 15
E_EAST = 16
E_ORIGIN_N = 17
E_ORIGIN_E = 18
E_POSITION = 19
E_SIZE = 20


# -- thrust curve C (float64): the T200 fit at one voltage, see sitl.thrusters.pwm_list_to_thrust
C_LO = 0         # deadband low / high edge (us)
C_HI = 1
C_SPAN_F = 2     # PWM_MAX - high edge, low edge - PWM_MIN (us)
C_SPAN_R = 3
C_FMAX = 4       # fwd_max / (1 + c_fwd), rev_max / (1 + c_rev) (N)
C_RMAX = 5
C_CF = 6
C_CR = 7
C_SIZE = 8


@njit(cache=True)
def thrusters_at(P):  # pragma: no cover - compiled
    """Where the thrusters' constants start in ``P`` (after the OCV table)."""
    return P_OCV + 2 * int(P[P_OCV_N])


@njit(cache=True)
def set_targets(pwm, C, signs, alloc, target, S):  # pragma: no cover - compiled
    """Steady-state thrust per thruster for motor PWMs ``pwm`` (us) on curve ``C`` into ``target``
    (mirrored about 1500 us for reversed propellers, as :func:`sitl.thrusters.motor_pwm`), and the
    wrench it makes, ``alloc @ target``, into the state's target wrench."""
    for k in range(pwm.shape[0]):
        sg = signs[k]
        p = pwm[k] if sg > 0.0 else 3000.0 - pwm[k]
        p = 1100.0 if p < 1100.0 else 1900.0 if p > 1900.0 else p
        if p > C[C_HI]:
            x = (p - C[C_HI]) / C[C_SPAN_F]
            t = C[C_FMAX] * (x + C[C_CF] * x * x)
        elif p < C[C_LO]:
            x = (C[C_LO] - p) / C[C_SPAN_R]
            t = -C[C_RMAX] * (x + C[C_CR] * x * x)
        else:
            t = 0.0
        target[k] = sg * t
    for i in range(6):
        acc = 0.0
        for k in range(target.shape[0]):
            acc += alloc[i, k] * target[k]
        S[S_TAU_TARGET + i] = acc


@njit(cache=True)
def accel(P, down, cf, sf, ct, st, ur, vr, wr, p, q, r, tau, out):  # pragma: no cover - compiled
    """nu_dot into ``out[0:6]`` for depth ``down``, roll/pitch cosines/sines, the water-relative
    velocity and the fully submerged wrench ``tau`` (6): the equations of :mod:`sitl.dynamics`."""
    # a = M11 nu1 + M12 nu2, b = M21 nu1 + M22 nu2; C nu = [nu2 x a ; nu1 x a + nu2 x b]
    a0 = P[0] * ur + P[1] * vr + P[2] * wr + P[3] * p + P[4] * q + P[5] * r
    a1 = P[6] * ur + P[7] * vr + P[8] * wr + P[9] * p + P[10] * q + P[11] * r
    a2 = P[12] * ur + P[13] * vr + P[14] * wr + P[15] * p + P[16] * q + P[17] * r
    b0 = P[18] * ur + P[19] * vr + P[20] * wr + P[21] * p + P[22] * q + P[23] * r
    b1 = P[24] * ur + P[25] * vr + P[26] * wr + P[27] * p + P[28] * q + P[29] * r
    b2 = P[30] * ur + P[31] * vr + P[32] * wr + P[33] * p + P[34] * q + P[35] * r
    c0 = q * a2 - r * a1
    c1 = r * a0 - p * a2
    c2 = p * a1 - q * a0
    c3 = vr * a2 - wr * a1 + q * b2 - r * b1
    c4 = wr * a0 - ur * a2 + r * b0 - p * b2
    c5 = ur * a1 - vr * a0 + p * b1 - q * b0
    f = down / P[P_HEIGHT] + 0.5
    f = 0.0 if f < 0.0 else 1.0 if f > 1.0 else f
    w = P[P_WEIGHT]
    b = f * P[P_BUOY]
    xg, yg, zg = P[P_COG], P[P_COG + 1], P[P_COG + 2]
    xb, yb, zb = P[P_COB], P[P_COB + 1], P[P_COB + 2]
    wb = w - b
    ym = yg * w - yb * b
    zm = zg * w - zb * b
    xm = xg * w - xb * b
    g0 = wb * st
    g1 = -wb * ct * sf
    g2 = -wb * ct * cf
    g3 = -ym * ct * cf + zm * ct * sf
    g4 = zm * st + xm * ct * cf
    g5 = -xm * ct * sf - ym * st
    dl = P_DLIN
    dq = P_DQUAD
    f0 = f * tau[0] - c0 - (P[dl] + P[dq] * abs(ur)) * ur - g0
    f1 = f * tau[1] - c1 - (P[dl + 1] + P[dq + 1] * abs(vr)) * vr - g1
    f2 = f * tau[2] - c2 - (P[dl + 2] + P[dq + 2] * abs(wr)) * wr - g2
    f3 = f * tau[3] - c3 - (P[dl + 3] + P[dq + 3] * abs(p)) * p - g3
    f4 = f * tau[4] - c4 - (P[dl + 4] + P[dq + 4] * abs(q)) * q - g4
    f5 = f * tau[5] - c5 - (P[dl + 5] + P[dq + 5] * abs(r)) * r - g5
    i = P_MINV
    for k in range(6):
        j = i + 6 * k
        out[k] = P[j] * f0 + P[j + 1] * f1 + P[j + 2] * f2 + P[j + 3] * f3 + P[j + 4] * f4 + P[j + 5] * f5


@njit(cache=True)
def ocv(P, soc):  # pragma: no cover - compiled
    """Open-circuit pack voltage at ``soc``: :func:`sitl.battery.open_circuit_voltage` (its
    ``interp``, bisect included, operation for operation)."""
    n = int(P[P_OCV_N])
    xs = P_OCV
    fs = P_OCV + n
    if soc < P[xs]:
        v = P[fs]
    else:
        lo = 0
        hi = n
        while lo < hi:  # bisect_right
            mid = (lo + hi) // 2
            if soc < P[xs + mid]:
                hi = mid
            else:
                lo = mid + 1
        j = lo - 1
        if j >= n - 1:
            v = P[fs + n - 1]
        elif P[xs + j] == soc:
            v = P[fs + j]
        else:
            slope = (P[fs + j + 1] - P[fs + j]) / (P[xs + j + 1] - P[xs + j])
            v = slope * (soc - P[xs + j]) + P[fs + j]
    return P[P_BAT_CELLS] * v


@njit(cache=True)
def slow_update(P, S, I, N):  # pragma: no cover - compiled
    """The slow sub-rate: the battery drawn at the mean power since the last one
    (:func:`sitl.battery.step`), then the current advanced by that interval
    (:meth:`sitl.environment.CurrentProcess.step`, its normals from ``N`` at ``I[I_NOISE]``);
    flags a new thrust curve when the voltage moved :data:`CURVE_STEP_V`."""
    interval = I[I_ACC] * P[P_H]
    power = S[S_ENERGY] / interval
    R = P[P_BAT_R]
    soc = S[S_BAT_PCT] / 100.0
    voc = ocv(P, soc)
    if power <= 0.0:
        current = 0.0
    else:
        disc = voc * voc - 4.0 * R * power
        if disc < 0.0:
            disc = 0.0
        current = (voc - math.sqrt(disc)) / (2.0 * R)
    delivered = (voc - current * R) * current if power > 0 else 0.0
    mah = S[S_BAT_MAH] + current * interval / 3.6
    S[S_BAT_MAH] = mah
    S[S_BAT_WH] = S[S_BAT_WH] + delivered * interval / 3600.0
    soc_new = P[P_BAT_SOC0] - mah / (1000.0 * P[P_BAT_CAP_AH])
    soc_new = 0.0 if soc_new < 0.0 else soc_new
    S[S_BAT_V] = ocv(P, soc_new) - current * R
    S[S_BAT_I] = current
    S[S_BAT_PCT] = 100.0 * soc_new
    S[S_ENERGY] = 0.0
    I[I_ACC] = 0
    I[I_SLOW_COUNT] += 1
    if abs(S[S_BAT_V] - S[S_CURVE_V]) >= CURVE_STEP_V:
        I[I_NEED_CURVE] = 1
    mu = P[P_CUR_MU]
    sigma = P[P_CUR_SIGMA]
    k = int(P[P_CUR_AXES])
    if sigma > 0.0:
        s = sigma * math.sqrt(interval)
        j = I[I_NOISE]
        for i in range(k):
            S[S_CURRENT + i] += -mu * (S[S_CURRENT + i] - P[P_CUR_MEAN + i]) * interval + s * N[j + i]
        I[I_NOISE] = j + k
    else:
        for i in range(k):
            S[S_CURRENT + i] += -mu * (S[S_CURRENT + i] - P[P_CUR_MEAN + i]) * interval


#: Gauss-Legendre nodes and weights on [0, 1] (3 points: exact for the tether's quadratic drag
#: profile up to degree 5 along its length).
_GL_S = (0.5 - 0.5 * math.sqrt(0.6), 0.5, 0.5 + 0.5 * math.sqrt(0.6))
_GL_W = (5.0 / 18.0, 8.0 / 18.0, 5.0 / 18.0)


class Motion(NamedTuple):
    """The vehicle's motion at one step, as the disturbance model reads it: NED position (m),
    body velocity (m/s), body velocity relative to the water (m/s), body rates (rad/s)."""

    n: float
    e: float
    d: float
    u: float
    v: float
    w: float
    ur: float
    vr: float
    wr: float
    p: float
    q: float
    r: float


@njit(cache=True)
def disturbance_wrench(P, S, R, m, out):  # pragma: no cover - compiled
    """The disturbances' body wrench (X, Y, Z N; K, M, N N m) into ``out[0:6]``; ``R`` the
    body-to-NED rotation (row-major 9), ``m`` the step's :class:`Motion`.

    * payload: its weight ``S[S_PAYLOAD_N]`` down in NED at the centre of gravity (the origin);
    * centre of pressure: the moment r_cop x F_d of the hull's linear drag
      F_d = -(d_lin + d_quad |nu_r|) nu_r taken at ``S[S_COP]`` instead of the origin (the force is
      the model's own; only its lever is new);
    * tether: a straight, neutrally buoyant line from the surface anchor to the attachment point,
      of wetted length L (>= the straight distance), moving with s times the vehicle's velocity at
      s along it (0 at the anchor); the water's velocity relative to it, normal to the line, drags
      k |w_n| w_n per metre; the vehicle carries the lever-rule share L int_0^1 s f(s) ds
      (a line held at both ends), applied at the attachment point.
    """
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R[0], R[1], R[2], R[3], R[4], R[5], R[6], R[7], R[8]
    n_, e_, d_, u, v, w, ur, vr, wr, p, q, r = m
    wp = S[S_PAYLOAD_N]
    fx = wp * r20
    fy = wp * r21
    fz = wp * r22
    dl = P_DLIN
    dq = P_DQUAD
    dx = -(P[dl] + P[dq] * abs(ur)) * ur
    dy = -(P[dl + 1] + P[dq + 1] * abs(vr)) * vr
    dz = -(P[dl + 2] + P[dq + 2] * abs(wr)) * wr
    cx, cy, cz = S[S_COP], S[S_COP + 1], S[S_COP + 2]
    mx = cy * dz - cz * dy
    my = cz * dx - cx * dz
    mz = cx * dy - cy * dx
    if S[S_TETHER_ON] != 0.0:
        ax, ay, az = S[S_TETHER_ATTACH], S[S_TETHER_ATTACH + 1], S[S_TETHER_ATTACH + 2]
        tn = n_ + r00 * ax + r01 * ay + r02 * az - S[S_TETHER_ANCHOR]
        te = e_ + r10 * ax + r11 * ay + r12 * az - S[S_TETHER_ANCHOR + 1]
        td = d_ + r20 * ax + r21 * ay + r22 * az
        slant = math.sqrt(tn * tn + te * te + td * td)
        if slant > 1e-6:
            tn /= slant
            te /= slant
            td /= slant
            length = S[S_TETHER_LEN] if S[S_TETHER_LEN] > slant else slant
            # the attachment point's NED velocity (rotation's share included)
            bu = u + q * az - r * ay
            bv = v + r * ax - p * az
            bw = w + p * ay - q * ax
            vn = r00 * bu + r01 * bv + r02 * bw
            ve = r10 * bu + r11 * bv + r12 * bw
            vd = r20 * bu + r21 * bv + r22 * bw
            cn, ce, cd = S[S_CURRENT], S[S_CURRENT + 1], S[S_CURRENT + 2]
            k = S[S_TETHER_K]
            gn = 0.0
            ge = 0.0
            gd = 0.0
            for i in range(3):
                s_ = _GL_S[i]
                wn = cn - s_ * vn
                we = ce - s_ * ve
                wd = cd - s_ * vd
                along = wn * tn + we * te + wd * td
                wn -= along * tn
                we -= along * te
                wd -= along * td
                c = _GL_W[i] * s_ * k * math.sqrt(wn * wn + we * we + wd * wd)
                gn += c * wn
                ge += c * we
                gd += c * wd
            gn *= length
            ge *= length
            gd *= length
            bx = r00 * gn + r10 * ge + r20 * gd
            by = r01 * gn + r11 * ge + r21 * gd
            bz = r02 * gn + r12 * ge + r22 * gd
            fx += bx
            fy += by
            fz += bz
            mx += ay * bz - az * by
            my += az * bx - ax * bz
            mz += ax * by - ay * bx
    out[0], out[1], out[2], out[3], out[4], out[5] = fx, fy, fz, mx, my, mz


@njit(cache=True)
def advance(P, S, I, pwm, N, n):  # pragma: no cover - compiled
    """Up to ``n`` fixed steps with motor PWMs ``pwm`` (us, one per thruster) held; returns the
    steps taken, or -1 (nothing done) when a PWM is not finite. Runs the slow update when due on
    the current's normals in ``N`` from ``I[I_NOISE]``; stops early before a step whose slow update
    would run out of them (setting ``I[I_NEED_NOISE]``: the caller draws more and continues), and
    after a step that sets ``I[I_NEED_WORLD]`` (the clearance band could hold a new minimum or a
    threshold) or ``I[I_NEED_CURVE]``. The thrusters' constants and state are views into ``P``
    and ``S`` (layouts above): one call passes six arguments, not eleven (each costs the call)."""
    for k in range(pwm.shape[0]):
        if not math.isfinite(pwm[k]):
            return -1
    m = pwm.shape[0]
    b = thrusters_at(P)
    signs = P[b:b + m]
    C = P[b + m:b + m + C_SIZE]
    alloc = P[b + m + C_SIZE:b + m + C_SIZE + 6 * m].reshape((6, m))
    thrust = S[S_SIZE:S_SIZE + m]
    target = S[S_SIZE + m:S_SIZE + 2 * m]
    set_targets(pwm, C, signs, alloc, target, S)
    h = P[P_H]
    al = P[P_ALPHA]
    seabed = P[P_SEABED]
    nu_dot = np.empty(6)
    R = np.empty(9)
    dw = S[S_DIST_WRENCH:S_DIST_WRENCH + 6]
    tau = S[S_TAU:S_TAU + 6]
    taken = 0
    noise_per_update = int(P[P_CUR_AXES]) if P[P_CUR_SIGMA] > 0.0 else 0
    for _ in range(n):
        if I[I_ACC] + 1 >= I[I_SLOW] and I[I_NOISE] + noise_per_update > N.shape[0]:
            I[I_NEED_NOISE] = 1
            return taken
        # Thrusters: exact first-order lag on each thrust and (the map being linear) on the wrench;
        # electrical power P = k |T|^1.5 in the motor frame (+ = the propeller's efficient direction).
        pf = 0.0
        pr = 0.0
        for k in range(thrust.shape[0]):
            t = thrust[k] + al * (target[k] - thrust[k])
            thrust[k] = t
            t *= signs[k]
            if t > 0.0:
                pf += t * math.sqrt(t)
            elif t < 0.0:
                pr -= t * math.sqrt(-t)
        for k in range(6):
            tau[k] = tau[k] + al * (S[S_TAU_TARGET + k] - tau[k])
        power = S[S_K_FWD] * pf + S[S_K_REV] * pr + P[P_HOTEL]
        S[S_POWER] = power
        S[S_ENERGY] += power * h
        I[I_ACC] += 1

        # Rigid body: semi-implicit Euler.
        n_, e_, d_, phi, theta, psi = S[0], S[1], S[2], S[3], S[4], S[5]
        u, v, w, p, q, r = S[6], S[7], S[8], S[9], S[10], S[11]
        cf, sf = math.cos(phi), math.sin(phi)
        ct, st = math.cos(theta), math.sin(theta)
        cp, sp = math.cos(psi), math.sin(psi)
        r00 = cp * ct
        r01 = -sp * cf + cp * st * sf
        r02 = sp * sf + cp * cf * st
        r10 = sp * ct
        r11 = cp * cf + sf * st * sp
        r12 = -cp * sf + st * sp * cf
        r20 = -st
        r21 = ct * sf
        r22 = ct * cf
        if S[S_DIST_ON] != 0.0:
            R[0], R[1], R[2], R[3], R[4], R[5], R[6], R[7], R[8] = r00, r01, r02, r10, r11, r12, r20, r21, r22
        cn, ce, cd = S[S_CURRENT], S[S_CURRENT + 1], S[S_CURRENT + 2]
        ur = u - (r00 * cn + r10 * ce + r20 * cd)
        vr = v - (r01 * cn + r11 * ce + r21 * cd)
        wr = w - (r02 * cn + r12 * ce + r22 * cd)
        accel(P, d_, cf, sf, ct, st, ur, vr, wr, p, q, r, tau, nu_dot)
        if S[S_DIST_ON] != 0.0:
            # Only when a disturbance is set: without one the step is the undisturbed model's,
            # operation for operation (the trial fingerprints stay).
            disturbance_wrench(P, S, R, Motion(n_, e_, d_, u, v, w, ur, vr, wr, p, q, r), dw)
            i = P_MINV
            for k in range(6):
                j = i + 6 * k
                nu_dot[k] += (P[j] * dw[0] + P[j + 1] * dw[1] + P[j + 2] * dw[2] + P[j + 3] * dw[3]
                              + P[j + 4] * dw[4] + P[j + 5] * dw[5])
        u += h * nu_dot[0]
        v += h * nu_dot[1]
        w += h * nu_dot[2]
        p += h * nu_dot[3]
        q += h * nu_dot[4]
        r += h * nu_dot[5]
        vn = r00 * u + r01 * v + r02 * w
        ve = r10 * u + r11 * v + r12 * w
        vd = r20 * u + r21 * v + r22 * w
        tt = st / ct
        phi += h * (p + (sf * q + cf * r) * tt)
        theta += h * (cf * q - sf * r)
        psi += h * (sf * q + cf * r) / ct
        if psi > math.pi:
            psi -= 2.0 * math.pi
        elif psi < -math.pi:
            psi += 2.0 * math.pi
        n_ += h * vn
        e_ += h * ve
        d_ += h * vd
        if d_ > seabed:
            # Seabed: the hull rests on the bottom; drop the downward NED velocity component.
            d_ = seabed
            if vd > 0.0:
                u -= vd * r20
                v -= vd * r21
                w -= vd * r22
                vd = 0.0
            if I[I_ON_SEABED] == 0:
                I[I_SEABED] += 1
                I[I_ON_SEABED] = 1
        elif I[I_ON_SEABED] != 0 and d_ < seabed - 0.01:
            I[I_ON_SEABED] = 0
        S[0], S[1], S[2], S[3], S[4], S[5] = n_, e_, d_, phi, theta, psi
        S[6], S[7], S[8], S[9], S[10], S[11] = u, v, w, p, q, r
        for k in range(6):
            S[S_NU_DOT + k] = nu_dot[k]
        S[S_VEL], S[S_VEL + 1], S[S_VEL + 2] = vn, ve, vd
        S[S_DIST] += h * math.sqrt(vn * vn + ve * ve + vd * vd)
        I[I_STEPS] += 1
        taken += 1
        if I[I_ACC] >= I[I_SLOW]:
            slow_update(P, S, I, N)
        if I[I_WORLD] != 0 and band_needs_query(S, P[P_DANGER], n_, e_):
            I[I_NEED_WORLD] = 1
        if I[I_NEED_WORLD] != 0 or I[I_NEED_CURVE] != 0:
            return taken
    return taken


@njit(cache=True)
def band_needs_query(S, danger, n_, e_):  # pragma: no cover - compiled
    """Clearance is 1-Lipschitz in position: after moving d from the reference point it lies within
    gap_ref +- d, so the exact query is only needed when that band could hold a new minimum (beyond
    a small tolerance) or straddles the collision (0) or danger threshold."""
    moved = math.hypot(n_ - S[S_GAP + 1], e_ - S[S_GAP + 2])
    low = S[S_GAP] - moved
    high = S[S_GAP] + moved
    min_gap = S[S_MIN_GAP]
    tol = 0.005 + 0.02 * max(min_gap, 0.0)
    return not (low >= min_gap - tol and not (low < 0.0 <= high) and not (low < danger <= high))


@njit(cache=True)
def sense(S, Q, N, row, out):  # pragma: no cover - compiled
    """One noisy sample of every sensor from the true state in ``S`` on the 14 standard normals
    ``N[row]``, into ``out[0:15]``: :func:`sitl.sensors.sample_values`, operation for operation
    (its Python ``max`` and ``wrap_pi`` modulo included: numba's float ``%`` is Python's)."""
    n = N[row]
    depth = S[S_ETA + 2] + Q[Q_DEPTH_OFFSET] + Q[Q_DEPTH_NOISE] * n[0]
    pa = Q[Q_ATTITUDE]
    gy = Q[Q_GYRO]
    pos = Q[Q_POSITION]
    vs = Q[Q_VELOCITY]
    out[0] = depth
    out[1] = Q[Q_SURFACE_PA] + Q[Q_RHO] * Q[Q_G] * (0.0 if 0.0 > depth else depth)
    out[2] = Q[Q_WATER_T] + Q[Q_TEMPERATURE] * n[1]
    out[3] = S[S_ETA + 3] + pa * n[2]
    out[4] = S[S_ETA + 4] + pa * n[3]
    out[5] = (S[S_ETA + 5] + pa * n[4] + math.pi) % (2.0 * math.pi) - math.pi
    out[6] = S[S_NU + 3] + gy * n[5]
    out[7] = S[S_NU + 4] + gy * n[6]
    out[8] = S[S_NU + 5] + gy * n[7]
    out[9] = S[S_ETA] + pos * n[8]
    out[10] = S[S_ETA + 1] + pos * n[9]
    out[11] = S[S_ETA + 2] + pos * n[10]
    out[12] = S[S_VEL] + vs * n[11]
    out[13] = S[S_VEL + 1] + vs * n[12]
    out[14] = S[S_VEL + 2] + vs * n[13]


@njit(cache=True)
def filter_update(F, north_m, east_m, vn_m_s, ve_m_s, dt_s, gain):  # pragma: no cover - compiled
    """:meth:`sitl.autopilot.position_filter.PositionFilter.update` on state ``F`` with its gain
    for ``dt_s`` (the caller's: computed once per distinct interval): the first fix is taken as
    is, a non-positive interval changes nothing, else predict with the velocity and correct."""
    if F[F_PRIMED] == 0.0:
        F[F_NORTH] = north_m
        F[F_EAST] = east_m
        F[F_PRIMED] = 1.0
    elif dt_s > 0.0:
        n = F[F_NORTH] + dt_s * vn_m_s
        e = F[F_EAST] + dt_s * ve_m_s
        F[F_NORTH] = n + gain * (north_m - n)
        F[F_EAST] = e + gain * (east_m - e)


@njit(cache=True)
def sample_next(S, I, Q, N, out):  # pragma: no cover - compiled
    """:func:`sense` on the next unused row of ``N`` (``I[I_SENSOR_ROW]``, then advanced); False
    (nothing done) when ``N`` is used up: the caller draws the next block and calls again."""
    row = I[I_SENSOR_ROW]
    if row >= N.shape[0]:
        return False
    I[I_SENSOR_ROW] = row + 1
    sense(S, Q, N, row, out)
    return True


@njit(cache=True)
def estimate(S, I, Q, N, F, E, dt_s, gain):  # pragma: no cover - compiled
    """The emulator's per-step estimate into ``E`` (layout E): :func:`sample_next`, then, with a
    position system, the fix shifted by ``-(E[E_ORIGIN_N], E[E_ORIGIN_E])`` (m) through
    :func:`filter_update`; without one the north/east position and velocity read 0. False
    (nothing done, the filter untouched) when ``N`` is used up, as :func:`sample_next`."""
    if not sample_next(S, I, Q, N, E):
        return False
    if E[E_POSITION] != 0.0:
        filter_update(F, E[9] - E[E_ORIGIN_N], E[10] - E[E_ORIGIN_E], E[12], E[13], dt_s, gain)
        E[E_NORTH] = F[F_NORTH]
        E[E_EAST] = F[F_EAST]
    else:
        E[12] = 0.0
        E[13] = 0.0
        E[E_NORTH] = 0.0
        E[E_EAST] = 0.0
    return True
