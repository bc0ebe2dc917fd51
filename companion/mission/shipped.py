"""The missions and maps shipped with the project, found by name (``scene-2``) as well as by path.

In a source checkout (or an editable install) they are the repository's top-level ``missions/``
folder; a built wheel carries that folder as package data ``companion/shipped_missions`` (see
``setup.py``), so ``pip install .`` users can say ``companion demo scene-2`` from any folder.
A path the user gives always wins over a shipped name.
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parents[1]  # .../companion
MAP_SUFFIXES = (".txt", ".map")


def shipped_dir() -> Path:
    """The folder holding the shipped ``*.toml`` missions and their ``maps/``."""
    installed = _PACKAGE / "shipped_missions"
    return installed if installed.is_dir() else _PACKAGE.parent / "missions"


def mission_names() -> list[str]:
    """Names of the shipped missions (file stems), sorted."""
    return sorted(p.stem for p in shipped_dir().glob("*.toml"))


def map_names() -> list[str]:
    """Names of the shipped maps (file stems), sorted."""
    return sorted({p.stem for p in (shipped_dir() / "maps").glob("*") if p.suffix in MAP_SUFFIXES})


def _bare_name(text: str) -> str | None:
    """``text`` when it is a bare file name (``scene-2``, ``scene-2.toml``), None when it names a folder."""
    return None if ("/" in text or "\\" in text or text in ("", ".", "..")) else text


def resolve_mission(text: str | Path) -> Path:
    """The mission file ``text`` names: an existing path as given, else a shipped mission's name.

    Returns ``Path(text)`` unchanged when neither exists, so the caller reports the missing file.
    """
    path = Path(text)
    name = _bare_name(str(text))
    if path.exists() or name is None:
        return path
    stem = name[:-5] if name.endswith(".toml") else name
    shipped = shipped_dir() / f"{stem}.toml"
    return shipped if shipped.is_file() else path


def resolve_map(text: str | Path) -> Path:
    """The map file ``text`` names: an existing path as given, else a shipped map's name or file name."""
    path = Path(text)
    name = _bare_name(str(text))
    if path.exists() or name is None:
        return path
    maps = shipped_dir() / "maps"
    for candidate in (maps / name, *(maps / f"{name}{suffix}" for suffix in MAP_SUFFIXES)):
        if candidate.is_file():
            return candidate
    return path


def looks_like_map(text: str | Path) -> bool:
    """A MovingAI ``.map`` or plain-text ``.txt`` grid given where a mission TOML belongs."""
    path = resolve_mission(text)
    if path.suffix.lower() in MAP_SUFFIXES:
        return True
    try:
        with open(path, encoding="utf-8") as f:
            head = f.read(64)
    except (OSError, UnicodeDecodeError):
        return False  # load_mission reports the missing or unreadable file
    return head.startswith("type octile")
