"""A mechanical scanning sonar's echo, pure numpy: one ping's intensity per range bin.

The beam (Ping360: 2 deg wide, 25 deg tall, 750 kHz) is cast as ``sub_rays`` horizontal rays
across its width, weighted by a Gaussian beam pattern. Each ray stops at the first thing it meets
(an acoustic shadow lies behind): a map obstacle cell (``occupied``, the emulator's true map), an
unknown obstacle (:class:`sitl.world_unknown.UnknownWorld`) or, where the beam's lower edge (half
the vertical width below the horizontal) reaches the seabed, the bottom. A hard target returns a
pulse of the transmit length at its range; the seabed a weaker diffuse return from there on.
Intensities fall off with range, the gain setting scales them, and additive speckle noise (an
injected ``numpy.random.Generator``) is there at every bin; samples are u8 (0..255) as the
device sends them.

Frames: the mission's local NED (metres; bearings from north, clockwise); the head angle is in
gradians (400 a turn), 0 = the vehicle's bow, growing clockwise seen from above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

SPEED_OF_SOUND_M_S = 1500.0
SAMPLE_TICK_S = 25e-9  # the sample period's unit (Ping protocol: "eicosapenta-nanoseconds")
GRAD = 2.0 * math.pi / 400.0
GAIN_FACTOR = (0.6, 0.8, 1.0)  # gain_setting 0 low, 1 normal, 2 high


@dataclass(frozen=True, kw_only=True)
class SonarParams:
    """The sensor (Ping360 datasheet figures; metres, degrees, u8 intensity)."""

    beam_width_deg: float = 2.0
    vertical_beam_deg: float = 25.0
    sub_rays: int = 5
    target_intensity: float = 230.0   # a hard target at 1 m, high gain (before falling off with range)
    seabed_intensity: float = 70.0
    falloff_m: float = 60.0           # intensity halves over this range (spreading and absorption)
    noise_intensity: float = 8.0      # speckle: standard deviation of the additive noise
    mount_offset_grad: float = 0.0    # the head's 0 relative to the bow


@dataclass(frozen=True, kw_only=True)
class PingGeometry:
    """One ping's settings as the device gets them (Ping protocol units)."""

    angle_grad: int
    number_of_samples: int = 1200
    sample_period_ticks: int = 1111   # ~25 m at 1200 samples
    transmit_duration_us: int = 32
    gain_setting: int = 0

    @property
    def bin_m(self) -> float:
        """Range covered by one sample (m): half the sound's way in a sample period."""
        return self.sample_period_ticks * SAMPLE_TICK_S * SPEED_OF_SOUND_M_S / 2.0

    @property
    def range_m(self) -> float:
        return self.bin_m * self.number_of_samples


def sample_period_for(range_m: float, number_of_samples: int) -> int:
    """The sample period (25 ns ticks) that spreads ``number_of_samples`` over ``range_m``."""
    return max(80, min(40000, int(round(2.0 * range_m / (SPEED_OF_SOUND_M_S * SAMPLE_TICK_S * number_of_samples)))))


def ray_grid_ranges(occupied: np.ndarray, cell_size_m: float, north_m: float, east_m: float,
                    bearings_rad: np.ndarray, max_range_m: float) -> np.ndarray:
    """First range (m) at which each ray meets an occupied cell (row 0 = north edge), inf where
    none within ``max_range_m``; sampled every quarter cell (a ray cannot jump a cell). Off the
    map counts as open water."""
    rows, cols = occupied.shape
    step = cell_size_m / 4.0
    t = np.arange(step, max_range_m + step, step)
    b = np.asarray(bearings_rad, dtype=float)[:, None]
    n = north_m + t[None, :] * np.cos(b)
    e = east_m + t[None, :] * np.sin(b)
    r = rows - 1 - np.floor(n / cell_size_m).astype(np.int64)
    c = np.floor(e / cell_size_m).astype(np.int64)
    inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
    hit = np.zeros(inside.shape, dtype=bool)
    hit[inside] = occupied[r[inside], c[inside]]
    first = np.argmax(hit, axis=1)
    any_hit = hit[np.arange(hit.shape[0]), first]
    return np.where(any_hit, t[first] - step / 2.0, np.inf)


