"""The autopilot's per-step control arithmetic compiled (numba): AC_PID, the attitude, depth and
horizontal position controllers of :mod:`sitl.autopilot.controllers`, the waypoint follower of
:mod:`sitl.autopilot.navigation`, and AUTO/GUIDED's whole waypoint step (navigator -> xy, depth
and attitude controllers) in one call.

Why compiled: AUTO and GUIDED run navigator, five PIDs and three controllers every 10 ms control
period, ~300 scalar operations that as Python floats cost ~20 us a step (two thirds of the
autopilot's time in an AUTO trial); compiled, the whole step is one call of ~2.5 us, most of it
the call itself (:func:`nav_step`).

The controller classes keep their gains, filter states and the per-step parameters in flat float64
arrays (layouts below) that these functions read and write: one implementation, called by the
classes' methods one controller at a time and by :func:`nav_step` all at once, so the state is the
same whichever path ran the previous step. The operations are those of the pure-Python
formulation they replaced, in the same order, without fast-math, so a flight is reproduced
bit for bit; where Python's float arithmetic is not the C library's, it is written out:

* ``math.hypot`` is CPython's own algorithm (``vector_norm`` in Modules/mathmodule.c: scaled,
  exact squares summed with their rounding errors, one correction step; 3.12 changed it, both are
  here: :func:`py_hypot`), not libm's ``hypot``, which numba calls and which rounds differently
  in ~1 case in 200;
* Python's ``x ** 2`` is libm's ``pow(x, 2.0)``, which is not always ``x * x`` (~1 in 1000
  differ); the compiler turns a constant exponent into ``x * x``, so the exponent is read from the
  navigator's array (``N_TWO``) and libm's ``pow`` is called as CPython calls it.

Python's ``%`` and ``math.degrees``/``atan``/``atan2``/``sin``/``cos``/``sqrt`` are the same in
numba (it follows CPython's float modulo; the rest are the same libm calls or one multiply).
Without numba, :data:`sitl.kernel.AVAILABLE` is False and the same functions run as plain Python.
"""

from __future__ import annotations

import math
import sys

from sitl.kernel import njit

GRAVITY_CM_S2 = 980.665
MAX_RATE_RAD_S = math.radians(90.0)
_PI, _TWO_PI = math.pi, 2.0 * math.pi  # sitl.geodesy.wrap_pi's constants
_T27 = 134217729.0  # 2**27 + 1: Veltkamp's split of a double into two 26-bit halves (CPython's hypot)
_DBL_MIN = 2.2250738585072014e-308

# -- one AC_PID (gains, then state) at an offset o of its owner's array
PID_KP = 0
PID_KI = 1
PID_KD = 2
PID_FF = 3
PID_IMAX = 4
PID_FLTT = 5     # target, error and derivative filter cut-offs (Hz, 0 = off)
PID_FLTE = 6
PID_FLTD = 7
PID_TARGET = 8   # filtered target
PID_ERROR = 9    # filtered error
PID_DERIV = 10   # filtered derivative of the error
PID_INTEG = 11   # integrator
PID_PRIMED = 12  # 1.0 once the first sample set the filters
PID_SIZE = 13

# -- attitude controller: angle P gains (roll, pitch, yaw), then the three rate PIDs
A_ANG_P = 0
A_RATE = 3       # roll rate PID at A_RATE, pitch at A_RATE + PID_SIZE, yaw at A_RATE + 2 PID_SIZE
A_SIZE = 3 + 3 * PID_SIZE

# -- depth controller: state, then the parameters it reads every step (mirrored from Params)
Z_INTEG = 0
Z_CLIMB_T = 1    # last climb-rate target (cm/s, up positive)
Z_POSZ_P = 2
Z_VELZ_P = 3
Z_ACCZ_P = 4
Z_ACCZ_I = 5
Z_ACCZ_IMAX = 6
Z_SIZE = 7
Z_PARAMS = {"PSC_POSZ_P": Z_POSZ_P, "PSC_VELZ_P": Z_VELZ_P, "PSC_ACCZ_P": Z_ACCZ_P, "PSC_ACCZ_I": Z_ACCZ_I,
            "PSC_ACCZ_IMAX": Z_ACCZ_IMAX}

