"""Map files (text grid, MovingAI), malformed input, inflation and move legality."""

from __future__ import annotations

import numpy as np
import pytest

from companion.errors import InvalidEndpointError, MapError
from companion.planning.grid import (
    MOVES,
    inflate_cells,
    load_map,
    make_grid,
    parse_movingai,
    parse_text_grid,
    path_length,
    validate_path,
)


def _move(dr: int, dc: int) -> int:
    return int(np.flatnonzero((MOVES[:, 0] == dr) & (MOVES[:, 1] == dc))[0])


def test_text_grid_rows_are_north_first_with_comments_and_commas():
    occ = parse_text_grid("# a comment\n0,1,0\n\n1 0 0  # trailing comment\n")
    assert occ.shape == (2, 3)
    assert occ.tolist() == [[False, True, False], [True, False, False]]


def test_movingai_terrain_letters():
    text = "type octile\nheight 2\nwidth 4\nmap\n.@T.\nGSWO\n"
    occ = parse_movingai(text)
    assert occ.tolist() == [[False, True, True, False], [False, False, True, True]]


def test_movingai_sample_file_loads(shared_dir):
    grid = load_map(shared_dir / "benchmarks/movingai/maze-32-32-2.map")
    assert grid.shape == (32, 32)
    assert 0 < grid.occupied.mean() < 1
    assert grid.name == "maze-32-32-2"


def test_text_map_file_loads(tmp_path):
    p = tmp_path / "m.txt"
    p.write_text("000\n010\n")
    grid = load_map(p, cell_size_m=0.5)
    assert grid.shape == (2, 3) and grid.cell_size_m == 0.5 and grid.occupied[1, 1]


def test_bad_character_names_the_line(tmp_path):
    p = tmp_path / "bad.txt"
    p.write_text("000\n000\n0x0\n")
    with pytest.raises(MapError, match="line 3"):
        load_map(p)


def test_ragged_row_names_the_row():
    with pytest.raises(MapError, match="row 1 has 2 cells, expected 3"):
        parse_text_grid("000\n00\n")


def test_movingai_bad_header_names_the_line():
    with pytest.raises(MapError, match="header line 2"):
        parse_movingai("type octile\nheight\nwidth 2\nmap\n..\n")


def test_movingai_short_row_is_reported():
    with pytest.raises(MapError, match="map row 1 has 1 characters, expected 2"):
        parse_movingai("type octile\nheight 2\nwidth 2\nmap\n..\n.\n")


def test_missing_map_file(tmp_path):
    with pytest.raises(MapError, match="not found"):
        load_map(tmp_path / "nope.txt")


def test_inflation_grows_by_the_radius():
    occ = np.zeros((7, 7), dtype=bool)
    occ[3, 3] = True
    # 0.45 m at 0.5 m cells: the 8 neighbours' centres lie within 0.45 m of the obstacle square
    # (0.25 m and 0.354 m), the next ring (0.75 m) does not.
    g = make_grid(occ, cell_size_m=0.5, inflation_m=0.45)
    assert g.inflated.sum() == 9 and g.inflated[2:5, 2:5].all()
    assert g.occupied.sum() == 1
    # Below half a cell nothing but the obstacle itself is blocked.
    assert make_grid(occ, cell_size_m=1.0, inflation_m=0.43).inflated.sum() == 1


def test_inflate_cells_grows_whole_cells():
    occ = np.zeros((9, 9), dtype=bool)
    occ[4, 4] = True
    g = inflate_cells(make_grid(occ), 2)
    assert g.inflated[4, 2] and g.inflated[4, 6] and not g.inflated[4, 1]
    assert g.inflation_m == 2.0


def test_diagonal_between_two_obstacles_is_illegal():
    occ = np.array([[0, 1], [1, 0]], dtype=bool)
    mask = make_grid(occ).move_mask()
    assert not mask[1, 1, _move(-1, -1)]
    assert not mask[0, 0].any()


def test_diagonal_past_one_blocked_side_is_illegal_straight_is_legal():
    occ = np.array([[0, 1, 0], [0, 0, 0], [0, 0, 0]], dtype=bool)
    mask = make_grid(occ).move_mask()
    assert not mask[1, 0, _move(-1, 1)]  # would clip the corner of (0, 1)
    assert mask[1, 0, _move(-1, 0)]
    assert mask[1, 0, _move(1, 1)]
    assert not mask[1, 1, _move(-1, 0)]  # into the obstacle


def test_validate_path_rejects_corner_cut_and_accepts_legal_walk():
    occ = np.array([[0, 1], [0, 0]], dtype=bool)
    g = make_grid(occ)
    with pytest.raises(MapError, match="cuts a corner"):
        validate_path(g, [(0, 0), (1, 1)], (0, 0), (1, 1))
    validate_path(g, [(0, 0), (1, 0), (1, 1)], (0, 0), (1, 1))
    assert path_length([(0, 0), (1, 0), (1, 1)]) == 2.0


def test_check_endpoint_reasons():
    occ = np.zeros((5, 5), dtype=bool)
    occ[2, 2] = True
    g = make_grid(occ, inflation_m=1.0)
    with pytest.raises(InvalidEndpointError, match="off the map"):
        g.check_endpoint((5, 0), "start")
    with pytest.raises(InvalidEndpointError, match="inside an obstacle"):
        g.check_endpoint((2, 2), "goal")
    with pytest.raises(InvalidEndpointError, match="safety inflation"):
        g.check_endpoint((2, 3), "goal")
    g.check_endpoint((0, 0), "start")
