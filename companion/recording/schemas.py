"""JSON Schemas for the MCAP channels: one per MAVLink message type, plus Foxglove well-known ones.

MAVLink schemas are generated from pymavlink's ardupilotmega (MAVLink 2) definitions: field types,
units (in each field's description), enum names and a ``_meta`` block (link, direction, ids,
sequence number). Enum names are kept twice: in the schema, as Foxglove's own schemas declare enums
(``"title": <enum>`` and ``"oneOf": [{"const": value, "title": name}, ...]``, which Foxglove turns
into named constants shown beside the value), and in the message, as an extra ``<field>_enum``
string (as the Foxglove MAVLink bridge does). Bitmask fields (e.g. HEARTBEAT base_mode) list their
bits in the description instead (a oneOf cannot name combinations); their ``_enum`` string joins
the set flags with ``|``. A value the dialect does not name (a newer MAV_CMD, say) is stored as
it is, without ``_enum``; such a message then does not match its field's ``oneOf``.

JSON encoding rules (the recorder follows them, Foxglove reads JSON in JavaScript):
- float fields: NaN and +-inf become ``null``;
- 64-bit integers whose magnitude exceeds 2**53 are written as decimal strings (JavaScript numbers
  would silently round them); smaller ones stay numbers;
- char arrays are strings; other arrays are JSON arrays; ``<field>_enum`` is left out when the
  value has no name in its enum.

Schema shape: Foxglove's JSON Schema reader (``parseJsonSchema`` in its mcap-support package)
accepts only one string ``type`` per property (boolean, string, number, integer, object with
``properties``, array with typed ``items``; no arrays of arrays, no ``["number", "null"]``). Every
schema here keeps to that, so a number field that may hold ``null`` (NaN) is declared ``number``
and an int64 field that may hold a decimal string is declared ``integer``, both said in the
field's description. :func:`check_foxglove_compatible` checks a schema against those rules.
"""

from __future__ import annotations

import functools
import json
import sys
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

JSON_SCHEMA_DRAFT = "https://json-schema.org/draft/2020-12/schema"