# -- horizontal controller: north and east velocity PIDs, the saturation flag, mirrored parameters
X_VEL_N = 0
X_VEL_E = PID_SIZE
X_SAT = 2 * PID_SIZE  # 1.0: a command reached +-1 last step (the integrators hold)
X_POSXY_P = X_SAT + 1
X_VELXY_FF = X_SAT + 2
X_ANGLE_MAX = X_SAT + 3
X_SIZE = X_SAT + 4
X_PARAMS = {"PSC_POSXY_P": X_POSXY_P, "PSC_VELXY_FF": X_VELXY_FF, "ANGLE_MAX": X_ANGLE_MAX}

# -- waypoint navigator (local NED m, m/s, m/s^2)
N_ORIGIN_N = 0
N_ORIGIN_E = 1
N_DEST_N = 2
N_DEST_E = 3
N_DEST_D = 4
N_SPEED = 5
N_ACCEL = 6
N_POS_P = 7
N_END_SPEED = 8
N_TWO = 9        # 2.0, the exponent of Python's ``** 2`` read at run time (see the module docstring)
N_SIZE = 10

# -- what one navigator step reports (NavTarget's fields in order), from T_NORTH of an output array
T_NORTH = 0
T_EAST = 1
T_DEPTH = 2
T_VN_FF = 3
T_VE_FF = 4
T_DIST = 5
T_HDIST = 6
T_BEARING = 7
T_PASSED = 8     # 1.0: a fast waypoint's along-track point reached the end
T_SIZE = 9

# -- a navigating mode's block (sitl.autopilot.context.ModeContext): the four controllers' arrays
# and nav_step's output (six motor inputs, whether the heading target moved, the navigator's report)
B_NAV = 0
B_XY = B_NAV + N_SIZE
B_ZC = B_XY + X_SIZE
B_ATT = B_ZC + Z_SIZE
B_OUT = B_ATT + A_SIZE
O_ROLL = 0
O_PITCH = 1
O_YAW = 2
O_THROTTLE = 3
O_FORWARD = 4
O_LATERAL = 5
O_YAW_SET = 6     # 1.0: the navigator's bearing became the heading target this step
O_NAV = 7         # T_SIZE values
O_SIZE = O_NAV + T_SIZE
B_SIZE = B_OUT + O_SIZE

# nav_step's flags: which of the optional targets are set (None in Python otherwise)
F_NAV_ACTIVE = 1
F_FIXED_YAW = 2
F_YAW_TARGET = 4
F_XY_TARGET = 8
F_DEPTH_TARGET = 16


def _sig(result: str, args: str) -> str:
    """A numba signature from one letter an argument (a: contiguous float64 array, f: float64, i: int64,
    b: boolean). Explicit, so an int or a bool where a float is expected is converted at the call
    rather than compiled anew (seconds) in the middle of a flight."""
    names = {"a": "float64[::1]", "f": "float64", "i": "int64", "b": "boolean"}
    return f"{result}({', '.join(names[c] for c in args)})"


@njit(_sig("float64", "ff"), cache=True)
def lowpass_alpha(cutoff_hz, dt):  # pragma: no cover - compiled
    """AC_PID's calc_lowpass_alpha_dt: dt / (dt + 1 / (2 pi f)); 1 (no filter) for f <= 0."""
    if cutoff_hz <= 0.0:
        return 1.0
    rc = 1.0 / (2.0 * math.pi * cutoff_hz)
    return dt / (dt + rc)


@njit(_sig("float64", "fffi"), cache=True)
def _norm_311(x, y, mx, max_e):  # pragma: no cover - compiled
    """CPython 3.10/3.11's ``vector_norm`` of finite magnitudes ``x``, ``y`` (largest ``mx``, its
    binary exponent ``max_e``): both scaled by 2**-max_e, each square split exactly (Veltkamp) and
    summed with the rounding errors kept apart, the root corrected once by its residual."""
    csum = 1.0
    frac1 = 0.0
    if max_e < -1023:  # pragma: no cover - subnormal magnitudes: this CPython divides by the larger instead
        for v in (x, y):
            v = v / mx
            v = v * v
            old = csum
            csum += v
            frac1 += (old - csum) + v
        return mx * math.sqrt(csum - 1.0 + frac1)
    scale = math.ldexp(1.0, -max_e)
    frac2 = 0.0
    frac3 = 0.0
    for v in (x, y):
        v = v * scale
        t = v * _T27
        hi = t - (t - v)
        lo = v - hi
        v = hi * hi
        old = csum
        csum += v
        frac1 += (old - csum) + v
        v = 2.0 * hi * lo
        old = csum
        csum += v
        frac2 += (old - csum) + v
        frac3 += lo * lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2 + frac3))
    t = h * _T27
    hi = t - (t - h)
    lo = h - hi
    v = -hi * hi
    old = csum
    csum += v
    frac1 += (old - csum) + v
    v = -2.0 * hi * lo
    old = csum
    csum += v
    frac2 += (old - csum) + v
    v = -lo * lo
    old = csum
    csum += v
    frac3 += (old - csum) + v
    v = csum - 1.0 + (frac1 + frac2 + frac3)
    return (h + v / (2.0 * h)) / scale


