"""Checking logged messages against their stored JSON Schemas, strictly: every field declared."""

from __future__ import annotations

import copy
from typing import Any

import pytest


def strict(schema: dict[str, Any]) -> dict[str, Any]:
    """``schema`` with ``additionalProperties: false`` on every object that does not say what its
    other keys hold, so a message field the schema does not declare fails validation."""
    out = copy.deepcopy(schema)

    def visit(node: Any) -> None:
        if not isinstance(node, dict):
            return
        one_of = node.get("oneOf")
        if one_of and all(set(alt) <= {"const", "title", "description"} for alt in one_of):
            # Distinct consts: exactly one matches iff the value is one of them, which ``enum``
            # checks without validating ~300 sub-schemas per value (MAV_CMD).
            consts = [alt["const"] for alt in one_of]
            assert len(set(consts)) == len(consts), "oneOf consts must be distinct"
            node["enum"] = consts
            del node["oneOf"]
        if node.get("type") == "object":
            node.setdefault("additionalProperties", False)
            for prop in node.get("properties", {}).values():
                visit(prop)
            visit(node["additionalProperties"])
        elif node.get("type") == "array":
            visit(node.get("items"))

    visit(out)
    return out


def validator(schema: dict[str, Any]) -> Any:
    """A strict Draft 2020-12 validator of ``schema`` with our two documented JSON conventions: a
    ``number`` may be null (NaN) and an ``integer`` may be a decimal string (64-bit values beyond 2**53)."""
    jsonschema = pytest.importorskip("jsonschema", reason="jsonschema (extra 'test') not installed")
    base = jsonschema.Draft202012Validator
    base.check_schema(schema)
    checker = base.TYPE_CHECKER.redefine_many({
        "number": lambda c, v: v is None or base.TYPE_CHECKER.is_type(v, "number"),
        "integer": lambda c, v: (isinstance(v, str) and v.lstrip("-").isdigit())
        or base.TYPE_CHECKER.is_type(v, "integer"),
    })
    return jsonschema.validators.extend(base, type_checker=checker)(strict(schema))
