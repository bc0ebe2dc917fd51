"""System identification of one control axis from the emulator, for the control bench's design at
equal robustness (:mod:`companion.control.analysis`).

Experiment: the emulator in MANUAL (as the bench flies it), every axis held by a soft PID; on the
axis under test a chirp (``CHIRP_LO``..``CHIRP_HI`` rad/s, logarithmic sweep, amplitude
``amplitude`` effort) is added to the soft PID's effort, at an operating point (forward effort
0: at rest; > 0: in cruise, where the horizontal thrusters' slope, and so the yaw input gain, is
higher). Recorded at the control rate: the effort the axis was sent (before the deadband inverse,
which belongs to the actuator as the loop sees it) and the measurement.

Model fitted (:class:`~companion.control.analysis.LoopModel`): P(s) = k e^(-s delay) /
((s^2 + a s + c)(tau s + 1)); c = 0 (yaw, depth) is fitted on the measurement's rate, so a slow
drift does not bias it. Grid over (a, c, tau, delay), k by least squares on each; the best fit by
residual. The chirp-measured frequency response (for the Bode plot) is the ratio of the
measurement's and the effort's Fourier transforms over the swept band.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.control import AXES, PID
from companion.control.analysis import LoopModel

CHIRP_LO = 0.3   # rad/s
CHIRP_HI = 20.0  # rad/s
CHIRP_S = 60.0   # s
SETTLE_S = 10.0
HOLD_BANDWIDTH = 0.6  # rad/s: the soft PID on the axis under test (below the chirp's band)
UPSAMPLE = 10
FULL_AMPLITUDE_AT = 4.0  # rad/s


class Chirped:
    """A controller with a chirp added to its output from ``t0`` (vehicle s) for ``CHIRP_S``."""

    def __init__(self, base, t0: float, amplitude: float, clock) -> None:
        self.base, self.t0, self.amplitude, self.clock = base, t0, amplitude, clock

    def chirp(self, t: float) -> float:
        tau = t - self.t0
        if not 0.0 <= tau < CHIRP_S:
            return 0.0
        k = math.log(CHIRP_HI / CHIRP_LO) / CHIRP_S
        w = CHIRP_LO * math.exp(k * tau)
        # amplitude rising with frequency up to FULL_AMPLITUDE_AT: the same rate swing at the low
        # end as at the high (the quadratic damping then stays near the small-signal slope)
        return self.amplitude * min(1.0, w / FULL_AMPLITUDE_AT) * math.sin(CHIRP_LO * (w / CHIRP_LO - 1.0) / k)

    def update(self, reference: float, measurement: float, dt: float) -> float:
        return max(-1.0, min(1.0, self.base.update(reference, measurement, dt) + self.chirp(self.clock())))

    def reset(self, measurement: float, output: float = 0.0) -> None:
        self.base.reset(measurement, output)

    @property
    def disturbance(self) -> float:
        return 0.0


@dataclass(frozen=True)
class Identified:
    """The fitted model, its fit (1 - residual / signal energy), and the chirp record (t s,
    effort u, measurement y) for the measured frequency response."""

    model: LoopModel
    fit: float
    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    h: float


def record(axis: str, *, vehicle: str = "bluerov2-heavy", seed: int = 0, forward: float = 0.0,
           amplitude: float = 0.15, depth_m: float = 3.0) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Run the chirp experiment; (t, u, y, h) over the chirp (y unwrapped for angles)."""
    from lab.bench.control import EmulatorLoop, emulator_plants

    plants = emulator_plants(vehicle)
    ctl = {a: PID.for_axis(a, plants[a]) for a in AXES if plants.get(a) is not None}
    loop = EmulatorLoop(ctl, seed=seed, vehicle=vehicle)
    base = PID.for_axis(axis, plants[axis], **_soft(plants[axis].b0))
    t0 = SETTLE_S
    loop.controllers[axis] = Chirped(base, t0, amplitude, lambda: loop.time_s)
    loop.reset_controllers()
    refs = {"depth": depth_m, "yaw": loop.measurements()["yaw"], "roll": 0.0, "pitch": 0.0}
    loop.forward = forward
    loop.run_until(t0 + CHIRP_S, refs)
    tr = loop.trace
    t = np.array(tr.t)
    sel = t >= t0
    y = np.array(tr.measurement[axis])
    if axis != "depth":
        y = np.unwrap(y)
    return t[sel], np.array(tr.output[axis])[sel], y[sel], loop.dt


def _soft(b0: float) -> dict:
    """The soft PID's gains (three poles at -HOLD_BANDWIDTH on y'' = b0 u)."""
    wc = HOLD_BANDWIDTH
    return dict(kp=3.0 * wc * wc / b0, ki=wc ** 3 / b0, kd=3.0 * wc / b0)


