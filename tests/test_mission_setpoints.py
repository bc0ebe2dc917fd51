"""Line-of-sight look-ahead along the waypoint polyline (pure)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.executors.guidance import LosGuidance, LosParams, point_at, project

L = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])


def test_projection_onto_polyline():
    along, cross = project(L, np.array([5.0, 1.0]))
    assert along == pytest.approx(5.0) and cross == pytest.approx(1.0)


def test_point_at_clamps_to_the_ends_and_gives_heading():
    p, yaw = point_at(L, 15.0)
    assert p == pytest.approx([10.0, 5.0]) and yaw == pytest.approx(math.pi / 2)
    assert point_at(L, 99.0)[0] == pytest.approx([10.0, 10.0])


def test_target_is_lookahead_ahead_of_projection():
    g = LosGuidance(L, LosParams(lookahead_m=2.0, acceptance_radius_m=0.5))
    sp = g.update(3.0, 0.5)
    assert (sp.north_m, sp.east_m) == pytest.approx((5.0, 0.0))
    assert not sp.done
    assert sp.yaw_rad == pytest.approx(math.atan2(-0.5, 2.0))


def test_progress_never_runs_backwards():
    g = LosGuidance(L, LosParams(lookahead_m=1.0))
    g.update(9.0, 0.0)
    sp = g.update(2.0, 0.0)  # pushed back: the target stays ahead of the progress made
    assert sp.along_m == pytest.approx(9.0)


def test_done_within_acceptance_radius_of_goal():
    g = LosGuidance(L, LosParams(lookahead_m=2.0, acceptance_radius_m=0.5))
    g.update(10.0, 8.0)
    sp = g.update(10.1, 9.7)
    assert sp.done and (sp.north_m, sp.east_m) == pytest.approx((10.0, 10.0))


def test_following_the_setpoints_reaches_the_goal():
    g = LosGuidance(L, LosParams(lookahead_m=1.5, acceptance_radius_m=0.3))
    pos = np.array([0.0, 0.0])
    for _ in range(400):
        sp = g.update(*pos)
        if sp.done:
            break
        step = np.array([sp.north_m, sp.east_m]) - pos
        pos = pos + step / max(np.hypot(*step), 1e-9) * min(0.1, np.hypot(*step))
    assert sp.done


def test_bad_params_are_refused():
    with pytest.raises(ValueError, match="look-ahead"):
        LosParams(lookahead_m=0.0)


def test_target_never_skips_the_corner_before_reaching_it():
    g = LosGuidance(L, LosParams(lookahead_m=3.0, acceptance_radius_m=0.5))
    sp = g.update(8.5, 0.0)  # 1.5 m before the corner: the target stops at the corner
    assert (sp.north_m, sp.east_m) == pytest.approx((10.0, 0.0))
    sp = g.update(9.7, 0.1)  # within the acceptance radius: next leg
    assert sp.east_m > 0.5 and sp.north_m == pytest.approx(10.0)


def _reference_update(g: LosGuidance, north_m: float, east_m: float):
    """LosGuidance.update written with the array formulas (numpy per segment, point_at): the
    fast scalar path must give the very same floats."""
    pos = np.array([north_m, east_m], dtype=float)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(g.points, axis=0).T))])

    def on_segment(k):
        a, ab = g.points[k], g.points[k + 1] - g.points[k]
        length = float(np.hypot(*ab))
        t = float(np.dot(pos - a, ab) / (length * length))
        tc = min(max(t, 0.0), 1.0)
        return t, float(s[k] + tc * length), float(np.hypot(*(pos - (a + tc * ab))))

    radius = g.params.acceptance_radius_m
    while g.segment < len(g.points) - 2:
        t, _, _ = on_segment(g.segment)
        if float(np.hypot(*(g.points[g.segment + 1] - pos))) <= radius or t >= 1.0:
            g.segment += 1
            g.progress_m = max(g.progress_m, float(s[g.segment]))
        else:
            break
    _, along, cross = on_segment(g.segment)
    g.progress_m = max(g.progress_m, along)
    target, yaw = point_at(g.points, min(g.progress_m + g.params.lookahead_m, float(s[g.segment + 1])))
    done = float(np.hypot(*(g.goal - pos))) <= radius
    if float(np.hypot(*(target - pos))) > 1e-6 and not done:
        yaw = math.atan2(target[1] - pos[1], target[0] - pos[0])
    return float(target[0]), float(target[1]), yaw, g.progress_m, cross, done


def test_fast_update_gives_the_reference_floats_on_random_paths():
    rng = np.random.default_rng(7)
    for _ in range(40):
        pts = np.cumsum(rng.normal(scale=rng.choice([0.3, 5.0, 80.0]), size=(int(rng.integers(2, 8)), 2)), axis=0)
        params = LosParams(lookahead_m=float(rng.uniform(0.5, 4.0)), acceptance_radius_m=float(rng.uniform(0.1, 2.0)))
        fast, ref = LosGuidance(pts, params), LosGuidance(pts, params)
        pos = pts[0] + rng.normal(scale=0.5, size=2)
        for _ in range(300):
            sp = fast.update(*pos)
            want = _reference_update(ref, *pos)
            assert (sp.north_m, sp.east_m, sp.yaw_rad, sp.along_m, sp.cross_track_m, sp.done) == want
            assert fast.segment == ref.segment
            step = np.array([sp.north_m, sp.east_m]) - pos
            pos = pos + step * rng.uniform(0.0, 0.6) + rng.normal(scale=0.2, size=2)


def test_fast_point_lookup_equals_point_at():
    rng = np.random.default_rng(11)
    for _ in range(40):
        pts = np.cumsum(rng.normal(scale=3.0, size=(int(rng.integers(2, 9)), 2)), axis=0)
        g = LosGuidance(pts)
        for along in [*rng.uniform(-1.0, g.length_m + 1.0, size=50), 0.0, g.length_m, *g._cum]:
            p, yaw = point_at(g.points, along)
            assert g._point_at(along) == (float(p[0]), float(p[1]), yaw)


def test_guidance_path_is_read_only():
    g = LosGuidance(L)
    with pytest.raises(ValueError):
        g.points[0, 0] = 1.0


def test_guidance_acceptance_on_the_circle_edge_is_decided_as_np_hypot_does():
    # On the acceptance circle itself the squared-distance shortcut must defer to np.hypot.
    r = 0.3
    g = LosGuidance(L, LosParams(lookahead_m=1.0, acceptance_radius_m=r))
    for angle in np.linspace(0.0, 2.0 * math.pi, 50):
        n, e = 10.0 + r * math.cos(angle), 10.0 + r * math.sin(angle)
        g.segment, g.progress_m = 1, 10.0
        assert g.update(n, e).done == (float(np.hypot(10.0 - n, 10.0 - e)) <= r)
