"""What is in a log, as a JSON-able dict: the data behind ``companion log info``."""

from __future__ import annotations

from datetime import datetime, timezone
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.recording.reader import LogReader, vehicle_mission, vehicle_params
from companion.recording.schemas import enum_names

WARNING_SEVERITY = mavlink.MAV_SEVERITY_WARNING
LINK_COUNTERS_TOPIC = "/companion/link_counters"  # companion.mavlink.router.COUNTERS_TOPIC


def _iso(t_ns: int) -> str:
    return datetime.fromtimestamp(t_ns / 1e9, tz=timezone.utc).isoformat(timespec="milliseconds")


def summarize(log: LogReader) -> dict[str, Any]:
    """Duration, channels (count, rate), vehicle, modes seen, mission, parameters and errors."""
    duration = log.duration_s
    channels = [
        {"topic": c.topic, "schema": c.schema_name, "encoding": c.encoding, "count": c.count,
         "rate_hz": round(c.count / duration, 3) if duration > 0 else None}
        for c in sorted(log.channels().values(), key=lambda c: c.topic)
    ]
    vehicle: dict[str, Any] | None = None
    components: dict[str, dict[str, Any]] = {}
    modes: list[dict[str, Any]] = []
    last_mode: tuple[str, bool] | None = None
    errors: list[dict[str, Any]] = []
    severities = enum_names("MAV_SEVERITY")
    for t, name, d in log.mavlink_messages(["HEARTBEAT", "STATUSTEXT"], direction=None):
        meta = d.get("_meta", {})
        if name == "STATUSTEXT":
            if meta.get("direction") == "in" and d.get("severity", 7) <= WARNING_SEVERITY:
                errors.append({"time_s": round((t - log.start_ns) / 1e9, 3), "source": f"{meta.get('sysid')}/{meta.get('compid')}",
                               "severity": severities.get(d["severity"], str(d["severity"])), "text": d.get("text", "")})
            continue
        key = f"{meta.get('sysid')}/{meta.get('compid')}"
        if key not in components:
            components[key] = {"sysid": meta.get("sysid"), "compid": meta.get("compid"),
                               "type": d.get("type_enum"), "autopilot": d.get("autopilot_enum")}
        if d.get("autopilot") == mavlink.MAV_AUTOPILOT_INVALID:
            continue
        if vehicle is None:
            vehicle = dict(components[key])
        elif (vehicle["sysid"], vehicle["compid"]) != (meta.get("sysid"), meta.get("compid")):
            continue
        if d.get("type") == mavlink.MAV_TYPE_SUBMARINE:
            mode = mavutil.mode_mapping_sub.get(d.get("custom_mode"), f"MODE({d.get('custom_mode')})")
        else:
            mode = mavutil.mode_string_v10(_Heartbeat(d))
        armed = bool(d.get("base_mode", 0) & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        if (mode, armed) != last_mode:
            modes.append({"time_s": round((t - log.start_ns) / 1e9, 3), "mode": mode, "armed": armed})
            last_mode = (mode, armed)
    # The emulator may run faster than real time (`companion demo`'s speed-up): rates per vehicle
    # second are the ones to compare with the autopilot's stream rates (SR0_*, SET_MESSAGE_INTERVAL).
    clock = _vehicle_clock(log, vehicle)
    vehicle_s, speedup = (clock[0], clock[0] / clock[1]) if clock else (None, None)
    for c in channels:
        c["vehicle_rate_hz"] = round(c["count"] / vehicle_s, 3) if vehicle_s else None
    mission = vehicle_mission(log)
    nav = [it for it in mission if it["command"] == mavlink.MAV_CMD_NAV_WAYPOINT]
    params = vehicle_params(log)
    links = None
    for m in log.iter_messages([LINK_COUNTERS_TOPIC]):
        links = m.json()  # the last record: the counters at shutdown
    return {
        "file": str(log.path),
        "complete": log.complete,
        "damage": log.damage,
        "size_bytes": log.path.stat().st_size,
        "start_utc": _iso(log.start_ns) if log.message_count else None,
        "duration_s": round(duration, 3),
        "vehicle_time_s": None if vehicle_s is None else round(vehicle_s, 3),
        "speedup": None if speedup is None else round(speedup, 3),
        "messages": log.message_count,
        "channels": channels,
        "vehicle": vehicle,
        "components": list(components.values()),
        "modes": modes,
        "modes_seen": sorted({m["mode"] for m in modes}),
        "mission": {"items": len(mission), "waypoints": len(nav),
                    "first": _latlon(nav[0]) if nav else None, "last": _latlon(nav[-1]) if nav else None},
        "parameters": len(params),
        "errors": errors,
        "links": links,
    }


def _vehicle_clock(log: LogReader, vehicle: dict[str, Any] | None) -> tuple[float, float] | None:
    """(vehicle seconds, wall-clock seconds) over which the vehicle's ATTITUDE was logged.

    Vehicle time is the autopilot's ``time_boot_ms``; their ratio is about 1 for a real vehicle and
    the speed-up for an emulator run faster than real time. None without a vehicle, with under a
    second of ATTITUDE frames, or across a reboot (the boot clock went backwards).
    """
    if vehicle is None:
        return None
    first = last = None  # (log time ns, boot ms)
    for t, _, d in log.mavlink_messages(["ATTITUDE"], direction="in"):
        meta = d.get("_meta", {})
        boot_ms = d.get("time_boot_ms")
        if (meta.get("sysid"), meta.get("compid")) != (vehicle["sysid"], vehicle["compid"]) or not isinstance(boot_ms, int):
            continue
        if first is None:
            first = (t, boot_ms)
        last = (t, boot_ms)
    if first is None or last is None or last[0] - first[0] < 1_000_000_000 or last[1] <= first[1]:
        return None
    return (last[1] - first[1]) / 1e3, (last[0] - first[0]) / 1e9


def _latlon(item: dict[str, Any]) -> dict[str, float]:
    return {"lat": item["x"] / 1e7, "lon": item["y"] / 1e7, "alt_m": item["z"]}


class _Heartbeat:
    """Adapter so pymavlink's mode_string_v10 can read a JSON heartbeat."""

    def __init__(self, d: dict[str, Any]) -> None:
        self.__dict__.update({k: v for k, v in d.items() if not k.startswith("_")})

    def get_type(self) -> str:
        return "HEARTBEAT"


def format_summary(info: dict[str, Any]) -> str:
    """Human-readable text of :func:`summarize`'s dict."""
    lines = [f"file:      {info['file']} ({info['size_bytes']} bytes)"
             + ("" if info["complete"] else f"  [no footer: {info['damage']}; read up to there]" if info["damage"]
                else "  [no footer: recovered]"),
             f"start:     {info['start_utc']}", f"duration:  {info['duration_s']:.3f} s (wall clock)"
             + (f"; the vehicle was heard for {info['vehicle_time_s']:.3f} s of vehicle time "
                f"({info['speedup']:.2f}x wall clock)" if info.get("speedup") else ""),
             f"messages:  {info['messages']}"]
    v = info["vehicle"]
    if v:
        lines.append(f"vehicle:   system {v['sysid']} component {v['compid']}, {v['type']}, {v['autopilot']}")
    else:
        lines.append("vehicle:   none seen (no autopilot HEARTBEAT)")
    others = [c for c in info["components"] if not v or (c["sysid"], c["compid"]) != (v["sysid"], v["compid"])]
    for c in others:
        lines.append(f"           also {c['sysid']}/{c['compid']} {c['type']} ({c['autopilot']})")
    if info["modes"]:
        lines.append("modes:     " + ", ".join(f"{m['mode']}{' (armed)' if m['armed'] else ''} @{m['time_s']:.1f}s"
                                               for m in info["modes"][:20])
                     + (" ..." if len(info["modes"]) > 20 else ""))
    m = info["mission"]
    lines.append(f"mission:   {m['items']} items, {m['waypoints']} waypoints"
                 + (f", first {m['first']['lat']:.7f},{m['first']['lon']:.7f} last {m['last']['lat']:.7f},"
                    f"{m['last']['lon']:.7f}" if m["first"] else ""))
    lines.append(f"params:    {info['parameters']}")
    lines.append(f"errors:    {len(info['errors'])}")
    for e in info["errors"][:20]:
        lines.append(f"  {e['time_s']:9.3f} s  {e['source']}  {e['severity']}: {e['text']}")
    if info.get("links"):
        from companion.mavlink.router import format_counters

        lines.append("links:")
        lines.extend("  " + line for line in format_counters(info["links"]))
    vehicle_rates = bool(info.get("speedup"))
    width = max((len(c["topic"]) for c in info["channels"]), default=10)
    lines.append("channels:  " + ("count, rate per wall-clock second of the log, rate per vehicle second, schema" if vehicle_rates
                                  else "count, rate per wall-clock second of the log, schema"))
    for c in info["channels"]:
        rate = f"{c['rate_hz']:9.2f} Hz" if c["rate_hz"] is not None else "        - "
        if vehicle_rates:
            rate += f"  {c['vehicle_rate_hz']:9.2f} Hz" if c.get("vehicle_rate_hz") is not None else "          - "
        lines.append(f"  {c['topic']:<{width}}  {c['count']:8d}  {rate}  {c['schema'] or c['encoding']}")
    return "\n".join(lines)