@njit(_sig("float64", "fff"), cache=True)
def _product_error(a, b, z):  # pragma: no cover - compiled
    """The exact a * b - z for z = fl(a * b) (Dekker's product of Veltkamp halves): what CPython
    3.12's ``dl_mul`` takes from ``fma(a, b, -z)``, without an fma instruction."""
    t = a * _T27
    ah = t - (t - a)
    al = a - ah
    t = b * _T27
    bh = t - (t - b)
    bl = b - bh
    return ((ah * bh - z) + ah * bl + al * bh) + al * bl


@njit(_sig("float64", "fffi"), cache=True)
def _norm_312(x, y, mx, max_e):  # pragma: no cover - compiled
    """CPython 3.12's ``vector_norm`` (same arguments as :func:`_norm_311`): lossless squares
    (each with its exact error), ``dl_fast_sum`` into the running sum, one correction of the root."""
    unscale = 1.0
    if max_e < -1023:  # pragma: no cover - subnormal magnitudes: this CPython rescales by DBL_MIN first
        x /= _DBL_MIN
        y /= _DBL_MIN
        max_e = math.frexp(mx / _DBL_MIN)[1]
        unscale = _DBL_MIN
    scale = math.ldexp(1.0, -max_e)
    csum = 1.0
    frac1 = 0.0
    frac2 = 0.0
    for v in (x, y):
        v = v * scale
        hi = v * v
        lo = _product_error(v, v, hi)
        s = csum + hi  # dl_fast_sum(csum, hi)
        frac2 += hi - (s - csum)
        csum = s
        frac1 += lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi = -h * h
    lo = _product_error(-h, h, hi)
    s = csum + hi
    frac2 += hi - (s - csum)
    csum = s
    frac1 += lo
    v = csum - 1.0 + (frac1 + frac2)
    h += v / (2.0 * h)
    r = h / scale
    return r if unscale == 1.0 else unscale * r


_LOSSLESS_SQUARES = sys.version_info >= (3, 12)  # CPython 3.12 changed math.hypot's algorithm


@njit(_sig("float64", "ff"), cache=True)
def py_hypot(x, y):  # pragma: no cover - compiled
    """``math.hypot(x, y)`` rounded as this interpreter's CPython rounds it."""
    x = abs(x)
    y = abs(y)
    mx = x if x > y else y
    if math.isinf(mx):
        return mx
    if math.isnan(x) or math.isnan(y):
        return math.nan
    if mx == 0.0:
        return mx
    max_e = math.frexp(mx)[1]
    if _LOSSLESS_SQUARES:
        return _norm_312(x, y, mx, max_e)
    return _norm_311(x, y, mx, max_e)


@njit(_sig("float64", "aiffb"), cache=True)
def pid_step(s, o, error, dt, freeze_integrator):  # pragma: no cover - compiled
    """One AC_PID step on an error (target - measurement) for the PID at ``s[o:o + PID_SIZE]``:
    error filter, derivative filter, clamped integrator (held while ``freeze_integrator``)."""
    kp, ki, kd = s[o + PID_KP], s[o + PID_KI], s[o + PID_KD]
    if dt <= 0.0:
        return kp * s[o + PID_ERROR] + s[o + PID_INTEG] + kd * s[o + PID_DERIV]
    if s[o + PID_PRIMED] == 0.0:
        s[o + PID_ERROR] = error
        s[o + PID_PRIMED] = 1.0
    previous = s[o + PID_ERROR]
    err = previous + lowpass_alpha(s[o + PID_FLTE], dt) * (error - previous)
    s[o + PID_ERROR] = err
    if kd != 0.0:
        d = s[o + PID_DERIV]
        s[o + PID_DERIV] = d + lowpass_alpha(s[o + PID_FLTD], dt) * ((err - previous) / dt - d)
    if ki != 0.0 and not freeze_integrator:
        i = s[o + PID_INTEG] + ki * err * dt
        lim = s[o + PID_IMAX]
        s[o + PID_INTEG] = -lim if i < -lim else lim if i > lim else i
    return kp * err + s[o + PID_INTEG] + kd * s[o + PID_DERIV]