_INT_RANGES = {
    "int8_t": (-(2**7), 2**7 - 1),
    "uint8_t": (0, 2**8 - 1),
    "int16_t": (-(2**15), 2**15 - 1),
    "uint16_t": (0, 2**16 - 1),
    "int32_t": (-(2**31), 2**31 - 1),
    "uint32_t": (0, 2**32 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
    "uint64_t": (0, 2**64 - 1),
}
FLOAT_TYPES = frozenset({"float", "double"})
INT64_TYPES = frozenset({"int64_t", "uint64_t"})

META_SCHEMA: dict[str, Any] = {
    "type": "object",
    "description": "Where and how the frame was seen (not part of the MAVLink payload).",
    "properties": {
        "link": {"type": "string", "description": "companion link name (e.g. master, gcs)"},
        "direction": {"type": "string", "enum": ["in", "out"],
                      "description": "in: received on the link, out: sent on it"},
        "sysid": {"type": "integer"},
        "compid": {"type": "integer"},
        "msgid": {"type": "integer"},
        "seq": {"type": "integer", "description": "MAVLink packet sequence number"},
    },
}


@functools.cache
def enum_names(enum: str, dialect: str = mavlink.__name__) -> dict[int, str]:
    """Value -> entry name of a MAVLink enum (without the generated ``*_ENUM_END`` entry).

    ``dialect`` is the pymavlink module name the message class comes from (its ``__module__``).
    """
    module = sys.modules.get(dialect, mavlink)
    entries = getattr(module, "enums", mavlink.enums).get(enum, {})
    return {int(v): e.name for v, e in entries.items() if not e.name.endswith("_ENUM_END")}


def enum_one_of(enum: str, lo: int | None = None, hi: int | None = None,
                dialect: str = mavlink.__name__) -> list[dict[str, Any]]:
    """``oneOf`` alternatives naming a MAVLink enum's values (within ``lo``..``hi``, the field's range),
    as Foxglove's JSON schemas declare enums: ``{"const": value, "title": name}``."""
    return [{"const": v, "title": name} for v, name in sorted(enum_names(enum, dialect).items())
            if (lo is None or v >= lo) and (hi is None or v <= hi)]


def enum_integer(enum: str, description: str = "") -> dict[str, Any]:
    """An integer property holding a value of MAVLink enum ``enum``, its names declared."""
    prop: dict[str, Any] = {"type": "integer", "title": enum, "oneOf": enum_one_of(enum)}
    if description:
        prop["description"] = description
    return prop


def _field_schema(ftype: str, array_len: int, unit: str, enum: str, display: str,
                  dialect: str = mavlink.__name__) -> dict[str, Any]:
    notes = []
    if unit:
        notes.append(f"unit: {unit}")
    bitmask = bool(enum) and display == "bitmask"
    if enum:
        notes.append(f"enum: {enum}" + (" (bitmask)" if bitmask else ""))
    notes.append(f"MAVLink type: {ftype}" + (f"[{array_len}]" if array_len else ""))
    if bitmask:
        bits = ", ".join(f"{v} {name}" for v, name in sorted(enum_names(enum, dialect).items()))
        notes.append(f"bits: {bits}")
    description = "; ".join(notes)
    if ftype == "char":
        return {"type": "string", "description": description}
    if ftype in FLOAT_TYPES:
        item: dict[str, Any] = {"type": "number"}
        description += "; null for NaN/inf"
    elif ftype in INT64_TYPES:
        item = {"type": "integer"}
        description += "; a decimal string when |value| > 2**53"
    else:
        lo, hi = _INT_RANGES[ftype]
        item = {"type": "integer", "minimum": lo, "maximum": hi}
        if enum and not bitmask and not array_len:
            alternatives = enum_one_of(enum, lo, hi, dialect)
            if alternatives:  # an empty oneOf would match nothing
                item.update(title=enum, oneOf=alternatives)
    if array_len:
        return {"type": "array", "items": item, "maxItems": array_len, "description": description}
    return {**item, "description": description}


@functools.cache
def message_schema(msg_cls: type) -> dict[str, Any]:
    """JSON Schema (dict) of one pymavlink message class (e.g. ``MAVLink_heartbeat_message``)."""
    lengths = dict(zip(msg_cls.ordered_fieldnames, msg_cls.array_lengths))
    units = msg_cls.fieldunits_by_name
    enums = msg_cls.fieldenums_by_name
    displays = msg_cls.fielddisplays_by_name
    props: dict[str, Any] = {}
    for name, ftype in zip(msg_cls.fieldnames, msg_cls.fieldtypes):
        props[name] = _field_schema(ftype, lengths.get(name, 0), units.get(name, ""), enums.get(name, ""),
                                    displays.get(name, ""), msg_cls.__module__)
        if name in enums:
            props[f"{name}_enum"] = {
                "type": "string",
                "description": f"name of {name} in {enums[name]}"
                + (" ('|'-joined flags)" if displays.get(name) == "bitmask" else " (absent if it has no name)"),
            }
    props["_meta"] = META_SCHEMA
    return {
        "$schema": JSON_SCHEMA_DRAFT,
        "title": f"mavlink.{msg_cls.msgname}",
        "description": f"MAVLink message {msg_cls.msgname} (id {msg_cls.id}), ardupilotmega dialect",
        "type": "object",
        "properties": props,
        "required": list(msg_cls.fieldnames),
    }


@functools.cache
def message_schema_bytes(msg_cls: type) -> bytes:
    return json.dumps(message_schema(msg_cls), separators=(",", ":")).encode()


# --- Foxglove well-known schemas (JSON encoding), trimmed to the fields we write ---------------
_TIME = {"type": "object", "properties": {"sec": {"type": "integer", "minimum": 0},
                                          "nsec": {"type": "integer", "minimum": 0}}}
_VEC3 = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
_QUAT = {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}
_POSE = {"type": "object", "properties": {"position": _VEC3, "orientation": _QUAT}}
_COLOR = {"type": "object", "properties": {k: {"type": "number"} for k in "rgba"}}


_NUMBER: dict[str, Any] = {"type": "number"}
_INTEGER: dict[str, Any] = {"type": "integer"}
_STRING: dict[str, Any] = {"type": "string"}
_BOOL: dict[str, Any] = {"type": "boolean"}


def _array(items: dict[str, Any]) -> dict[str, Any]:
    return {"type": "array", "items": items}


def _objects(**properties: dict[str, Any]) -> dict[str, Any]:
    """An array of objects with these properties (Foxglove primitives, key/value pairs)."""
    return _array({"type": "object", "properties": properties})


def _fox_enum(title: str, *names: str) -> dict[str, Any]:
    """A Foxglove enum field (values 0, 1, ... in order), declared as Foxglove's own schemas do."""
    return {"type": "integer", "title": f"foxglove.{title}",
            "oneOf": [{"const": i, "title": name} for i, name in enumerate(names)]}


def _fox(name: str, props: dict[str, Any], description: str) -> dict[str, Any]:
    return {"$schema": JSON_SCHEMA_DRAFT, "title": f"foxglove.{name}", "description": description,
            "type": "object", "properties": props}


FOXGLOVE_SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.LocationFix": _fox("LocationFix", {
        "timestamp": _TIME, "frame_id": {"type": "string"},
        "latitude": {"type": "number", "description": "degrees"},
        "longitude": {"type": "number", "description": "degrees"},
        "altitude": {"type": "number", "description": "metres above the WGS-84 ellipsoid / MSL"},
        "position_covariance": {"type": "array", "items": {"type": "number"}, "minItems": 9, "maxItems": 9},
        "position_covariance_type": _fox_enum("PositionCovarianceType", "UNKNOWN", "APPROXIMATED",
                                              "DIAGONAL_KNOWN", "KNOWN"),
    }, "A navigation satellite fix for any Global Navigation Satellite System"),
    "foxglove.PoseInFrame": _fox("PoseInFrame", {
        "timestamp": _TIME, "frame_id": {"type": "string"}, "pose": _POSE,
    }, "A timestamped pose for an object or reference frame in 3D space"),
    "foxglove.FrameTransform": _fox("FrameTransform", {
        "timestamp": _TIME, "parent_frame_id": {"type": "string"}, "child_frame_id": {"type": "string"},
        "translation": _VEC3, "rotation": _QUAT,
    }, "A transform between two reference frames in 3D space"),
    "foxglove.Log": _fox("Log", {
        "timestamp": _TIME,
        "level": _fox_enum("LogLevel", "UNKNOWN", "DEBUG", "INFO", "WARNING", "ERROR", "FATAL"),
        "message": {"type": "string"}, "name": {"type": "string"}, "file": {"type": "string"},
        "line": {"type": "integer", "minimum": 0},
    }, "A log message"),
    "foxglove.Grid": _fox("Grid", {
        "timestamp": _TIME, "frame_id": {"type": "string"}, "pose": _POSE,
        "column_count": {"type": "integer", "minimum": 0},
        "cell_size": {"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}}},
        "row_stride": {"type": "integer", "minimum": 0}, "cell_stride": {"type": "integer", "minimum": 0},
        "fields": {"type": "array", "items": {"type": "object", "properties": {
            "name": {"type": "string"}, "offset": {"type": "integer"},
            "type": _fox_enum("NumericType", "UNKNOWN", "UINT8", "INT8", "UINT16", "INT16", "UINT32", "INT32",
                              "FLOAT32", "FLOAT64")}}},
        "data": {"type": "string", "contentEncoding": "base64"},
    }, "A 2D grid of data"),
    "foxglove.SceneUpdate": _fox("SceneUpdate", {
        "deletions": {"type": "array", "items": {"type": "object", "properties": {
            "timestamp": _TIME, "type": _fox_enum("SceneEntityDeletionType", "MATCHING_ID", "ALL"),
            "id": {"type": "string"}}}},
        "entities": {"type": "array", "items": {"type": "object", "properties": {
            "timestamp": _TIME, "frame_id": {"type": "string"}, "id": {"type": "string"},
            "lifetime": _TIME, "frame_locked": {"type": "boolean"},
            "cubes": _objects(pose=_POSE, size=_VEC3, color=_COLOR),
            "spheres": _objects(pose=_POSE, size=_VEC3, color=_COLOR),
            "lines": _objects(type=_fox_enum("LineType", "LINE_STRIP", "LINE_LOOP", "LINE_LIST"), pose=_POSE,
                              thickness=_NUMBER, scale_invariant=_BOOL, points=_array(_VEC3), color=_COLOR,
                              colors=_array(_COLOR), indices=_array(_INTEGER)),
            "metadata": _objects(key=_STRING, value=_STRING),
            "arrows": _objects(pose=_POSE, shaft_length=_NUMBER, shaft_diameter=_NUMBER, head_length=_NUMBER,
                               head_diameter=_NUMBER, color=_COLOR),
            "cylinders": _objects(pose=_POSE, size=_VEC3, bottom_scale=_NUMBER, top_scale=_NUMBER, color=_COLOR),
            "triangles": _objects(pose=_POSE, points=_array(_VEC3), color=_COLOR, colors=_array(_COLOR),
                                  indices=_array(_INTEGER)),
            "texts": _objects(pose=_POSE, billboard=_BOOL, font_size=_NUMBER, scale_invariant=_BOOL, color=_COLOR,
                              text=_STRING),
            "models": _objects(pose=_POSE, scale=_VEC3, color=_COLOR, override_color=_BOOL, url=_STRING,
                               media_type=_STRING, data={"type": "string", "contentEncoding": "base64"}),
        }}},
    }, "An update to the entities displayed in a 3D scene"),
    "foxglove.PointCloud": _fox("PointCloud", {
        "timestamp": _TIME, "frame_id": {"type": "string"}, "pose": _POSE,
        "point_stride": {"type": "integer", "minimum": 0},
        "fields": {"type": "array", "items": {"type": "object", "properties": {
            "name": {"type": "string"}, "offset": {"type": "integer"},
            "type": _fox_enum("NumericType", "UNKNOWN", "UINT8", "INT8", "UINT16", "INT16", "UINT32", "INT32",
                              "FLOAT32", "FLOAT64")}}},
        "data": {"type": "string", "contentEncoding": "base64"},
    }, "A collection of N-dimensional points, which may contain additional fields with information like normals, "
       "intensity, etc."),
}