def simulate(model: LoopModel, u: np.ndarray, h: float, *, rate: bool) -> np.ndarray:
    """The model's response to the effort samples ``u`` (held for ``h`` s each), sampled with
    them: the measurement's rate (``rate``, c = 0) or the measurement. Simulated at h / UPSAMPLE
    with exact discretisation (scipy), the delay rounded to that grid."""
    from scipy import signal

    hf = h / UPSAMPLE
    uf = np.repeat(u, UPSAMPLE)
    d = int(round(model.delay / hf))
    uf = np.concatenate([np.zeros(d), uf[:len(uf) - d]]) if d else uf
    if rate:
        num, den = [model.k], np.polymul([1.0, model.a], [model.tau, 1.0])
    else:
        num, den = [model.k], np.polymul([1.0, model.a, model.c], [model.tau, 1.0])
    b, a, _ = signal.cont2discrete((num, den), hf, method="zoh")
    yf = signal.lfilter(np.ravel(b), np.ravel(a), uf)
    # sample at the end of each held period, as a measurement taken at the next step sees it
    return yf[UPSAMPLE - 1::UPSAMPLE]


def fit(t: np.ndarray, u: np.ndarray, y: np.ndarray, h: float, *, spring: bool) -> tuple[LoopModel, float]:
    """Least-squares fit of the model on a chirp record (see the module docstring): a coarse grid
    over (a, c, tau, delay), refined by Nelder-Mead; k by linear least squares on each. Both the
    measured and the simulated signal pass the same zero-phase low-pass (the rate of a noisy
    depth is mostly noise above it), which leaves the least-squares problem unbiased."""
    from scipy import optimize, signal

    lp = signal.butter(2, 2.0 * CHIRP_HI / (2.0 * math.pi) * h * 2.0, output="sos")
    if spring:
        target, u_in = y - np.mean(y), u - np.mean(u)
    else:
        target, u_in = np.diff(y) / h, u[:-1] - np.mean(u[:-1])
    target = signal.sosfiltfilt(lp, target - np.mean(target))
    energy = float(target @ target)

    def solve(a: float, c: float, tau: float, delay: float) -> tuple[float, float]:
        m = LoopModel(k=1.0, a=max(a, 0.0), c=max(c, 0.0), tau=min(max(tau, 0.005), 0.5),
                      delay=min(max(delay, 0.0), 0.2))
        sim = signal.sosfiltfilt(lp, simulate(m, u_in, h, rate=not spring))
        sim = sim - np.mean(sim)
        den = float(sim @ sim)
        if den <= 0.0:
            return math.inf, 0.0
        k = float(sim @ target) / den
        return float(((target - k * sim) ** 2).sum()), k

    best = (math.inf, (0.0, 0.0, 0.076, 0.0))
    for tau in (0.04, 0.08, 0.12):
        for delay in (0.0, 0.03, 0.06):
            for a in (0.0, 0.5, 2.0, 6.0):
                for c in ((0.0,) if not spring else (5.0, 20.0, 50.0)):
                    res, _ = solve(a, c, tau, delay)
                    if res < best[0]:
                        best = (res, (a, c, tau, delay))
    x0 = np.array(best[1])
    if not spring:
        opt = optimize.minimize(lambda x: solve(x[0], 0.0, x[1], x[2])[0], x0[[0, 2, 3]], method="Nelder-Mead",
                                options={"xatol": 1e-3, "fatol": 1e-9 * energy, "maxiter": 300})
        a, tau, delay = opt.x
        c = 0.0
    else:
        opt = optimize.minimize(lambda x: solve(*x)[0], x0, method="Nelder-Mead",
                                options={"xatol": 1e-3, "fatol": 1e-9 * energy, "maxiter": 400})
        a, c, tau, delay = opt.x
    res, k = solve(a, c, tau, delay)
    model = LoopModel(k=k, a=max(float(a), 0.0), c=max(float(c), 0.0), tau=min(max(float(tau), 0.005), 0.5),
                      delay=min(max(float(delay), 0.0), 0.2))
    return model, 1.0 - res / energy


def identify(axis: str, **kw) -> Identified:
    """Chirp experiment and fit for ``axis`` (keywords: :func:`record`)."""
    t, u, y, h = record(axis, **kw)
    model, quality = fit(t, u, y, h, spring=axis in ("roll", "pitch"))
    return Identified(model=model, fit=quality, t=t, u=u, y=y, h=h)


def measured_response(ident: Identified, n: int = 40) -> tuple[np.ndarray, np.ndarray]:
    """(w rad/s, y/u complex) from the chirp record: Fourier transforms' ratio, averaged over ``n``
    log-spaced bands within the swept range."""
    u = ident.u - np.mean(ident.u)
    y = ident.y - np.linspace(ident.y[0], ident.y[-1], len(ident.y))  # the drift's ramp removed
    U = np.fft.rfft(u)
    Y = np.fft.rfft(y)
    w = 2.0 * math.pi * np.fft.rfftfreq(len(u), ident.h)
    edges = np.logspace(math.log10(CHIRP_LO * 1.5), math.log10(CHIRP_HI * 0.8), n + 1)
    ws, hs = [], []
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (w >= lo) & (w < hi)
        if sel.sum() < 2:
            continue
        cross = np.sum(Y[sel] * np.conj(U[sel]))
        auto = np.sum(np.abs(U[sel]) ** 2)
        ws.append(math.sqrt(lo * hi))
        hs.append(cross / auto)
    return np.array(ws), np.array(hs)
