"""The BlueOS extension (deploy/blueos/): the labels BlueOS reads are valid JSON where BlueOS parses
JSON, the config the image starts with talks to BlueOS's MAVLink router and never opens a serial
device, and the image builds where a docker daemon runs (skipped where none does)."""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import tomllib
from pathlib import Path

import pytest

from companion.commands.run import load_config_file

REPO = Path(__file__).resolve().parents[1]
BLUEOS = REPO / "deploy" / "blueos"
JSON_LABELS = ("permissions", "authors", "company", "tags", "links")


def _labels() -> dict[str, str]:
    """LABEL name=value pairs of the Dockerfile, continuation lines joined, quotes removed."""
    text = (BLUEOS / "Dockerfile").read_text().replace("\\\n", "")
    labels = {}
    for line in text.splitlines():
        if line.startswith("LABEL "):
            name, value = line[len("LABEL "):].split("=", 1)
            labels[name] = shlex.split(value)[0]
    return labels


def test_the_labels_blueos_reads_are_there_and_their_json_parses():
    labels = _labels()
    assert {"version", "permissions", "authors", "company", "type", "tags", "readme", "links",
            "requirements"} <= set(labels)
    parsed = {name: json.loads(labels[name]) for name in JSON_LABELS}
    assert parsed["permissions"]["HostConfig"]["NetworkMode"] == "host"  # BlueOS's router is on the host
    assert all(":/root/.config" in b for b in parsed["permissions"]["HostConfig"]["Binds"])
    assert "docs" in parsed["links"] and "source" in parsed["links"]
    version = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["version"]
    assert labels["version"] == version


def test_the_image_config_talks_to_the_blueos_router_and_opens_no_serial_device():
    config = BLUEOS / "companion.toml"
    values = load_config_file(str(config))  # the companion's own reader: unknown keys and bad types fail
    assert re.fullmatch(r"udpout:127\.0\.0\.1:\d+", values["master"])
    settings = [line.split("#", 1)[0] for line in config.read_text().splitlines()]  # comments aside
    assert not any("/dev/" in line for line in settings)  # the serial port is BlueOS's
    assert values["gcs"] == [] and "mission" not in values  # nothing flies on its own at start
    port = values["master"].rsplit(":", 1)[1]
    docs = (REPO / "docs" / "blueos.md").read_text()  # the endpoint the user is told to add is the one used
    assert f"port {port}" in config.read_text() and f"| port | {port} |" in docs and "| type | UDP Server |" in docs


def _docker_works() -> bool:
    try:
        return subprocess.run(["docker", "info"], capture_output=True, timeout=20).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


@pytest.mark.skipif(not _docker_works(), reason="no docker daemon here (docker info fails)")
def test_the_image_builds_and_its_companion_runs():
    tag = "uw-companion-blueos:test"
    build = subprocess.run(["docker", "build", "-f", str(BLUEOS / "Dockerfile"), "-t", tag, str(REPO)],
                           capture_output=True, text=True, timeout=1800)
    assert build.returncode == 0, build.stderr[-3000:]
    proc = subprocess.run(["docker", "run", "--rm", "--entrypoint", "companion", tag, "--version"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.startswith("companion "), proc.stderr


def test_everything_the_image_copies_from_the_checkout_exists():
    copies = [line.split()[1:-1] for line in (BLUEOS / "Dockerfile").read_text().splitlines()
              if line.startswith("COPY ")]
    sources = [s for group in copies for s in group]
    assert sources and all((REPO / s).exists() for s in sources), sources


def test_the_image_config_opens_no_port_beyond_the_vehicle_unsigned():
    values = load_config_file(str(BLUEOS / "companion.toml"))
    opened = [c for c in values.get("gcs_listen", []) if not re.fullmatch(r"udpin:127\.\d+\.\d+\.\d+:\d+", c)]
    assert not opened or values.get("signing_key"), opened