@njit(_sig("float64", "aifffb"), cache=True)
def pid_update_all(s, o, target, measurement, dt, freeze_integrator):  # pragma: no cover - compiled
    """AC_PID::update_all for the PID at ``s[o:]``: the target is low-passed (FLTT), the
    measurement enters the error unfiltered; plus the feed-forward ``ff * target``."""
    ff = s[o + PID_FF]
    if dt <= 0.0:
        return pid_step(s, o, s[o + PID_TARGET] - measurement, dt, freeze_integrator) + ff * s[o + PID_TARGET]
    if s[o + PID_PRIMED] == 0.0:
        s[o + PID_TARGET] = target
        error = target - measurement
        s[o + PID_ERROR] = error
        s[o + PID_PRIMED] = 1.0
    else:
        t = s[o + PID_TARGET]
        target = t + lowpass_alpha(s[o + PID_FLTT], dt) * (target - t)
        s[o + PID_TARGET] = target
        error = target - measurement
    return pid_step(s, o, error, dt, freeze_integrator) + ff * target


@njit(_sig("UniTuple(float64, 3)", "afffffff"), cache=True)
def attitude_rates(a, p_target, q_target, r_target, p_rad_s, q_rad_s, r_rad_s, dt):  # pragma: no cover
    """AC_AttitudeControl_Sub::rate_controller_run: body-rate targets (rad/s) -> roll, pitch, yaw
    commands (-1..1). The rate *target* is filtered (FLTT), the gyro enters the error unfiltered."""
    p = pid_update_all(a, A_RATE, p_target, p_rad_s, dt, False)
    q = pid_update_all(a, A_RATE + PID_SIZE, q_target, q_rad_s, dt, False)
    r = pid_update_all(a, A_RATE + 2 * PID_SIZE, r_target, r_rad_s, dt, False)
    return (-1.0 if p < -1.0 else 1.0 if p > 1.0 else p, -1.0 if q < -1.0 else 1.0 if q > 1.0 else q,
            -1.0 if r < -1.0 else 1.0 if r > 1.0 else r)


@njit(_sig("UniTuple(float64, 3)", "affbfffffffff"), cache=True)
def attitude(a, roll_t, pitch_t, has_yaw_t, yaw_t, yaw_rate_t, roll, pitch, yaw, p, q, r, dt):  # pragma: no cover
    """Angle errors (rad, wrapped to +-pi) x ATC_ANG_*_P -> rate targets clipped to 90 deg/s ->
    :func:`attitude_rates`. Without a yaw target (``has_yaw_t`` False) yaw follows ``yaw_rate_t``."""
    lim = MAX_RATE_RAD_S
    t = a[A_ANG_P] * ((roll_t - roll + _PI) % _TWO_PI - _PI)
    roll_rate_t = -lim if t < -lim else lim if t > lim else t
    t = a[A_ANG_P + 1] * ((pitch_t - pitch + _PI) % _TWO_PI - _PI)
    pitch_rate_t = -lim if t < -lim else lim if t > lim else t
    if has_yaw_t:
        t = a[A_ANG_P + 2] * ((yaw_t - yaw + _PI) % _TWO_PI - _PI) + yaw_rate_t
    else:
        t = yaw_rate_t
    yaw_rate_target = -lim if t < -lim else lim if t > lim else t
    return attitude_rates(a, roll_rate_t, pitch_rate_t, yaw_rate_target, p, q, r, dt)


