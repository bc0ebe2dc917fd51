"""The occupancy grid from the emulated Ping360's echoes (issue 25): a static scene swept once
matches the true obstacles within one cell; decoding survives bad bytes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage
from sitl_harness import REPO

from companion.perception.occupancy import OccupancyGrid, Pose, PoseHistory, first_echo_m
from companion.perception.ping360_client import Ping360Client, PingDecoder, ScanSettings
from sitl.emulator import Emulator, EmulatorConfig
from sitl.sonar.physics import ray_grid_ranges
from sitl.sonar.udp import SonarUdp

WALL = REPO / "missions/unknown-wall.toml"


def _true_occupancy(emu, cell: float) -> np.ndarray:
    """The true world on the planner's cells: the map's obstacles and the unknown ones, rasterised
    (a cell holds an obstacle when its centre or any of 16 points in it is inside one)."""
    occ = emu.sim.world.grid.occupied.copy()
    rows, cols = occ.shape
    f = (np.arange(4) + 0.5) / 4.0
    for r in range(rows):
        for c in range(cols):
            if occ[r, c]:
                continue
            n0, e0 = (rows - 1 - r) * cell, c * cell
            if any(emu.unknown.clearance_m(n0 + a * cell, e0 + b * cell) == 0.0 for a in f for b in f):
                occ[r, c] = True
    return occ


def _visible(occ: np.ndarray, cell: float, north: float, east: float, range_m: float) -> np.ndarray:
    """Obstacle cells the sonar can see from (north, east): the first one along rays 0.05 deg apart."""
    bearings = np.radians(np.arange(0.0, 360.0, 0.05))
    hit = ray_grid_ranges(occ, cell, north, east, bearings, range_m - 0.5)
    ok = np.isfinite(hit)
    n = north + (hit[ok] + cell / 8) * np.cos(bearings[ok])
    e = east + (hit[ok] + cell / 8) * np.sin(bearings[ok])
    rows = occ.shape[0] - 1 - np.floor(n / cell).astype(int)
    cols = np.floor(e / cell).astype(int)
    out = np.zeros_like(occ)
    out[rows, cols] = True
    return out & occ


def test_a_full_sweep_maps_the_static_scene_within_one_cell():
    emu = Emulator(EmulatorConfig(mission_file=WALL, seed=3))
    sonar = SonarUdp(emu, ("127.0.0.1", 0), seed=3)
    emu.devices.append(sonar)
    scan = ScanSettings(range_m=25.0, sector_deg=360.0, step_grad=1, number_of_samples=800, gain_setting=1)
    client = Ping360Client(sonar.address, scan)
    spec = emu.mission_spec
    grid = OccupancyGrid(spec.rows, spec.cols, spec.cell_size_m)
    client.start(emu.time_s)
    angles = set()
    for _ in range(6000):  # 60 s of vehicle time at most; a turn at 25 m in 1 grad steps takes ~23 s
        emu.step()
        n, e, d, _, _, yaw = emu.sim._eta  # the true pose: this test is about the grid, not navigation
        for ping in client.poll(emu.time_s):
            grid.integrate(Pose(ping.time_s, n, e, d, yaw), ping.angle_grad, ping.samples, ping.bin_m)
            angles.add(ping.angle_grad)
        if len(angles) == 400:
            break
    client.close()
    sonar.close()
    assert len(angles) == 400, len(angles)
    assert 20.0 < emu.time_s < 30.0  # the real scan rate: 400 pings of ~57 ms
    truth = _true_occupancy(emu, spec.cell_size_m)
    n, e = emu.sim._eta[0], emu.sim._eta[1]
    seen = _visible(truth, spec.cell_size_m, n, e, scan.range_m)
    occ = grid.occupied()
    near = np.ones((3, 3), dtype=bool)  # within one cell (8-neighbourhood)
    recall = (seen & ndimage.binary_dilation(occ, near)).sum() / seen.sum()
    precision = (occ & ndimage.binary_dilation(truth, near)).sum() / occ.sum()
    print(f"visible obstacle cells {seen.sum()}, occupied cells {occ.sum()}: recall {recall:.3f}, "
          f"precision {precision:.3f}")
    # Measured (seed 3): recall 0.854 (35 of 41 visible cells), precision 1.000. The cells missed
    # are silhouette corners, seen only by the edge of a 2 deg beam: too weak an echo for a hit.
    assert seen.sum() > 40 and recall >= 0.8 and precision >= 0.95
    # The unmapped wall is in the grid: its west face (column 39) from north 10 m to 20 m.
    face = occ[:, 38:41].any(axis=1)
    wall_rows = np.arange(spec.rows - 40, spec.rows - 20)  # north 10..20 m
    assert face[wall_rows].mean() > 0.8
    # Open water between the vehicle and the wall was seen free.
    assert grid.seen_free()[spec.rows - 31, 10:36].all()


def test_echoes_beyond_the_first_are_in_its_shadow_and_teach_nothing():
    grid = OccupancyGrid(40, 40, 0.5)
    samples = np.zeros(200, dtype=np.uint8)
    samples[99:102] = 200   # 5 m (an echo spans a few bins)
    samples[149:152] = 200  # 7.5 m: behind the first target
    pose = Pose(0.0, 10.0, 2.0, 1.0, math.pi / 2)  # facing east
    point = grid.integrate(pose, 0, samples, 0.05)
    assert point == pytest.approx((10.0, 2.0 + 4.975))
    row = 40 - 1 - 20
    assert grid.logodds[row, int(6.975 / 0.5)] > 0        # the hit at east 6.975 m
    assert grid.logodds[row, 5:12].max() <= 0 and grid.logodds[row, 6] < 0  # free before it
    assert (grid.logodds[row, 15:] == 0).all()             # unknown behind it


def test_a_trace_fades_when_nothing_sees_it_again():
    grid = OccupancyGrid(10, 10, 1.0)
    grid.logodds[5, 5] = 3.0
    grid.decay(60.0)  # one time constant
    assert grid.logodds[5, 5] == pytest.approx(3.0 * math.exp(-1.0))


def test_the_decoder_drops_corrupt_and_cut_frames_and_reads_the_next_good_one():
    from sitl.sonar.ping360 import Ping360Device

    dev = Ping360Device(lambda g: np.full(g.number_of_samples, 7, dtype=np.uint8))
    from companion.perception.ping360_client import auto_transmit_message

    dev.receive(auto_transmit_message(ScanSettings(number_of_samples=300)), 0.0)
    frames = dev.poll(1.0)
    assert len(frames) >= 1
    good = frames[0]
    bad = bytearray(good)
    bad[20] ^= 0xFF  # a flipped byte: the checksum refuses it
    dec = PingDecoder()
    assert dec.feed(bytes(bad), 0.0) == [] and dec.bad_frames == 1
    assert dec.feed(good[:100], 0.1) == []  # cut short: the rest never comes...
    got = dec.feed(good + good, 0.2)        # ...the next frames run into it: one lost, then good again
    assert len(got) >= 1 and got[-1].samples.tolist() == [7] * 300
    assert dec.bad_frames >= 2


def test_pose_history_interpolates_between_telemetry_samples():
    h = PoseHistory()
    h.add(Pose(0.0, 0.0, 0.0, 1.0, math.radians(350)))
    h.add(Pose(1.0, 2.0, 4.0, 1.0, math.radians(10)))
    p = h.at(0.5)
    assert (p.north_m, p.east_m) == (1.0, 2.0)
    assert math.degrees(p.yaw_rad) % 360 == pytest.approx(0.0, abs=1e-9)  # the short way round
    assert first_echo_m(np.array([0, 0, 200, 200, 200, 0, 0]), 1.0, 100, 0.0) == 2.5
    assert first_echo_m(np.array([0, 0, 0, 250, 0, 0, 0]), 1.0, 100, 0.0) is None  # a one-bin spike: speckle
