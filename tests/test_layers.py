"""The layers of the code base (README "Layout"), checked by walking every import with ``ast``.

Three packages. The vehicle package (``companion``) runs on the vehicle and never imports the
emulator or the lab. The emulator (``sitl``) is a stand-in autopilot: it uses only the *shared
layer* of the companion (``SHARED_LAYER``: the error root, the command-line validators, the numba
shim, mission and map files, the log format's Foxglove messages and JSON Schemas, the MAVLink
transport with signing and its key/state files). It has its own frames and geodesy
(``sitl.geodesy``), cross-checked here against the companion's. The lab (``lab``: the demo, the
benchmarks, the campaign, the test tools, the emulator launcher) is the only package that knows
both sides, and nothing imports it. Inside the companion, the pure core (planning, mavlink)
imports nothing of ours but the error root. docs/design.md says the same for a reader.

Inside the emulator's autopilot (``sitl.autopilot``), MAVLink is the interface layer's alone: the
core (the Autopilot, its modes, mission commands, controllers) builds and decodes no messages and
imports neither pymavlink nor the interface layer; the MAVLink enum numbers it stores missions
in come through ``sitl.autopilot.mav_numbers``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from companion.planning import geo
from sitl import geodesy

REPO = Path(__file__).resolve().parents[1]

#: The shared layer: what both programs (the companion and the emulator) use, and all the emulator
#: may import of the companion: the error root, the file formats (mission and map files, the log
#: format's Foxglove messages, JSON Schemas and file names) and the MAVLink transport (one link
#: interface with parsing, counters, sequence numbers and signing; the signing key/state files).
SHARED_LAYER = ("companion.errors", "companion.argtypes", "companion.planning.jit",
                "companion.mission.spec", "companion.mission.world", "companion.planning.grid",
                "companion.recording.foxglove", "companion.recording.schemas", "companion.recording.naming",
                "companion.mavlink.link", "companion.mavlink.signing", "companion.mavlink.signing_args")
SITL_MAY_USE = SHARED_LAYER
#: The lab: the one package that knows both sides (benchmarks, campaign, test tools, the emulator
#: launcher, the demo). Nothing in the companion or the emulator imports it.
LAB = ("lab",)
#: Companion package -> the companion packages it may import (errors is always allowed; a
#: package not listed may import any companion module but the command line).
COMPANION_MAY_USE = {
    "companion.planning": (),
    "companion.mavlink": (),
    "companion.argtypes": (),
    "companion.mission": ("companion.planning", "companion.mavlink"),
    "companion.recording": ("companion.planning.geo", "companion.mavlink", "companion.recording", "companion"),
}
#: The MAVLink side of the emulator's autopilot: the only sitl.autopilot modules that build or decode messages.
AUTOPILOT_INTERFACE = ("sitl.autopilot.interface", "sitl.autopilot.commands", "sitl.autopilot.setpoints",
                       "sitl.autopilot.telemetry", "sitl.autopilot.streams", "sitl.autopilot.mission_protocol")
#: The core's one door to pymavlink: enum numbers only (checked below).
AUTOPILOT_ENUMS = "sitl.autopilot.mav_numbers"
FRONT = ("companion.cli", "companion.__main__", "companion.commands")


def _within(name: str, prefixes) -> bool:
    """``name`` is one of ``prefixes`` or inside one; the bare root ``companion`` (``import
    companion``, for its path) matches only itself."""
    return any(name == p or (p != "companion" and name.startswith(p + ".")) for p in prefixes)


def _imports(path: Path, roots: tuple[str, ...] = ("companion", "sitl")) -> list[tuple[int, str]]:
    """(line, module) of every import of ``roots`` (ours by default) in ``path``, function-level and
    TYPE_CHECKING ones too."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            # "from companion.recording import foxglove" imports the module companion.recording.foxglove
            out += [(node.lineno, f"{node.module}.{a.name}") for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level:
            out.append((node.lineno, "<relative import>"))
    return [(n, m) for n, m in out if m.split(".")[0] in roots or m == "<relative import>"]


def _modules(package: str):
    for path in sorted((REPO / package).rglob("*.py")):
        parts = path.relative_to(REPO).with_suffix("").parts
        yield ".".join(parts[:-1] if parts[-1] == "__init__" else parts), path


def _violations(module: str, imported: str) -> str | None:
    if imported == "<relative import>":
        return "relative import (write the absolute module path)"
    if _within(module, LAB):
        return None
    if _within(imported, LAB):
        return "the lab (benchmarks, campaign, test tools, launcher, demo) is on top: neither program imports it"
    if module.startswith("sitl"):
        if imported.startswith("companion") and not _within(imported, SITL_MAY_USE):
            return f"the emulator may use only the shared layer of the companion: {', '.join(SITL_MAY_USE)}"
        return None
    if imported.startswith("sitl"):
        return "the vehicle package never imports the emulator (only the lab knows both)"
    if _within(imported, ("companion.errors",)):
        return None
    for package, allowed in COMPANION_MAY_USE.items():
        if _within(module, (package,)):
            if _within(imported, (package,) + allowed):
                return None
            return f"{package} may import only {', '.join(('companion.errors',) + allowed)}"
    if not _within(module, FRONT) and _within(imported, FRONT):
        return "the command line is the top layer of the companion: nothing below imports it"
    return None


def _autopilot_violation(module: str, imported: str) -> str | None:
    """The rule inside sitl.autopilot: MAVLink only in the interface layer."""
    if not _within(module, ("sitl.autopilot",)) or _within(module, AUTOPILOT_INTERFACE + (AUTOPILOT_ENUMS,)):
        return None
    if _within(imported, ("pymavlink",)):
        return (f"the autopilot core builds no MAVLink: only {', '.join(AUTOPILOT_INTERFACE)} import pymavlink "
                f"(enum numbers come from {AUTOPILOT_ENUMS})")
    if _within(imported, AUTOPILOT_INTERFACE):
        return "the autopilot core does not call up into its MAVLink interface layer (it queues events)"
    return None


def test_the_autopilot_core_speaks_no_mavlink():
    problems = []
    for module, path in _modules("sitl/autopilot"):
        for line, imported in _imports(path, roots=("sitl", "pymavlink")):
            why = _autopilot_violation(module, imported)
            if why:
                problems.append(f"{path.relative_to(REPO)}:{line}: {module} imports {imported}: {why}")
    assert not problems, "\n".join(problems)


def test_the_core_takes_only_numbers_from_mav_numbers():
    from sitl.autopilot import mav_numbers

    public = {k: v for k, v in vars(mav_numbers).items() if not k.startswith("_") and k != "annotations"}
    assert public, "nothing exported"
    for name, value in public.items():
        assert isinstance(value, int) or (isinstance(value, frozenset) and all(isinstance(v, int) for v in value)), name


@pytest.mark.parametrize("module, imported, crosses", [
    ("sitl.autopilot.autopilot", "pymavlink.dialects.v20.ardupilotmega", True),
    ("sitl.autopilot.modes.auto", "pymavlink.dialects.v20.ardupilotmega.MAVLink_statustext_message", True),
    ("sitl.autopilot.mission_commands", "sitl.autopilot.telemetry.statustext", True),
    ("sitl.autopilot.telemetry", "pymavlink.dialects.v20.ardupilotmega", False),
    ("sitl.autopilot.interface", "sitl.autopilot.autopilot.Autopilot", False),
    ("sitl.autopilot.mission", "sitl.autopilot.mav_numbers.MAV_CMD_NAV_WAYPOINT", False),
    ("sitl.emulator", "pymavlink.dialects.v20.ardupilotmega", False),
])
def test_the_autopilot_rule_catches_mavlink_in_the_core(module, imported, crosses):
    assert bool(_autopilot_violation(module, imported)) == crosses


def test_every_import_keeps_to_the_layers():
    problems = []
    for package in ("companion", "sitl", "lab"):
        for module, path in _modules(package):
            for line, imported in _imports(path, roots=("companion", "sitl", "lab")):
                why = _violations(module, imported)
                if why:
                    problems.append(f"{path.relative_to(REPO)}:{line}: {module} imports {imported}: {why}")
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize("module, imported", [
    ("sitl.emulator", "companion.planning.geo.ned_to_geodetic"),
    ("sitl.truth_log", "companion.recording.recorder.Recorder"),
    ("sitl.__main__", "companion.commands.run.build_config"),
    ("companion.runtime", "sitl.emulator"),
    ("companion.planning.astar", "companion.mavlink.link"),
    ("companion.mission.spec", "companion.commands.run"),
    ("companion.recording.reader", "companion.runtime"),
    ("companion.runtime", "lab.testing.faults"),
    ("companion.cli", "lab.commands.demo"),
    ("sitl.server", "lab.launch"),
    ("companion.commands.run", "sitl.launch"),
])
def test_the_rule_catches_a_crossing(module, imported):
    assert _violations(module, imported)


@pytest.mark.parametrize("module, imported", [
    ("sitl.emulator", "companion.mission.spec.load_mission"),
    ("sitl.server", "companion.errors.LinkError"),
    ("sitl.__main__", "companion.argtypes.speedup"),
    ("lab.commands.demo", "lab.launch"),
    ("lab.bench.sitl", "sitl.emulator.Emulator"),
    ("companion.recording.foxglove", "companion.planning.geo.cell_to_ned"),
])
def test_the_rule_allows_the_shared_formats(module, imported):
    assert _violations(module, imported) is None


# --- the two geodesies agree (so a frame bug on one side shows as a disagreement) --------------
def test_emulator_and_companion_geodesy_agree_within_a_micrometre():
    rng = np.random.default_rng(3)
    for _ in range(300):
        lat, lon, alt = rng.uniform(-80, 80), rng.uniform(-180, 180), rng.uniform(-20, 20)
        north, east, down = rng.uniform(-3000, 3000, 3)
        ours = geo.ned_to_geodetic(north, east, down, geo.GeoOrigin(lat_deg=lat, lon_deg=lon, alt_m=alt))
        theirs = geodesy.ned_to_geodetic(north, east, down, geodesy.GeoOrigin(lat_deg=lat, lon_deg=lon, alt_m=alt))
        back = geodesy.geodetic_to_ned(*ours, geodesy.GeoOrigin(lat_deg=lat, lon_deg=lon, alt_m=alt))
        assert theirs[0] == pytest.approx(ours[0], abs=1e-11) and theirs[1] == pytest.approx(ours[1], abs=1e-11)
        assert theirs[2] == pytest.approx(ours[2], abs=1e-6)
        assert back == pytest.approx((north, east, down), abs=1e-6)


def test_emulator_and_companion_cell_centres_agree():
    rows, cols = np.meshgrid(np.arange(7), np.arange(5), indexing="ij")
    for size in (0.5, 1.0, 2.5):
        ours = geo.cell_to_ned(rows, cols, 7, size)
        theirs = geodesy.cell_to_ned(rows, cols, 7, size)
        assert np.array_equal(ours[0], theirs[0]) and np.array_equal(ours[1], theirs[1])
        assert geodesy.cell_to_ned(6, 0, 7, size) == geo.cell_to_ned(6, 0, 7, size) == (0.5 * size, 0.5 * size)


def test_the_companion_starts_the_emulator_only_through_the_lab_launcher():
    """One launcher (lab.launch.EmulatorProcess): no ``[..., "-m", "sitl", ...]`` command elsewhere."""
    found = []
    for module, path in [*_modules("companion"), *_modules("lab")]:
        if module == "lab.launch":
            continue
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.List):
                words = [e.value if isinstance(e, ast.Constant) else None for e in node.elts]
                if any(a == "-m" and b == "sitl" for a, b in zip(words, words[1:])):
                    found.append(f"{path.relative_to(REPO)}:{node.lineno}")
    assert not found, found