def generic_schema(title: str, description: str = "", properties: dict[str, Any] | None = None) -> dict[str, Any]:
    """An object schema for our own channels (planner, control, params, mission, truth). Every field
    the channel's messages hold is listed in ``properties`` (``tests/test_recording_schemas.py``
    walks a real run's logs for any that is not); objects keyed by names (parameters, links) are
    :func:`free_object` maps."""
    schema: dict[str, Any] = {"$schema": JSON_SCHEMA_DRAFT, "title": title, "type": "object",
                              "properties": dict(properties or {})}
    if description:
        schema["description"] = description
    return schema


def free_object(description: str = "", values: dict[str, Any] | None = None) -> dict[str, Any]:
    """A property holding an object keyed by names (a map): ``properties`` is empty, each value
    matches ``values`` (``additionalProperties``; Foxglove shows such maps in Raw Messages)."""
    out: dict[str, Any] = {"type": "object", "properties": {}, "additionalProperties": values or {}}
    if description:
        out["description"] = description
    return out


# --- the companion's own channels ------------------------------------------------------------
_NUM = {"type": "number", "description": "null when undefined (NaN)"}
CONTROL_SCHEMA = generic_schema("companion.ControlState", "one controller step of one axis", {
    "axis": {"type": "string"}, "reference": _NUM, "measurement": _NUM,
    "error": {"type": "number", "description": "reference - measurement"},
    "eso": {"type": "array", "items": {"type": "number"}, "description": "ESO estimates z1, z2, z3, ..."},
    "output": _NUM,
    "tracked_reference": {**_NUM, "description": "the shaped reference the law tracks"},
    "disturbance": {**_NUM, "description": "disturbance estimate (ESO z3, axis units / s^2; 0 for a PID)"},
    "disturbance_effort": {**_NUM, "description": "-z3 / b0: the effort spent against the disturbance"},
    "raw_output": {**_NUM, "description": "effort before the output limit"},
    "saturated": {"type": "boolean", "description": "the output was at its limit"},
    "b0": {**_NUM, "description": "the input gain in use (scheduled)"}})