@njit(_sig("float64", "abfffffff"), cache=True)
def depth(z, has_target, target_depth_m, depth_m, down_speed_m_s, dt, climb_rate_cm_s, up, dn):  # pragma: no cover
    """AC_PosControl_Sub z: depth (m, down) error -> climb target (cm/s up, +``climb_rate_cm_s``
    feed-forward, clipped to -dn..up) -> acceleration target -> throttle (-1..1, +1 ascend).
    Without a target depth the climb rate ``climb_rate_cm_s`` is tracked."""
    if has_target:
        pos_err_cm = (depth_m - target_depth_m) * 100.0  # altitude error: target alt - alt
        climb_t = z[Z_POSZ_P] * pos_err_cm + climb_rate_cm_s
    else:
        climb_t = climb_rate_cm_s
    lo = -dn
    climb_t = lo if climb_t < lo else up if climb_t > up else climb_t
    z[Z_CLIMB_T] = climb_t
    accel_t = z[Z_VELZ_P] * (climb_t - (-down_speed_m_s * 100.0))
    imax = z[Z_ACCZ_IMAX] / 1000.0
    i = z[Z_INTEG] + z[Z_ACCZ_I] * accel_t / 1000.0 * dt
    lo = -imax
    i = lo if i < lo else imax if i > imax else i
    z[Z_INTEG] = i
    u = z[Z_ACCZ_P] * accel_t / 1000.0 + i
    return -1.0 if u < -1.0 else 1.0 if u > 1.0 else u


@njit(_sig("UniTuple(float64, 2)", "abfffffffffff"), cache=True)
def horizontal(x, has_target, tn, te, north, east, vn, ve, yaw, dt, ff_n, ff_e, vmax):  # pragma: no cover
    """AC_PosControl xy: position error (cm) x PSC_POSXY_P + the feed-forward velocity ``ff_n/e``
    (m/s), clipped to ``vmax`` (cm/s) -> velocity PIDs -> acceleration (cm/s^2) -> lean angle
    atan(a/g) / ANGLE_MAX -> (forward, lateral) commands -1..1 (ArduSub's translate_wpnav_rp).
    Without a target position only the velocity ``ff_n/e`` is tracked."""
    vn_t = ff_n * 100.0
    ve_t = ff_e * 100.0
    if has_target:
        kp = x[X_POSXY_P]
        vn_t += kp * (tn - north) * 100.0
        ve_t += kp * (te - east) * 100.0
    speed = py_hypot(vn_t, ve_t)
    if speed > vmax and vmax > 0.0:
        vn_t *= vmax / speed
        ve_t *= vmax / speed
    # Anti-windup as AC_PID_2D's limit flag: while the thrusters were saturated last period the
    # integrator holds, so a vehicle asked for more than its top speed does not carry a wound-up
    # push through the next corner.
    sat = x[X_SAT] != 0.0
    an = pid_step(x, X_VEL_N, vn_t - vn * 100.0, dt, sat)
    ae = pid_step(x, X_VEL_E, ve_t - ve * 100.0, dt, sat)
    # Velocity feed-forward (AC_PID_2D's FF, PSC_VELXY_FF): the thrust that holds the target speed
    # against drag turns with the target velocity, instead of living in the NE integrator, which
    # would keep pushing the old way through every corner.
    ff = x[X_VELXY_FF]
    an += ff * vn_t
    ae += ff * ve_t
    cy, sy = math.cos(yaw), math.sin(yaw)
    a_fwd = an * cy + ae * sy
    a_lat = -an * sy + ae * cy
    # Lean-angle conversion as ArduSub's translate_wpnav_rp: command = atan(a/g) / ANGLE_MAX.
    angle_max_deg = x[X_ANGLE_MAX] / 100.0
    fwd = math.degrees(math.atan(a_fwd / GRAVITY_CM_S2)) / angle_max_deg
    lat = math.degrees(math.atan(a_lat / GRAVITY_CM_S2)) / angle_max_deg
    x[X_SAT] = 1.0 if abs(fwd) >= 1.0 or abs(lat) >= 1.0 else 0.0
    return (-1.0 if fwd < -1.0 else 1.0 if fwd > 1.0 else fwd, -1.0 if lat < -1.0 else 1.0 if lat > 1.0 else lat)


