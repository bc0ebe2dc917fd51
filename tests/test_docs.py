"""The commands the README and the user-facing docs pages show: every ``companion ...`` and
``companion-sitl ...`` line of their ``sh`` blocks parses (its sub-command, flags, choices and
values are ones the programs accept), and the quick ones run for real from an empty folder and
exit 0: ``plan`` (but for maps the repository does not ship), the ``log`` tools on a real log,
``--version``. What runs long or needs a vehicle (``run``, ``demo``, ``bench``, ``replay``, the
emulator) is only parsed: its behaviour has tests of its own."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.recording.recorder import Recorder
from lab.bench.recording import synthetic_frames

REPO = Path(__file__).resolve().parents[1]
PAGES = ["README.md", "docs/user-guide.md", "docs/configuration.md", "docs/results.md", "docs/blueos.md"]
LOG_PLACEHOLDER = re.compile(r"^(FILE|logs/\S*\.mcap)$")


def commands(page: str) -> list[tuple[int, list[str]]]:
    """(line number, argv) of every companion / companion-sitl line in the page's ``sh`` blocks."""
    out, block, pending, start = [], False, "", 0
    for n, line in enumerate((REPO / page).read_text().splitlines(), 1):
        if line.startswith("```"):
            block = line.strip() == "```sh"
            continue
        if not block:
            continue
        text = line.split(" #", 1)[0].rstrip() if not pending else line.rstrip()
        if not pending and not re.match(r"(companion|companion-sitl)( |$)", text):
            continue
        start = start if pending else n
        if text.endswith("\\"):
            pending += text[:-1] + " "
            continue
        full = re.sub(r"\[[^]]*\]", "", pending + text.split(" #", 1)[0])  # [optional parts] left out
        pending = ""
        out.append((start, shlex.split(full)))
    return out


ALL = [(page, n, argv) for page in PAGES for n, argv in commands(page)]


def test_the_pages_show_commands():
    assert {page for page, _, _ in ALL} >= {"README.md", "docs/user-guide.md", "docs/results.md"}


@pytest.fixture(scope="module")
def a_log(tmp_path_factory) -> Path:
    """A real MCAP log of the companion's recorder: telemetry frames, a mission, a HEARTBEAT."""
    folder = tmp_path_factory.mktemp("docs-log")
    t = [1_700_000_000_000_000_000]
    with Recorder(folder, clock=lambda: t[0], background_flush=False) as rec:
        for msg, raw in synthetic_frames(400):
            t[0] += 10_000_000
            rec.record_frame("master", "in", raw, msg)
        hb = mavlink.MAVLink_heartbeat_message(12, 3, 209, 3, 4, 3)
        rec.record_frame("master", "in", hb.pack(mavlink.MAVLink(None, srcSystem=1, srcComponent=1)))
    return rec.path


def _parses(argv: list[str], capsys) -> str:
    """'' when the program's parser accepts ``argv`` (nothing is run), else its error line."""
    try:
        if argv[0] == "companion-sitl":
            from sitl.__main__ import build_parser as sitl_parser

            sitl_parser().parse_args(argv[1:])
            return ""
        from companion.argtypes import OneLineParser
        from companion.cli import build_parser

        args = build_parser().parse_args(argv[1:])
        if getattr(args, "command", None) == "bench":  # its options belong to the benchmark's own parser
            import importlib

            inner = OneLineParser(prog="companion bench")
            importlib.import_module(f"lab.bench.{args.bench}").register(inner.add_subparsers(dest="bench"))
            inner.parse_args([args.bench, *args.bench_args])
        return ""
    except SystemExit as exc:
        return capsys.readouterr().err.strip() or f"exit {exc.code}"


def _runs_here(argv: list[str]) -> bool:
    """Quick, and needs nothing the repository does not ship."""
    if argv[0] != "companion" or len(argv) < 2:
        return False
    if argv[1:] == ["--version"]:
        return True
    if argv[1] == "plan":
        return not any(a.endswith(".map") and not (REPO / "missions" / "maps" / a).exists() for a in argv)
    return argv[1] == "log" and "--truth" not in argv


@pytest.mark.parametrize("page,line,argv", ALL, ids=[f"{p}:{n}" for p, n, _ in ALL])
def test_a_documented_command_is_accepted_and_the_quick_ones_run(page, line, argv, a_log, tmp_path, monkeypatch,
                                                                   capsys):
    from companion.cli import main

    argv = [str(a_log) if LOG_PLACEHOLDER.match(a) else a for a in argv]
    if not _runs_here(argv):
        assert _parses(argv, capsys) == "", f"{page}:{line}: {shlex.join(argv)}"
        return
    (tmp_path / "missions").symlink_to(REPO / "missions")  # `companion plan missions/scene-2.toml`
    monkeypatch.chdir(tmp_path)  # what it writes (out/...) goes to an empty folder
    try:
        code = main(argv[1:])
    except SystemExit as exc:  # --version
        code = exc.code
    err = capsys.readouterr().err
    assert code == 0, f"{page}:{line}: {shlex.join(argv)}\n{err[-1500:]}"


def _options(parser) -> set[str]:
    return {opt for action in parser._actions for opt in action.option_strings
            if opt.startswith("--") and opt != "--help"}


def test_the_user_guide_names_every_option_of_companion_run_and_of_the_emulator():
    import argparse

    from companion.argtypes import OneLineParser
    from companion.commands.run import register
    from sitl.__main__ import build_parser as sitl_parser

    sub = OneLineParser(prog="companion").add_subparsers()
    register(sub)
    run = next(p for p in sub.choices.values() if isinstance(p, argparse.ArgumentParser))
    guide = (REPO / "docs" / "user-guide.md").read_text()
    missing = sorted(o for o in _options(run) | _options(sitl_parser()) if f"`{o}" not in guide)
    assert not missing, missing
