"""The ant planners (ACO, IACO, APF-AC, APF-AC geodesic) and their shared walk engine."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.errors import NoPathError, PlanningError
from companion.mission.spec import load_mission
from companion.planning.aco import AcoParams, plan_aco
from companion.planning.apf_ac import ApfAcParams, heuristic_decay, plan_apf_ac
from companion.planning.apf_ac_geodesic import ApfAcGeodesicParams, plan_apf_ac_geodesic
from companion.planning.astar import plan_astar
from companion.planning.colony import build_graph, edge_amounts, walk_ants, weight_table
from companion.planning.grid import load_map, make_grid, path_length, validate_path
from companion.planning.iaco import IacoParams, plan_iaco

from conftest import MISSIONS

FEW = 12  # iterations in tests: enough to converge on small maps, fast on a loaded machine

PLANNERS = {
    "aco": lambda g, s, e, seed, **kw: plan_aco(g, s, e, AcoParams(iterations=FEW, **kw), np.random.default_rng(seed)),
    "iaco": lambda g, s, e, seed, **kw: plan_iaco(g, s, e, IacoParams(iterations=FEW, **kw), np.random.default_rng(seed)),
    "apf-ac": lambda g, s, e, seed, **kw: plan_apf_ac(g, s, e, ApfAcParams(iterations=FEW, **kw),
                                                      np.random.default_rng(seed)),
    "apf-ac-geodesic": lambda g, s, e, seed, **kw: plan_apf_ac_geodesic(
        g, s, e, ApfAcGeodesicParams(iterations=FEW, **kw), np.random.default_rng(seed)),
}


@pytest.fixture(scope="module")
def simple20():
    m = load_mission(MISSIONS / "simple-20.toml")
    return m.load_grid(), m.start, m.goal


@pytest.fixture(scope="module")
def complex30():
    m = load_mission(MISSIONS / "complex-30.toml")
    return m.load_grid(), m.start, m.goal


def _movingai_32(shared):
    """random-32-32-10 and its longest scenario row (start, goal as (row, col))."""
    mai = shared / "benchmarks" / "movingai"
    rows = [ln.split("\t") for ln in (mai / "random-32-32-10-random-1.scen").read_text().splitlines()[1:] if ln]
    best = max(rows, key=lambda p: float(p[8]))
    sx, sy, gx, gy = (int(v) for v in best[4:8])
    return load_map(mai / "random-32-32-10.map"), (sy, sx), (gy, gx), float(best[8])


def _pocket_map():
    """A corridor to the goal with three dead-end pockets opening towards the start.

    The pockets point at the goal, so an ant that follows 1/d greedily walks in and gets stuck.
    """
    text = """
    0000000000000
    0111011101110
    0101010101010
    0101010101010
    0000000000000
    """
    occ = np.array([[ch == "1" for ch in line.strip()] for line in text.strip().splitlines()])
    return make_grid(occ)


@pytest.mark.parametrize("name", list(PLANNERS))
def test_valid_path_on_simple20_never_shorter_than_astar(name, simple20):
    grid, start, goal = simple20
    r = PLANNERS[name](grid, start, goal, 1)
    assert r.success and r.algorithm == name
    validate_path(grid, r.path, start, goal)
    assert r.length == pytest.approx(path_length(r.path))
    assert r.length >= plan_astar(grid, start, goal).length - 1e-9


@pytest.mark.parametrize("name", list(PLANNERS))
def test_valid_path_on_movingai_32(name, shared_dir):
    grid, start, goal, optimum = _movingai_32(shared_dir)
    r = PLANNERS[name](grid, start, goal, 2)
    assert r.success
    validate_path(grid, r.path, start, goal)
    assert r.length >= optimum - 1e-6


@pytest.mark.parametrize("name", list(PLANNERS))
def test_same_seed_repeats_exactly(name, simple20):
    grid, start, goal = simple20
    a = PLANNERS[name](grid, start, goal, 7)
    b = PLANNERS[name](grid, start, goal, 7)
    assert a.path == b.path
    assert a.lost_ants == b.lost_ants
    assert a.best_length_per_iteration == b.best_length_per_iteration
    assert a.iteration_best_length == b.iteration_best_length
    assert a.convergence_iteration == b.convergence_iteration


@pytest.mark.parametrize("name", list(PLANNERS))
def test_other_seeds_stay_valid(name, complex30):
    grid, start, goal = complex30
    runs = [PLANNERS[name](grid, start, goal, seed) for seed in (11, 12, 13)]
    for r in runs:
        assert r.success
        validate_path(grid, r.path, start, goal)
    # the seed matters: three runs do not all draw the same ant walks
    assert len({(r.lost_ants, r.iteration_best_length) for r in runs}) > 1


def test_aco_loses_ants_in_dead_end_pockets():
    grid = _pocket_map()
    start, goal = (4, 0), (0, 12)
    r = plan_aco(grid, start, goal, AcoParams(iterations=5, ants=20), np.random.default_rng(0))
    assert 0 < r.lost_ants <= 5 * 20
    assert r.success
    validate_path(grid, r.path, start, goal)


def test_lost_ants_count_every_ant_that_never_arrives(simple20):
    grid, start, goal = simple20
    # 3 moves cannot reach a goal ~20 cells away: every ant of every iteration is lost
    r = plan_aco(grid, start, goal, AcoParams(iterations=4, ants=10, max_steps=3), np.random.default_rng(0))
    assert r.lost_ants == 40
    assert not r.success and r.path == () and math.isinf(r.length)
    assert r.convergence_iteration is None and "no ant" in r.message


def test_apf_ac_with_euclidean_goal_distance_also_plans(complex30):
    grid, start, goal = complex30
    r = plan_apf_ac(grid, start, goal, ApfAcParams(iterations=FEW, goal_distance="euclidean"),
                    np.random.default_rng(4))
    assert r.success
    validate_path(grid, r.path, start, goal)


@pytest.mark.parametrize("name", list(PLANNERS))
def test_convergence_iteration_matches_curve(name, complex30):
    grid, start, goal = complex30
    r = PLANNERS[name](grid, start, goal, 5)
    curve = np.array(r.best_length_per_iteration)
    assert len(curve) == FEW and len(r.iteration_best_length) == FEW
    assert np.all(np.diff(curve[np.isfinite(curve)]) <= 0)  # best-so-far never grows
    k = r.convergence_iteration
    assert 1 <= k <= FEW
    assert curve[k - 1] == r.length == min(r.iteration_best_length)
    assert np.all(curve[k - 1:] == r.length)
    if k > 1:
        assert curve[k - 2] > r.length


def test_geodesic_variant_is_led_to_the_optimum_by_its_exact_field(complex30):
    # what the exact cost-to-go gives away: three iterations already end within 2 % of A*,
    # which is why this variant is ours and never compared as the paper's APF-AC
    grid, start, goal = complex30
    r = plan_apf_ac_geodesic(grid, start, goal, ApfAcGeodesicParams(iterations=3), np.random.default_rng(0))
    assert r.length <= plan_astar(grid, start, goal).length * 1.02


def test_plain_aco_has_no_such_guidance(complex30):
    grid, start, goal = complex30
    r = plan_aco(grid, start, goal, AcoParams(iterations=3), np.random.default_rng(0))
    assert r.lost_ants > 0 and r.length > plan_astar(grid, start, goal).length * 1.01


def test_heuristic_decay_knee_follows_xi():
    n = 100
    def knee(xi):
        values = [heuristic_decay(i, n, xi, 0.0) for i in range(1, n + 1)]
        return next(i for i, v in enumerate(values, start=1) if v < 0.5)
    assert 20 <= knee(1.3) <= 30
    assert knee(1.5) > knee(1.3) > knee(1.0)
    assert heuristic_decay(n, n, 1.3, 0.25) == pytest.approx(0.25, abs=1e-3)


def test_walk_engine_obeys_moves_and_tabu():
    grid = _pocket_map()
    start, goal = (4, 0), (0, 12)
    graph = build_graph(grid, start, goal)
    tau = np.ones((graph.done + 1, 8))
    w = weight_table(graph, tau, np.ones_like(tau), 1.0)
    walks = walk_ants(graph, w, 30, np.random.default_rng(1), 200)
    for ant in range(30):
        path = walks.path(graph, ant)
        assert len(set(path)) == len(path)  # tabu list: no cell twice
        if walks.arrived[ant]:
            validate_path(grid, path, start, goal)
            assert walks.lengths[ant] == pytest.approx(path_length(path))
        else:
            validate_path(grid, path, start, path[-1])  # legal steps up to where it got stuck
    # a deposit lands only on walked edges, once per ant and edge
    amounts = edge_amounts(graph, walks, np.ones(30))
    assert amounts.sum() == pytest.approx(walks.steps.sum())
    assert np.all(amounts[~graph.legal] == 0)


def test_unreachable_goal_raises():
    occ = np.zeros((5, 5), dtype=bool)
    occ[:, 2] = True
    grid = make_grid(occ)
    for plan, params in ((plan_aco, AcoParams()), (plan_iaco, IacoParams()), (plan_apf_ac, ApfAcParams()),
                         (plan_apf_ac_geodesic, ApfAcGeodesicParams())):
        with pytest.raises(NoPathError):
            plan(grid, (0, 0), (4, 4), params, np.random.default_rng(0))


@pytest.mark.parametrize("cls,kwargs", [(AcoParams, {"ants": 0}), (IacoParams, {"rho": 1.5}),
                                        (ApfAcParams, {"iterations": -1}), (ApfAcParams, {"goal_distance": "x"}),
                                        (ApfAcParams, {"ranking": "x"}), (ApfAcParams, {"local_update": "x"}),
                                        (ApfAcGeodesicParams, {"ants": 0})])
def test_bad_parameters_are_rejected(cls, kwargs):
    with pytest.raises(PlanningError):
        cls(**kwargs)


def test_bench_planning_writes_table_and_json(tmp_path, capsys):
    import json

    from companion.cli import main

    out = tmp_path / "bench"
    assert main(["bench", "planning", "--runs", "1", "--maps", "simple-20", "--skip-extra", "--ablation-runs", "1",
                 "--out", str(out)]) == 0
    data = json.loads((out / "planning.json").read_text())
    row = data["maps"]["simple-20"]["planners"]["apf-ac"]
    assert row["runs"] == 1 and row["success_rate"] == 1.0
    assert row["gap_pct"]["mean"] >= 0.0
    assert data["maps"]["simple-20"]["planners"]["astar"]["gap_pct"]["mean"] == 0.0
    assert set(data["maps"]["simple-20"]["claims"]) == {"lost ants", "iteration", "path length", "time"}
    assert "STEP 7 off (S never read)" in data["ablation"]["rows"]
    assert data["sets"] == {}  # --maps alone: no generated set
    text = (out / "planning.md").read_text()
    for row in ("| apf-ac |", "| aco |", "| iaco |", "| apf-ac-geodesic (ours) |", "| field descent", "| astar |"):
        assert row in text
    assert "paper vs ACO" in text and "Ablation" in text
    assert (out / "paths-simple-20.png").stat().st_size > 0
    assert (out / "convergence-simple-20.png").stat().st_size > 0


def test_bench_planning_rejects_unknown_map(tmp_path, capsys):
    from companion.cli import main

    assert main(["bench", "planning", "--runs", "1", "--maps", "no-such-map", "--skip-extra",
                 "--out", str(tmp_path)]) == 2
    assert "no-such-map" in capsys.readouterr().err


@pytest.mark.parametrize("name", list(PLANNERS))
def test_start_on_goal_gives_one_cell_path(name):
    grid = make_grid(np.zeros((4, 4), dtype=bool))
    r = PLANNERS[name](grid, (1, 2), (1, 2), 0)
    assert r.success and r.path == ((1, 2),) and r.length == 0.0 and r.lost_ants == 0


def test_bench_planning_takes_a_mission_file_by_path_and_json_prints_one_object(tmp_path, capsys):
    import json

    from mission_helpers import write_mission

    from companion.cli import main

    write_mission(tmp_path, ["000000", "000000", "001100", "001100", "000000", "000000"], (5, 0), (0, 5))
    assert main(["bench", "planning", "--runs", "1", "--maps", str(tmp_path / "tiny.toml"), "--skip-extra",
                 "--ablation-runs", "0", "--json", "--out", str(tmp_path / "out")]) == 0
    data = json.loads(capsys.readouterr().out)  # stdout is one JSON object and nothing else
    assert list(data["maps"]) == ["tiny"] and data["maps"]["tiny"]["planners"]["astar"]["success_rate"] == 1.0
    assert data["maps"]["tiny"]["planners"]["apf-ac"]["runs"] == 1 and "ablation" not in data


def test_bench_planning_reports_a_generated_set_with_paired_tests(tmp_path, capsys):
    import json

    from companion.cli import main

    assert main(["bench", "planning", "--set", "test", "--set-maps", "3", "--set-runs", "2", "--ablation-runs", "1",
                 "--ablation-maps", "2", "--maps", "simple-20", "--runs", "1", "--skip-extra", "--json",
                 "--out", str(tmp_path)]) == 0
    data = json.loads(capsys.readouterr().out)
    test = data["sets"]["test"]
    assert len(test["maps"]) == 3 and all("-s50" in m for m in test["maps"])  # test seeds 5000..
    for planner in ("aco", "iaco", "apf-ac"):
        row = test["planners"][planner]
        assert row["lost_ants"]["mean"] is not None and row["lost_ants"]["std"] is not None
        assert len(test["per_map"][planner]["gap_pct"]) == 3
    for other in ("aco", "iaco"):
        p = test["paired_p"][other]["lost_ants"]
        assert p is None or 0.0 <= p <= 1.0
    assert {g["goal"] for g in test["goals"]} >= {"mean gap to A* <= 5 %", "time <= 2 x ACO (same ants, iterations)"}
    assert set(data["set_ablation"]["planners"]) >= {"default", "STEP 7 off (S never read)",
                                                     "L_jg straight tail through walls"}
    text = (tmp_path / "planning.md").read_text()
    assert "## Generated test set" in text and "## simple-20" in text


def test_iaco_turn_factor_by_hand():
    from companion.planning.iaco import turn_factor

    f = turn_factor(2.0, 0.1)
    assert f.shape == (9, 8)
    assert f[2, 2] == pytest.approx(1.0)  # straight on: cos 0
    assert f[2, 3] == pytest.approx((((1 + 1 / math.sqrt(2)) / 2 + 0.1) / 1.1) ** 2)  # 45 degrees
    assert f[2, 4] == pytest.approx(((0.5 + 0.1) / 1.1) ** 2)  # 90 degrees
    assert f[2, 6] == pytest.approx((0.1 / 1.1) ** 2)  # reversing
    assert np.all(f[8] == 1.0)  # no previous move yet


def test_iaco_band_distance_to_the_start_goal_segment_by_hand():
    from companion.planning.iaco import segment_distance

    d = segment_distance((3, 5), (0, 0), (2, 4))
    assert d[0, 0] == 0.0 and d[2, 4] == 0.0 and d[1, 2] == pytest.approx(0.0)
    # (0, 4): projection t = (0*2 + 4*4) / 20 = 0.8 -> (1.6, 3.2), distance hypot(1.6, 0.8)
    assert d[0, 4] == pytest.approx(math.hypot(1.6, 0.8))
    # (2, 0): t = 4/20 = 0.2 -> (0.4, 0.8): hypot(1.6, 0.8); beyond the end, (0, 4) of a shorter segment
    assert d[2, 0] == pytest.approx(math.hypot(1.6, 0.8))
    assert segment_distance((3, 5), (0, 0), (0, 2))[0, 4] == pytest.approx(2.0)  # clipped to the end point
    assert segment_distance((2, 2), (1, 1), (1, 1))[0, 0] == pytest.approx(math.sqrt(2))  # a point


#: (class, field, a value at the edge that is accepted, the nearest value that is refused)
EDGES = [(cls, f, ok, bad) for cls in (AcoParams, IacoParams, ApfAcParams, ApfAcGeodesicParams)
         for f, ok, bad in (("ants", 1, 0), ("iterations", 1, 0), ("alpha", 0.0, -0.1), ("beta", 0.0, -0.1),
                            ("rho", 0.99, 1.0), ("rho", 0.01, 0.0), ("q", 1e-6, 0.0), ("tau0", 1e-6, 0.0),
                            ("max_steps", 1, 0))] + \
        [(IacoParams, f, ok, bad) for f, ok, bad in (("band_width", 1e-6, 0.0), ("tau_min", 1e-6, 0.0),
                                                     ("tau_max", 20.0, math.inf), ("sigma", 0.0, -1.0),
                                                     ("kappa", 0.0, -1.0), ("gamma", 0.0, -1.0),
                                                     ("turn_floor", 0.0, -1.0), ("q0_start", 0.0, 1.0),
                                                     ("q0_end", 0.99, -0.01))] + \
        [(cls, f, ok, bad) for cls in (ApfAcParams, ApfAcGeodesicParams)
         for f, ok, bad in (("xi", 1e-6, 0.0), ("tau_min", 1e-6, 0.0), ("detour_scale", 1e-6, 0.0),
                            ("psi", 0.0, -1.0), ("punish", 0.0, -1.0), ("kappa", 0.0, -1.0),
                            ("angle_floor", 0.0, -1.0), ("beta_floor", 1.0, 1.01), ("beta_floor", 0.0, -0.01))]


@pytest.mark.parametrize("cls,name,ok,bad", EDGES, ids=lambda v: getattr(v, "__name__", str(v)))
def test_parameter_checks_draw_the_line_where_documented(cls, name, ok, bad):
    assert getattr(cls(**{name: ok}), name) == ok
    with pytest.raises(PlanningError, match=f"{name} must be"):
        cls(**{name: bad})


@pytest.mark.parametrize("cls", [IacoParams, ApfAcParams])
def test_tau_bounds_must_be_ordered(cls):
    with pytest.raises(PlanningError, match="tau_min must be below tau_max"):
        cls(tau_min=2.0, tau_max=2.0)


@pytest.mark.parametrize("name,value", [("decay", "x"), ("trap_tail", "x"), ("learn_distances", True),
                                        ("elite", "x"), ("pheromone", "x")])
def test_apf_ac_readings_name_their_choices(name, value):
    with pytest.raises(PlanningError, match=f"{name} must be one of"):
        ApfAcParams(**{name: value})


def test_the_walk_engine_is_what_was_asked_for():
    from companion.planning import colony, kernels

    with colony.use_engine("numpy"):
        assert not colony.compiled()
    with colony.use_engine("numba"):
        assert colony.compiled() == kernels.AVAILABLE
    with pytest.raises(PlanningError, match="walk engine must be auto, numpy or numba"):
        with colony.use_engine("gpu"):
            pass


def test_a_typo_in_ants_is_refused_before_memory_runs_out():
    from companion.planning.colony import MAX_WALK_BYTES, check_walk_memory

    check_walk_memory(100, 1000, 100, compiled=False)
    with pytest.raises(PlanningError, match="1000000 ants on 999 cells would need"):
        check_walk_memory(1000000, 1000, 100, compiled=False)
    ants = MAX_WALK_BYTES // (33 * 100)  # the compiled walk keeps no tabu map per ant
    check_walk_memory(ants, 1000, 100, compiled=True)
    with pytest.raises(PlanningError):
        check_walk_memory(ants, 1000, 100, compiled=False)


@pytest.mark.parametrize("engine", ["numpy", "numba"])
def test_both_walk_engines_count_moves_arrivals_and_lengths(engine):
    from companion.planning import colony

    grid = make_grid(np.zeros((1, 4), dtype=bool))
    graph = build_graph(grid, (0, 0), (0, 3))
    w = weight_table(graph, np.ones((graph.done + 1, 8)), np.ones((graph.done + 1, 8)), 1.0)
    with colony.use_engine(engine):
        walks = walk_ants(graph, w, 3, np.random.default_rng(0), 2)  # 2 moves: nobody reaches (0, 3)
        done = walk_ants(graph, w, 2, np.random.default_rng(0), 5)
        on_goal = build_graph(grid, (0, 2), (0, 2))
        still = walk_ants(on_goal, weight_table(on_goal, np.ones_like(w), np.ones_like(w), 1.0), 2,
                          np.random.default_rng(0), 5)
    assert list(walks.steps) == [2, 2, 2] and not walks.arrived.any() and list(walks.lengths) == [2.0, 2.0, 2.0]
    assert list(done.steps) == [3, 3] and done.arrived.all() and done.path(graph, 0) == ((0, 0), (0, 1), (0, 2), (0, 3))
    assert list(still.steps) == [0, 0] and still.arrived.all() and list(still.lengths) == [0.0, 0.0]