_NED_POINT = {"type": "object", "properties": {"north_m": {"type": "number"}, "east_m": {"type": "number"},
                                               "down_m": {"type": "number"}}}
PLANNER_SCHEMA = generic_schema("companion.PlannerResult", "a planner run", {
    "algorithm": {"type": "string"},
    "path": {"type": "array", "description": "cells, row 0 = the map's northern row",
             "items": {"type": "object", "properties": {"row": {"type": "integer"}, "col": {"type": "integer"}}}},
    "path_ned": {"type": "array", "items": _NED_POINT, "description": "path cell centres, local NED"},
    "waypoints_ned": {"type": "array", "items": _NED_POINT, "description": "waypoints, local NED"},
    "metrics": {"type": "object", "description": "planner figures", "properties": {
        "success": {"type": "boolean"}, "message": {"type": "string", "description": "why it failed, or empty"},
        "length": {"type": "number", "description": "path length, cells"},
        "runtime_s": {"type": "number", "description": "planner run time, s"},
        "compile_s": {"type": "number", "description": "first run on a cold cache: kernel compile, s (not in runtime_s)"},
        "lost_ants": {"type": "integer", "description": "ants that found no way (ant planners)"},
        "convergence_iteration": {"type": "integer", "description": "iteration of the best path (ant planners)"},
        "min_clearance_m": {"type": "number", "description": "waypoint line centre to obstacles, m"},
        "min_hull_gap_m": {"type": "number", "description": "hull to obstacles along the waypoint line, m"},
        "close_passes": {"type": "integer", "description": "places below the danger gap"},
        "turns": {"type": "integer", "description": "turns of the waypoint line"},
        "waypoint_length_m": {"type": "number", "description": "waypoint line length, m"}}},
    "origin": {"type": "object", "description": "WGS-84 position of the map's south-west corner (NED origin)",
               "properties": {"lat_deg": {"type": "number"}, "lon_deg": {"type": "number"},
                              "alt_m": {"type": "number"}}},
    "convergence": {"type": "array", "items": {"type": "number"},
                    "description": "best path length (cells) after each iteration; null before one is found"}})
