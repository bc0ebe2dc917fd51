"""Linear loop analysis of the controllers on a per-axis plant model: frequency responses, gain
and phase margins and the peak sensitivity Ms. Pure numpy, no clock or I/O.

Plant model (:class:`LoopModel`, what the bench identifies from the emulator per axis):

    P(s) = k e^(-s delay) / ((s^2 + a s + c) (tau s + 1))     (measurement per unit effort)

k: the input gain (b, units/s^2 per effort), a: the linear damping (1/s), c: the restoring
spring (1/s^2: roll and pitch; 0 for yaw and depth), tau: the thruster
lag (s), delay: the pure delay of the loop (s: telemetry, the autopilot's period, the command's
trip). A controller stepping every h seconds sees it through a zero-order hold, taken as
(1 - e^(-s h)) / (s h) (exact below the Nyquist frequency for a low-pass plant).

Controllers (:func:`controller_response`): each one's exact discrete transfer function from the
measurement to its output (reference 0, no saturation; the nonlinear ADRC inside its fal linear
zones, where it is the linear ADRC with an Euler observer). The loop L = -C P is then the loop
gain with the sign convention u = C y; margins are computed on it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.control.controller import Controller
from companion.control.ladrc import LinearADRC, eso_gains
from companion.control.nladrc import NonlinearADRC
from companion.control.pid import PID, lowpass_alpha


@dataclass(frozen=True, kw_only=True)
class LoopModel:
    """k (units/s^2 per effort), a (1/s), c (1/s^2), tau (s), delay (s): see the module docstring."""

    k: float
    a: float = 0.0
    c: float = 0.0
    tau: float = 0.076
    delay: float = 0.0

    def response(self, w: np.ndarray, h: float) -> np.ndarray:
        """P(jw) times the zero-order hold of period ``h`` (s), at ``w`` (rad/s)."""
        s = 1j * w
        zoh = (1.0 - np.exp(-s * h)) / (s * h)
        p: np.ndarray = self.k * np.exp(-s * self.delay) * zoh / ((s * s + self.a * s + self.c) * (self.tau * s + 1.0))
        return p

    def scaled(self, factor: float) -> "LoopModel":
        return LoopModel(k=self.k * factor, a=self.a, c=self.c, tau=self.tau, delay=self.delay)


def _state_space_response(phi: np.ndarray, inject: np.ndarray, out: np.ndarray, z: np.ndarray) -> np.ndarray:
    """u/y for x_k = phi x_(k-1) + inject y_k, u_k = out . x_k, at the points z = e^(jwh)."""
    n = phi.shape[0]
    mats = z[:, None, None] * np.eye(n)[None, :, :] - phi[None, :, :]
    rhs = np.broadcast_to(inject.astype(complex), (len(z), n))[:, :, None]
    u: np.ndarray = (np.linalg.solve(mats, rhs)[:, :, 0] @ out) * z
    return u


def ladrc_matrices(c: LinearADRC, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(phi, inject, out) of the linear ADRC's current observer and law at step ``h``."""
    g = c.gains
    ad = np.array([[1.0, h, 0.5 * h * h], [0.0, 1.0, h], [0.0, 0.0, 1.0]])
    bd = c.b0 * np.array([0.5 * h * h, h, 0.0])
    l = np.array(eso_gains(g.wo, h))
    cm = np.array([1.0, 0.0, 0.0])
    k = np.array([-g.kp, -g.kd, -1.0]) / c.b0
    corr = np.eye(3) - np.outer(l, cm)
    return corr @ (ad + np.outer(bd, k)), l, k