@njit(_sig("void", "afffai"), cache=True)
def waypoint(n, north_m, east_m, depth_m, out, o):  # pragma: no cover - compiled
    """The segment follower's step (:meth:`sitl.autopilot.navigation.WaypointNav.update`): the
    track point, feed-forward velocity and distances into ``out[o:o + T_SIZE]``."""
    on, oe = n[N_ORIGIN_N], n[N_ORIGIN_E]
    dn_, de_, dd_ = n[N_DEST_N], n[N_DEST_E], n[N_DEST_D]
    sn, se = dn_ - on, de_ - oe
    length = py_hypot(sn, se)
    to_n, to_e = dn_ - north_m, de_ - east_m
    hdist = py_hypot(to_n, to_e)
    dist = math.sqrt(hdist * hdist + (dd_ - depth_m) ** n[N_TWO])
    bearing = math.atan2(to_e, to_n)
    out[o + T_DEPTH] = dd_
    out[o + T_DIST] = dist
    out[o + T_HDIST] = hdist
    out[o + T_BEARING] = bearing
    if length < 1e-6:
        out[o + T_NORTH] = dn_
        out[o + T_EAST] = de_
        out[o + T_VN_FF] = 0.0
        out[o + T_VE_FF] = 0.0
        out[o + T_PASSED] = 0.0
        return
    un, ue = sn / length, se / length
    along = (north_m - on) * un + (east_m - oe) * ue
    # min(max(along, 0.0), length) as Python's min/max pick (the first of equals)
    if 0.0 > along:
        along = 0.0
    if length < along:
        along = length
    remaining = length - along
    # Speed profile: cruise, then the slower of the braking curve (down to the end speed) and
    # the position-P approach.
    end = n[N_END_SPEED]
    ve2 = end * end
    v = n[N_SPEED]
    b = math.sqrt(ve2 + 2.0 * n[N_ACCEL] * remaining)
    if b < v:
        v = b
    b = end + n[N_POS_P] * remaining
    if b < v:
        v = b
    out[o + T_NORTH] = on + un * along
    out[o + T_EAST] = oe + ue * along
    out[o + T_VN_FF] = un * v
    out[o + T_VE_FF] = ue * v
    out[o + T_PASSED] = 1.0 if end > 0.0 and remaining <= 0.0 else 0.0


@njit(_sig("void", "aiffffffffffffffffffffff"), cache=True)
def nav_step(b, flags, north, east, depth_m, yaw, vn, ve, vd, roll, pitch, p, q, r, dt, xy_tn, xy_te, depth_t,
             yaw_t, fixed_yaw, vmax, up, dn, yaw_to_target_min_m):  # pragma: no cover - compiled
    """AUTO/GUIDED's waypoint step (:meth:`sitl.autopilot.modes.nav.NavMode._nav_update`) on a
    navigating mode's block ``b`` (layout B_*): with F_NAV_ACTIVE the navigator's track point
    (and, without F_FIXED_YAW, its bearing beyond ``yaw_to_target_min_m``) is flown, else the
    position ``xy_tn/te`` and depth ``depth_t`` are held; then depth (climb limits ``up``/``dn``
    cm/s) and attitude (level, heading ``yaw_t`` unless F_YAW_TARGET is clear). Results into
    ``b[B_OUT:]`` (O_*)."""
    nav = b[B_NAV:B_NAV + N_SIZE]
    x = b[B_XY:B_XY + X_SIZE]
    z = b[B_ZC:B_ZC + Z_SIZE]
    a = b[B_ATT:B_ATT + A_SIZE]
    out = b[B_OUT:B_OUT + O_SIZE]
    has_yaw_t = (flags & F_YAW_TARGET) != 0
    out[O_YAW_SET] = 0.0
    if flags & F_NAV_ACTIVE:
        waypoint(nav, north, east, depth_m, out, O_NAV)
        if flags & F_FIXED_YAW:
            yaw_t = fixed_yaw
            has_yaw_t = True
        elif out[O_NAV + T_HDIST] > yaw_to_target_min_m:
            yaw_t = out[O_NAV + T_BEARING]
            has_yaw_t = True
            out[O_YAW_SET] = 1.0
        fwd, lat = horizontal(x, True, out[O_NAV + T_NORTH], out[O_NAV + T_EAST], north, east, vn, ve, yaw, dt,
                              out[O_NAV + T_VN_FF], out[O_NAV + T_VE_FF], vmax)
        has_depth_t = True
        depth_t = out[O_NAV + T_DEPTH]
    else:
        fwd, lat = horizontal(x, (flags & F_XY_TARGET) != 0, xy_tn, xy_te, north, east, vn, ve, yaw, dt, 0.0, 0.0,
                              vmax)
        has_depth_t = (flags & F_DEPTH_TARGET) != 0
    thr = depth(z, has_depth_t, depth_t, depth_m, vd, dt, 0.0, up, dn)
    rr, pr, yr = attitude(a, 0.0, 0.0, has_yaw_t, yaw_t, 0.0, roll, pitch, yaw, p, q, r, dt)
    out[O_ROLL] = rr
    out[O_PITCH] = pr
    out[O_YAW] = yr
    out[O_THROTTLE] = thr
    out[O_FORWARD] = fwd
    out[O_LATERAL] = lat
