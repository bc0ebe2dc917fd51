"""Mission files for ground stations: QGC WPL 110 text and QGroundControl ``.plan`` JSON.

Both carry the same :class:`~companion.mission.items.MissionItem` list (seq 0 = home), and both
readers give back exactly what the writers wrote (lat/lon to 1e-7 degree, NaN kept):

* **QGC WPL 110** (mavlink.io "Mission Plain-Text File Format"): a ``QGC WPL 110`` line, then
  one tab-separated line per item ``INDEX CURRENT FRAME COMMAND P1 P2 P3 P4 LAT LON ALT
  AUTOCONTINUE``; lat/lon in degrees. NaN is written ``nan`` (MAVProxy's ``wp load`` reads it).
* **.plan** (QGroundControl plan file, version 1, mission version 2): ``SimpleItem`` entries with
  ``params`` = [p1, p2, p3, p4, lat, lon, alt] (NaN as ``null``, as QGC writes it) and
  ``plannedHomePosition`` = [lat, lon, alt] from item 0, which is not repeated among the items.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Sequence

from companion.errors import MissionFileError
from companion.mavlink.link import mavlink
from companion.mission.items import FRAME_GLOBAL, NAV_WAYPOINT, MissionItem

WPL_HEADER = "QGC WPL 110"


def _num(v: float) -> str:
    if isinstance(v, float) and math.isnan(v):
        return "nan"
    v = float(v)
    # Whole numbers as integers (as ground stations write them); others with full precision.
    return str(int(v)) if v.is_integer() and abs(v) < 1e15 else repr(v)


def _deg(e7: int) -> str:
    return f"{e7 / 1e7:.8f}"


def to_wpl(items: Sequence[MissionItem]) -> str:
    """Mission items -> QGC WPL 110 text (item 0 marked current, as ground stations write home)."""
    lines = [WPL_HEADER]
    for i, it in enumerate(items):
        current = 1 if i == 0 else 0
        lines.append("\t".join([str(i), str(current), str(it.frame), str(it.command), _num(it.param1), _num(it.param2),
                                _num(it.param3), _num(it.param4), _deg(it.x), _deg(it.y), _num(it.z),
                                str(it.autocontinue)]))
    return "\n".join(lines) + "\n"


def from_wpl(text: str, source: str = "waypoint file") -> list[MissionItem]:
    """QGC WPL 110 text -> mission items; raises :class:`MissionFileError` naming the bad line."""
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if not lines or not lines[0].strip().startswith("QGC WPL"):
        raise MissionFileError(f"{source}: not a QGC WPL file (first line must be 'QGC WPL 110')")
    version = lines[0].split()[-1]
    if version != "110":
        raise MissionFileError(f"{source}: QGC WPL version {version} is not supported (only 110)")
    items: list[MissionItem] = []
    for n, line in enumerate(lines[1:], start=2):
        f = line.split("\t") if "\t" in line else line.split()
        if len(f) != 12:
            raise MissionFileError(f"{source}: line {n} has {len(f)} fields, expected 12")
        try:
            seq, _cur, frame, cmd = (int(v) for v in f[:4])
            p = [float(v) for v in f[4:8]]
            lat, lon, alt = (float(v) for v in f[8:11])
            auto = int(f[11])
        except ValueError:
            raise MissionFileError(f"{source}: line {n} has a field that is not a number") from None
        if seq != len(items):
            raise MissionFileError(f"{source}: line {n} has index {seq}, expected {len(items)}")
        items.append(MissionItem(seq=seq, command=cmd, frame=frame, param1=p[0], param2=p[1], param3=p[2],
                                 param4=p[3], x=int(round(lat * 1e7)), y=int(round(lon * 1e7)), z=alt,
                                 autocontinue=auto))
    if not items:
        raise MissionFileError(f"{source}: no mission items")
    return items


def _json_num(v: float) -> float | None:
    return None if isinstance(v, float) and math.isnan(v) else v


def to_plan(items: Sequence[MissionItem], *, cruise_speed_m_s: float = 1.0) -> dict[str, Any]:
    """Mission items -> QGroundControl .plan dict (item 0 becomes plannedHomePosition)."""
    if not items:
        raise MissionFileError("cannot write a .plan without items")
    home = items[0]
    plan_items = []
    for it in items[1:]:
        plan_items.append({
            "type": "SimpleItem",
            "autoContinue": bool(it.autocontinue),
            "command": it.command,
            "doJumpId": it.seq,
            "frame": it.frame,
            "params": [_json_num(it.param1), _json_num(it.param2), _json_num(it.param3), _json_num(it.param4),
                       it.x / 1e7, it.y / 1e7, _json_num(it.z)],
            "AMSLAltAboveTerrain": None,
            "Altitude": _json_num(it.z),
            "AltitudeMode": 1,
        })
    return {
        "fileType": "Plan",
        "groundStation": "uw-companion",
        "version": 1,
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [], "version": 2},
        "mission": {
            "version": 2,
            "firmwareType": mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
            "vehicleType": mavlink.MAV_TYPE_SUBMARINE,
            "cruiseSpeed": cruise_speed_m_s,
            "hoverSpeed": cruise_speed_m_s,
            "globalPlanAltitudeMode": 1,
            "plannedHomePosition": [home.x / 1e7, home.y / 1e7, home.z],
            "items": plan_items,
        },
    }


def _float(v: Any, what: str, source: str) -> float:
    if v is None:
        return math.nan
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise MissionFileError(f"{source}: {what} must be a number, got {v!r}")
    return float(v)


def from_plan(data: dict[str, Any], source: str = "plan file") -> list[MissionItem]:
    """QGroundControl .plan dict -> mission items (home first). Only SimpleItem is supported."""
    if not isinstance(data, dict) or data.get("fileType") != "Plan":
        raise MissionFileError(f"{source}: not a QGroundControl plan (fileType must be 'Plan')")
    mission = data.get("mission")
    if not isinstance(mission, dict) or not isinstance(mission.get("items"), list):
        raise MissionFileError(f"{source}: missing mission.items")
    home = mission.get("plannedHomePosition")
    if not (isinstance(home, list) and len(home) == 3):
        raise MissionFileError(f"{source}: mission.plannedHomePosition must be [lat, lon, alt]")
    hl = [_float(v, "plannedHomePosition", source) for v in home]
    items = [MissionItem(seq=0, command=NAV_WAYPOINT, frame=FRAME_GLOBAL, x=int(round(hl[0] * 1e7)),
                         y=int(round(hl[1] * 1e7)), z=hl[2])]
    for i, raw in enumerate(mission["items"], start=1):
        if not isinstance(raw, dict) or raw.get("type") != "SimpleItem":
            raise MissionFileError(f"{source}: item {i} is not a SimpleItem (complex items are not supported)")
        params = raw.get("params")
        if not (isinstance(params, list) and len(params) == 7):
            raise MissionFileError(f"{source}: item {i} needs 7 params")
        p = [_float(v, f"item {i} param", source) for v in params]
        try:
            command, frame = int(raw["command"]), int(raw["frame"])
        except (KeyError, TypeError, ValueError):
            raise MissionFileError(f"{source}: item {i} needs integer 'command' and 'frame'") from None
        items.append(MissionItem(seq=i, command=command, frame=frame, param1=p[0], param2=p[1], param3=p[2],
                                 param4=p[3], x=int(round(p[4] * 1e7)), y=int(round(p[5] * 1e7)), z=p[6],
                                 autocontinue=int(bool(raw.get("autoContinue", True)))))
    return items


def write_wpl(path: str | Path, items: Sequence[MissionItem]) -> None:
    _write(path, to_wpl(items))


def write_plan(path: str | Path, items: Sequence[MissionItem], *, cruise_speed_m_s: float = 1.0) -> None:
    # allow_nan=False: NaN was already turned into null; anything else non-finite is a bug.
    _write(path, json.dumps(to_plan(items, cruise_speed_m_s=cruise_speed_m_s), indent=2, allow_nan=False) + "\n")


def read_wpl(path: str | Path) -> list[MissionItem]:
    return from_wpl(_read(path), str(path))


def read_plan(path: str | Path) -> list[MissionItem]:
    text = _read(path)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionFileError(f"{path}: not valid JSON: {exc}") from None
    return from_plan(data, str(path))


def _read(path: str | Path) -> str:
    try:
        return Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MissionFileError(f"file {path} not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionFileError(f"cannot read {path}: {exc}") from None


def _write(path: str | Path, text: str) -> None:
    p = Path(path)
    try:
        if p.parent and not p.parent.exists():
            p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise MissionFileError(f"cannot write {p}: {exc.strerror or exc}") from None


def export_mission(plan: Any, *, mission: str | Path | None, waypoints_file: str | Path | None = None,
                   plan_file: str | Path | None = None) -> list[MissionItem]:
    """Write a planned ``WaypointPlan`` as QGC WPL 110 and/or .plan, with the mission's cruise
    speed and acceptance radius (``companion plan MISSION --export-waypoints F --export-plan F``)."""
    from companion.mission.items import items_for_mission
    from companion.mission.spec import load_mission

    if mission is None:
        raise MissionFileError("--export-waypoints/--export-plan need a MISSION file (its [origin] gives lat/lon)")
    spec = load_mission(mission)
    items = items_for_mission(plan, spec)
    if waypoints_file:
        write_wpl(waypoints_file, items)
    if plan_file:
        write_plan(plan_file, items, cruise_speed_m_s=spec.cruise_speed_m_s)
    return items
