"""Line-of-sight look-ahead along the waypoint polyline (pure)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.mission.setpoints import LosGuidance, LosParams, point_at, project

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