def nladrc_matrices(c: NonlinearADRC, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The nonlinear ADRC inside its fal linear zones: Euler observer with the equivalent linear
    gains (beta1, beta2 / delta^(1/2), beta3 / delta^(3/4)) and the law (k1 / delta1^(1 - a1),
    k2 / delta2^(1 - a2))."""
    g = c.gains
    b1, b2, b3 = g.betas
    beta = np.array([b1, b2 / g.delta_eso ** 0.5, b3 / g.delta_eso ** 0.75])
    kp = g.k1 / g.delta1 ** (1.0 - g.alpha1)
    kd = g.k2 / g.delta2 ** (1.0 - g.alpha2)
    k = np.array([-kp, -kd, -1.0]) / c.b0
    a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    cm = np.array([1.0, 0.0, 0.0])
    b = np.array([0.0, c.b0, 0.0])
    phi = np.eye(3) + h * a - h * np.outer(beta, cm) + h * np.outer(b, k)
    return phi, h * beta, k


def pid_response(c: PID, z: np.ndarray, h: float) -> np.ndarray:
    """u/y of AC_PID (error = -y; unfiltered target and error, filtered derivative)."""
    g = c.gains
    alpha = lowpass_alpha(g.filt_d_hz, h)
    alpha_e = lowpass_alpha(g.filt_e_hz, h)
    zi = 1.0 / z
    e = alpha_e / (1.0 - (1.0 - alpha_e) * zi)  # the error filter
    d = g.kd * alpha * (1.0 - zi) / h / (1.0 - (1.0 - alpha) * zi)
    i = g.ki * h / (1.0 - zi)
    u: np.ndarray = -c.gain_scale * e * (g.kp + i + d)
    return u


def controller_response(c: Controller, w: np.ndarray, h: float) -> np.ndarray:
    """u/y of controller ``c`` (PID, LinearADRC, NonlinearADRC) at ``w`` (rad/s), step ``h`` (s)."""
    z = np.exp(1j * w * h)
    if isinstance(c, PID):
        return pid_response(c, z, h)
    if isinstance(c, LinearADRC):
        return _state_space_response(*ladrc_matrices(c, h), z)
    if isinstance(c, NonlinearADRC):
        return _state_space_response(*nladrc_matrices(c, h), z)
    raise TypeError(f"no linear model for {type(c).__name__}")


@dataclass(frozen=True)
class Margins:
    """gain_margin_db (inf: none within the band), phase_margin_deg, ms (peak |1 / (1 + L)|),
    the crossover and phase-crossover frequencies (rad/s) and the frequency of the peak."""

    gain_margin_db: float
    phase_margin_deg: float
    ms: float
    crossover_rad_s: float
    phase_crossover_rad_s: float
    ms_rad_s: float


def frequency_grid(h: float, lo: float = 0.01, n: int = 2000) -> np.ndarray:
    """Log-spaced rad/s up to just below the Nyquist frequency pi / h."""
    return np.logspace(math.log10(lo), math.log10(0.999 * math.pi / h), n)


def loop_response(c: Controller, model: LoopModel, w: np.ndarray, h: float) -> np.ndarray:
    """L(jw) = -C P (negative feedback convention)."""
    loop: np.ndarray = -controller_response(c, w, h) * model.response(w, h)
    return loop


def margins(c: Controller, model: LoopModel, h: float, w: np.ndarray | None = None) -> Margins:
    """Gain margin, phase margin and Ms of controller ``c`` on ``model`` stepped every ``h`` s."""
    w = frequency_grid(h) if w is None else w
    loop = loop_response(c, model, w, h)
    return margins_of(loop, w)


def margins_of(loop: np.ndarray, w: np.ndarray) -> Margins:
    """Margins of a loop frequency response ``loop`` sampled at ``w``."""
    mag = np.abs(loop)
    phase = np.unwrap(np.angle(loop))
    sens = np.abs(1.0 / (1.0 + loop))
    i_ms = int(np.argmax(sens))
    # crossover: the last |L| = 1 going down
    pm, wc = math.inf, math.nan
    down = np.nonzero((mag[:-1] >= 1.0) & (mag[1:] < 1.0))[0]
    if down.size:
        j = int(down[-1])
        f = (0.0 - math.log(mag[j])) / (math.log(mag[j + 1]) - math.log(mag[j]))
        ph = phase[j] + f * (phase[j + 1] - phase[j])
        wc = w[j] * (w[j + 1] / w[j]) ** f
        pm = math.degrees(((ph + math.pi) + math.pi) % (2.0 * math.pi) - math.pi)
    # phase crossovers (phase through -180 deg, mod 360) from half the crossover up: the gain
    # margin is the smallest factor there (negative dB: the loop is unstable); the crossings far
    # below the crossover of a loop with integral action are gain-reduction margins, left out.
    gm, wp = math.inf, math.nan
    wrapped = (phase + 2.0 * math.pi) % (2.0 * math.pi) - math.pi  # 0 at -180 deg
    low = 0.5 * wc if math.isfinite(wc) else 0.0
    for j in map(int, np.nonzero(np.abs(np.diff(wrapped)) < math.pi)[0]):
        if w[j] >= low and (wrapped[j] == 0.0 or wrapped[j] * wrapped[j + 1] < 0.0):
            f = wrapped[j] / (wrapped[j] - wrapped[j + 1]) if wrapped[j] != wrapped[j + 1] else 0.0
            g = -20.0 * (math.log10(mag[j]) + f * (math.log10(mag[j + 1]) - math.log10(mag[j])))
            if g < gm:
                gm, wp = g, w[j] * (w[j + 1] / w[j]) ** f
    return Margins(gain_margin_db=float(gm), phase_margin_deg=float(pm), ms=float(sens[i_ms]),
                   crossover_rad_s=float(wc), phase_crossover_rad_s=float(wp), ms_rad_s=float(w[i_ms]))


def noise_gain(c: Controller, h: float, w: np.ndarray | None = None) -> float:
    """High-frequency gain of the controller from measurement to effort: max |C| over the upper
    half of the band (effort per unit measurement), what sensor noise costs in effort."""
    w = frequency_grid(h) if w is None else w
    band = w >= 0.25 * math.pi / h
    return float(np.max(np.abs(controller_response(c, w[band], h))))


# -- design at equal robustness --------------------------------------------------------------------
#: the ratio wo / wc of the linear ADRC that sets the common noise-to-effort gain
REFERENCE_RATIO = 5.0


def make_designed(kind: str, axis: str, b0: float, bandwidth: float, shape: float) -> Controller:
    """One member of ``kind``'s design family on input gain ``b0``: ``bandwidth`` (rad/s) is the
    PID's pole-placement bandwidth (three poles at -bandwidth on y'' = b0 u) or the ADRCs' wc;
    ``shape`` is the PID's error and derivative filter cut-off (Hz) or the ADRCs' wo / wc."""
    from companion.control import make_controller

    if kind == "pid":
        wc = bandwidth
        return make_controller("pid", axis, None, kp=3.0 * wc * wc / b0, ki=wc ** 3 / b0, kd=3.0 * wc / b0,
                               filt_e_hz=shape, filt_d_hz=shape, b0=b0, imax=1.0)
    return make_controller(kind, axis, None, b0=b0, wc=bandwidth, wo=shape * bandwidth)


def bandwidth_for_ms(kind: str, axis: str, model: LoopModel, h: float, ms: float, shape: float,
                     w: np.ndarray | None = None) -> float:
    """The largest bandwidth (rad/s, bisection) at which ``kind`` with ``shape`` on ``model`` keeps
    a stable loop with peak sensitivity <= ``ms``."""
    w = frequency_grid(h, n=600) if w is None else w

    def ok(bw: float) -> bool:
        m = margins(make_designed(kind, axis, model.k, bw, shape), model, h, w)
        return m.ms <= ms and m.phase_margin_deg > 0.0 and m.gain_margin_db > 0.0

    # the first bandwidth on a coarse log scan that breaks the bound, then bisection below it
    grid = np.logspace(-1.0, math.log10(0.5 * math.pi / h), 24)
    good = [bool(ok(float(b))) for b in grid]
    if not any(good):
        return math.nan
    i = good.index(True)
    while i + 1 < len(grid) and good[i + 1]:
        i += 1
    if i + 1 == len(grid):
        return float(grid[-1])
    lo, hi = float(grid[i]), float(grid[i + 1])
    for _ in range(16):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


@dataclass(frozen=True)
class Design:
    """kind, bandwidth (rad/s), shape (see :func:`make_designed`), margins and noise gain."""

    kind: str
    bandwidth: float
    shape: float
    margins: Margins
    noise_gain: float


def design_equal(kind: str, axis: str, model: LoopModel, h: float, ms: float, noise_target: float | None) -> Design:
    """``kind`` tuned to peak sensitivity ``ms`` on ``model`` and (``noise_target`` not None) to the
    noise-to-effort gain ``noise_target``: for each shape the bandwidth for ``ms``, the shape by
    bisection (in log) on the noise gain. None: the linear ADRC's :data:`REFERENCE_RATIO`."""
    w = frequency_grid(h, n=600)

    def at(shape: float) -> Design:
        bw = bandwidth_for_ms(kind, axis, model, h, ms, shape, w)
        c = make_designed(kind, axis, model.k, bw, shape)
        return Design(kind, bw, shape, margins(c, model, h), noise_gain(c, h, w))

    if noise_target is None:
        return at(REFERENCE_RATIO)
    # PID: more filter (lower cut-off) = less noise; ADRC: larger wo / wc = more noise.
    lo, hi = (0.2, 0.45 / h) if kind == "pid" else (1.5, 40.0)
    d_lo, d_hi = at(lo), at(hi)
    if not (min(d_lo.noise_gain, d_hi.noise_gain) <= noise_target <= max(d_lo.noise_gain, d_hi.noise_gain)):
        return min((d_lo, d_hi), key=lambda d: abs(math.log(d.noise_gain / noise_target)))
    best = d_lo
    for _ in range(22):
        mid = math.sqrt(lo * hi)
        d = at(mid)
        best = min((best, d), key=lambda x: abs(math.log(x.noise_gain / noise_target)))
        if (d.noise_gain < noise_target) == (d_lo.noise_gain < noise_target):
            lo, d_lo = mid, d
        else:
            hi = mid
    return best