_MISSION_ITEM = {"type": "object", "properties": {
    **{k: {"type": "integer"} for k in ("seq", "current", "autocontinue", "x", "y", "target_system",
                                        "target_component")},
    "frame": enum_integer("MAV_FRAME"), "command": enum_integer("MAV_CMD"),
    "mission_type": enum_integer("MAV_MISSION_TYPE"),
    **{k: {"type": "number", "description": "null for NaN"} for k in ("param1", "param2", "param3", "param4", "z")}}}
MISSION_SCHEMA = generic_schema("companion.Mission", "mission items (MISSION_ITEM_INT fields)", {
    "mission_type": enum_integer("MAV_MISSION_TYPE"), "items": {"type": "array", "items": _MISSION_ITEM}})

PARAMS_SCHEMA = generic_schema("companion.ParameterSet", "vehicle parameters", {
    "params": free_object("name -> value (null for NaN)", {"type": "number"}),
    "types": free_object("name -> MAV_PARAM_TYPE", enum_integer("MAV_PARAM_TYPE"))})

LINK_COUNTERS: dict[str, Any] = {"type": "object", "description": "what one link saw", "properties": {
    "frames_in": _INTEGER, "frames_out": _INTEGER,
    "bad_crc": {"type": "integer", "description": "garbage, truncated frames, bad CRC or length"},
    "bad_signature": {"type": "integer", "description": "refused by the signing check"},
    "send_errors": _INTEGER,
    "lost": {"type": "integer", "description": "frames missing from sequence gaps"},
    "peers_refused": {"type": "integer", "description": "frames from a new sender while the link was full"},
    "peers_expired": {"type": "integer", "description": "learned peers forgotten after a silence"},
    "datagrams_cut": {"type": "integer", "description": "datagrams whose frames beyond the per-datagram limit were dropped"},
    "lost_by_source": free_object('"sysid/compid" -> frames lost', _INTEGER)}}