def seabed_ranges(seabed_depth_at, north_m: float, east_m: float, depth_m: float, bearings_rad: np.ndarray,
                  max_range_m: float, vertical_half_rad: float, step_m: float = 0.25) -> np.ndarray:
    """First range (m) at which the beam's lower edge (``vertical_half_rad`` below horizontal)
    reaches the seabed (``seabed_depth_at(north, east)`` m), inf where not within range."""
    t = np.arange(step_m, max_range_m + step_m, step_m)
    b = np.asarray(bearings_rad, dtype=float)[:, None]
    n = north_m + t[None, :] * np.cos(b)
    e = east_m + t[None, :] * np.sin(b)
    reach = depth_m + t[None, :] * math.tan(vertical_half_rad)
    below = reach >= np.asarray(seabed_depth_at(n, e))
    first = np.argmax(below, axis=1)
    any_hit = below[np.arange(below.shape[0]), first]
    return np.where(any_hit, t[first], np.inf)


def ping_intensities(geometry: PingGeometry, params: SonarParams, *, north_m: float, east_m: float, depth_m: float,
                     yaw_rad: float, occupied: np.ndarray | None, cell_size_m: float, unknown=None,
                     seabed_depth_at=None, rng: np.random.Generator) -> np.ndarray:
    """One ping: u8 intensities for ``geometry.number_of_samples`` bins, nearest first.

    ``occupied``/``cell_size_m``: the true map (None: no map obstacles); ``unknown``: an
    :class:`~sitl.world_unknown.UnknownWorld` (or None); ``seabed_depth_at(north, east)``: the
    seabed depth function (None: no seabed in range)."""
    n_bins = int(geometry.number_of_samples)
    bin_m = geometry.bin_m
    max_range = bin_m * n_bins
    k = max(1, int(params.sub_rays))
    half_w = math.radians(params.beam_width_deg) / 2.0
    offsets = np.linspace(-half_w, half_w, k) if k > 1 else np.zeros(1)
    # Gaussian beam pattern, -3 dB at the stated width's edges.
    weights = np.exp(-np.log(2.0) * (offsets / half_w) ** 2) if k > 1 else np.ones(1)
    weights = weights / weights.sum()
    head = (geometry.angle_grad + params.mount_offset_grad) * GRAD
    bearings = yaw_rad + head + offsets
    v_half = math.radians(params.vertical_beam_deg) / 2.0
    hard = np.full(k, np.inf)
    if occupied is not None:
        hard = np.minimum(hard, ray_grid_ranges(occupied, cell_size_m, north_m, east_m, bearings, max_range))
    if unknown is not None and unknown.has_obstacles:
        hard = np.minimum(hard, unknown.ray_ranges(north_m, east_m, bearings, depth_m=depth_m,
                                                   vertical_half_rad=v_half))
    bottom = np.full(k, np.inf)
    if seabed_depth_at is not None:
        bottom = seabed_ranges(seabed_depth_at, north_m, east_m, depth_m, bearings, max_range, v_half)
    r = (np.arange(n_bins) + 0.5) * bin_m
    gain = GAIN_FACTOR[min(max(int(geometry.gain_setting), 0), 2)]
    falloff = 0.5 ** (r / params.falloff_m)
    # The pulse's range extent (c tau / 2), at least a bin and a half: the echo's width in range.
    sigma = max(SPEED_OF_SOUND_M_S * geometry.transmit_duration_us * 1e-6 / 2.0, 1.5 * bin_m)
    echo = np.zeros(n_bins)
    for j in range(k):
        if hard[j] < bottom[j] and math.isfinite(hard[j]):
            echo += weights[j] * params.target_intensity * np.exp(-0.5 * ((r - hard[j]) / sigma) ** 2)
        stop = min(hard[j], max_range)
        if math.isfinite(bottom[j]) and bottom[j] < stop:
            # Diffuse bottom return from where the beam touches it, up to the shadow of a target.
            ramp = np.clip((r - bottom[j]) / (4.0 * sigma), 0.0, 1.0)
            echo += weights[j] * params.seabed_intensity * np.where(r <= stop, ramp, 0.0)
    noise = np.abs(rng.normal(0.0, params.noise_intensity, n_bins))
    out = gain * echo * falloff + noise
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def ping_duration_s(geometry: PingGeometry, steps_grad: int) -> float:
    """How long one ping takes (s): a fixed 19 ms, the head's move at 6.1 ms per gradian, then
    listening for the whole range. Fitted to measured Ping360 sweeps over Ethernet (1 gradian
    steps: 10.7 s a turn at 2 m, 20.6 s at 20 m, 37.6 s at 50 m; 10 gradian steps: 3.3, 4.2, 5.9 s)."""
    listen = geometry.number_of_samples * geometry.sample_period_ticks * SAMPLE_TICK_S
    return 0.019 + 0.0061 * abs(int(steps_grad)) + listen + geometry.transmit_duration_us * 1e-6
