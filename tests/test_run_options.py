"""``companion run``'s options are listed once (companion.commands.run.OPTIONS): the flags, the
``--config`` keys and the CompanionConfig fields they set all come from that table."""

from __future__ import annotations

import dataclasses

from companion.commands.run import OPTIONS, build_config, load_config_file
from companion.runtime import CompanionConfig

#: Fields no option sets one to one: build_config derives them (signing from the four signing
#: options, gcs_sysid from --gcs-sysid and --any-commander) or nothing outside the code sets them.
DERIVED = {"signing", "gcs_sysid", "statustext"}


def test_every_option_sets_a_config_field_and_every_field_has_an_option():
    fields = {f.name for f in dataclasses.fields(CompanionConfig)}
    set_by_options = {field for _, _, field, _, _ in OPTIONS if field}
    assert set_by_options <= fields
    assert fields - set_by_options == DERIVED


def test_a_config_file_takes_every_option_s_key(tmp_path):
    samples = {str: "x", bool: True, int: 3, float: 2.5}
    lines = []
    for flag, typ, _, _, _ in OPTIONS:
        first = typ[0] if isinstance(typ, tuple) else typ
        value = samples[first]
        lines.append(f"{flag[2:]} = {'true' if value is True else repr(value).replace(chr(39), chr(34))}")
    (tmp_path / "all.toml").write_text("\n".join(lines) + "\n")
    loaded = load_config_file(str(tmp_path / "all.toml"))
    assert sorted(loaded) == sorted(flag[2:].replace("-", "_") for flag, *_ in OPTIONS)


def test_a_flag_wins_over_the_config_file_and_sets_its_field(tmp_path):
    import argparse

    from companion.cli import build_parser

    (tmp_path / "c.toml").write_text("heartbeat-timeout = 7\ncontrol_rate = 40\n")
    args = build_parser().parse_args(["run", "--config", str(tmp_path / "c.toml"), "--heartbeat-timeout", "4"])
    assert isinstance(args, argparse.Namespace)
    config, _ = build_config(args)
    assert (config.heartbeat_timeout_s, config.control_rate_hz) == (4.0, 40)


def test_the_defaults_the_help_states_are_the_config_s():
    """A help's "(default X)" is CompanionConfig's default for the field the option sets."""
    import re

    defaults = {f.name: f.default for f in dataclasses.fields(CompanionConfig)}
    checked = 0
    for flag, _, field, kwargs, _ in OPTIONS:
        stated = re.search(r"\(default ([^)\s,;]+)", kwargs.get("help", ""))
        if not (field and stated):
            continue
        default = defaults[field]
        if default is None:  # decided at run time (a path under the log folder ...): nothing to compare
            continue
        default = default[0] if isinstance(default, tuple) else default
        text = stated.group(1)
        assert (float(text) == default) if isinstance(default, (int, float)) else (text == default), flag
        checked += 1
    assert checked >= 12