"""One link's counters (``companion.mavlink.link.LinkCounters``; the emulator's link has the same)."""

LINK_COUNTERS_SCHEMA = generic_schema("companion.LinkCounters", "the router's link counters", {
    "links": free_object("link name -> its counters", LINK_COUNTERS),
    "forwarded": {"type": "integer", "description": "frames forwarded between links"},
    "dropped": {"type": "integer", "description": "frames not forwarded (no route)"},
    "refused_commands": {"type": "integer", "description": "commands refused from systems other than the GCS"}})

COMPANION_SCHEMAS: dict[str, dict[str, Any]] = {s["title"]: s for s in (
    CONTROL_SCHEMA, PLANNER_SCHEMA, MISSION_SCHEMA, PARAMS_SCHEMA, LINK_COUNTERS_SCHEMA)}
"""The companion's own schemas by name (the recorder uses them when a caller gives only the name)."""


_SCALARS = ("boolean", "string", "number", "integer")


def check_foxglove_compatible(schema: dict[str, Any], path: str = "") -> list[str]:
    """Problems that would make Foxglove's JSON Schema reader reject ``schema`` (empty: none)."""
    problems: list[str] = []
    if schema.get("type") != "object" or not isinstance(schema.get("properties"), dict):
        return [f"{path or '<root>'}: needs type object with properties"]
    for name, prop in schema["properties"].items():
        where = f"{path}.{name}" if path else name
        ptype = prop.get("type")
        if "oneOf" in prop:  # Foxglove's enums: every alternative a numeric const (named by its title)
            one_of = prop["oneOf"]
            if not (isinstance(one_of, list) and one_of and all(
                    isinstance(a.get("const"), (int, float)) and not isinstance(a.get("const"), bool)
                    and isinstance(a.get("title"), str) for a in one_of)):
                problems.append(f"{where}: oneOf alternatives must be numeric consts with a title")
        elif ptype in _SCALARS:
            if ptype == "string" and prop.get("contentEncoding") not in (None, "base64"):
                problems.append(f"{where}: unsupported contentEncoding")
        elif ptype == "object":
            problems += check_foxglove_compatible(prop, where)
        elif ptype == "array":
            items = prop.get("items") or {}
            itype = items.get("type")
            if itype == "object":
                problems += check_foxglove_compatible(items, where + "[]")
            elif itype not in _SCALARS or items.get("contentEncoding") is not None:
                problems.append(f"{where}: array items must be one of {_SCALARS} or object, got {itype!r}")
        else:
            problems.append(f"{where}: type must be one string of {_SCALARS + ('object', 'array')}, got {ptype!r}")
    return problems


SONAR_PING_SCHEMA = generic_schema("companion.SonarPing", "one Ping360 ping as the companion placed it", {
    "time_s": {"type": "number", "description": "companion clock, s"},
    "angle_grad": {"type": "integer", "description": "head angle, gradians (0 = the bow, clockwise)"},
    "bin_m": {"type": "number", "description": "range per sample, m"},
    "gain_setting": {"type": "integer"},
    "samples": {"type": "string", "contentEncoding": "base64", "description": "u8 intensities, nearest first"},
    "pose": {"type": "object", "properties": {k: {"type": "number"} for k in ("north_m", "east_m", "depth_m",
                                                                              "yaw_rad")}},
})
