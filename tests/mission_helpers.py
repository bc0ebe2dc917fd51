"""Small mission files for tests, written where the test wants them."""

from __future__ import annotations

from pathlib import Path


def write_mission(folder: Path, rows: list[str], start: tuple[int, int], goal: tuple[int, int],
                  name: str = "tiny") -> Path:
    """A mission file ``folder/{name}.toml`` on the map ``rows`` ('0' free, '1' obstacle; 1 m cells,
    written to ``folder/maps/{name}.txt``), from cell ``start`` to cell ``goal``."""
    (folder / "maps").mkdir(exist_ok=True)
    (folder / "maps" / f"{name}.txt").write_text("".join(f"{r}\n" for r in rows))
    path = folder / f"{name}.toml"
    path.write_text(f'map = "maps/{name}.txt"\ncell_size_m = 1.0\ncruise_depth_m = 1.0\n'
                    'cruise_speed_m_s = 0.5\n[origin]\nlat = 0.0\nlon = 0.0\n'
                    f'[start]\ncell = [{start[0]}, {start[1]}]\n[goal]\ncell = [{goal[0]}, {goal[1]}]\n'
                    '[vehicle]\nradius_m = 0.2\nsafety_margin_m = 0.1\n')
    return path


def scene2_leg(folder: Path, start: tuple[int, int] = (12, 2), goal: tuple[int, int] = (12, 47),
               name: str = "leg") -> str:
    """The shipped scene-2 mission (its map, vehicle, planner) with other start and goal cells,
    written to ``folder/{name}.toml``: a shorter flight that keeps what the test needs."""
    repo = Path(__file__).resolve().parents[1]
    text = (repo / "missions" / "scene-2.toml").read_text()
    text = text.replace('map = "maps/scene-2.txt"', f'map = "{repo / "missions" / "maps" / "scene-2.txt"}"')
    text = text.replace("cell = [12, 2]", f"cell = [{start[0]}, {start[1]}]")
    text = text.replace("cell = [12, 47]", f"cell = [{goal[0]}, {goal[1]}]")
    path = folder / f"{name}.toml"
    path.write_text(text)
    return str(path)
