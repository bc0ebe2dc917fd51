"""``companion run``: the companion process on the vehicle (router + planner + executor)."""

from __future__ import annotations

import argparse
import signal
import sys
import tomllib
from pathlib import Path
from typing import TYPE_CHECKING, Any

from companion.errors import CompanionError, MissionFileError, UsageError
from companion.mavlink.signing_args import add_signing_arguments

if TYPE_CHECKING:
    from companion.recording.api import LogRecorder

DESCRIPTION = """\
Route MAVLink between the autopilot (--master) and ground stations (--gcs, --gcs-listen), announce
the companion as component 191, and fly planned missions: --mission FILE plans and executes at
start; a GCS can send MAV_CMD_USER_1 (to component 191: param5 lat, param6 lon, param7 depth in
metres, positive down, NaN = the mission's cruise depth) for a new goal and MAV_CMD_USER_2 to abort
and hold position. CONN is a pymavlink connection string: udpin:HOST:PORT, udpout:HOST:PORT,
tcp:HOST:PORT, tcpin:HOST:PORT or DEVICE:BAUD.

--config FILE (TOML) takes the same keys as the flags (dashes or underscores); flags win.

Autopilot link loss (no HEARTBEAT for --heartbeat-timeout): setpoints/overrides stop and the GCS is
told; when the link is back, auto carries on (the autopilot flew on by itself), guided and adrc resume
or hold as --on-link-loss says. Restart: a companion started with --mission (auto) while the vehicle is
already armed in AUTO downloads its mission and, if it is the planned one, follows it without
uploading again (a different mission is left alone). A mission stopped by USER_2 or by a mode
the companion did not ask for (a GCS or a failsafe) is not flown again after a restart
(--state-file; --fly-again).

Exit codes: 0 (with --once: mission succeeded), 1 (with --once: mission failed), 2 bad input.
"""

#: Every ``companion run`` option once: flag, TOML type(s) of its ``--config`` key (the flag's name
#: with ``_`` or ``-``), the CompanionConfig field it sets ("" where build_config turns it into
#: something else), its argparse keywords and its help group ("" the main one).
_FLAG = {"action": "store_true", "default": None}  # a switch; None, not False: absent, the config file decides
_NUM = (int, float)
_ADRC = "--execute adrc"
OPTIONS: tuple[tuple[str, type | tuple[type, ...], str, dict[str, Any], str], ...] = (
    ("--master", str, "master", {"metavar": "CONN", "help": "autopilot link (default udpout:127.0.0.1:14551)"}, ""),
    ("--gcs", (str, list), "gcs", {"metavar": "CONN", "action": "append",
                                   "help": "ground station link, repeatable (default udpout:127.0.0.1:14550)"}, ""),
    ("--gcs-listen", (str, list), "gcs_listen", {
        "metavar": "CONN", "action": "append",
        "help": "listen for ground stations that connect to us, repeatable: udpin:PORT listens on loopback only; "
                "name a host to listen wider (udpin:0.0.0.0:14560 = every interface)"}, ""),
    ("--mission", str, "mission", {"metavar": "FILE", "help": "mission TOML: plan and execute it at start"}, ""),
    ("--execute", str, "execute", {"choices": ("auto", "guided", "adrc"), "help": "how to fly the path (default auto)"},
     ""),
    ("--log-dir", str, "", {"metavar": "DIR", "help": "MCAP log folder (default logs)"}, ""),
    ("--no-log", bool, "", {**_FLAG, "help": "do not write an MCAP log"}, ""),
    ("--once", bool, "once", {**_FLAG, "help": "exit when the --mission is done (0 ok, 1 failed)"}, ""),
    ("--state-file", str, "state_file", {
        "metavar": "FILE", "help": "keeps an operator's stop of the --mission across restarts, so a restart does not "
                                   "fly it again (default LOG_DIR/companion-state.json; none with --no-log)"}, ""),
    ("--fly-again", bool, "fly_again", {
        **_FLAG, "help": "fly the --mission even though an operator stopped it before a restart"}, ""),
    ("--set-origin", bool, "set_origin", {
        **_FLAG, "help": "set the EKF origin to the mission's map origin when the autopilot has none"}, ""),
    ("--sysid", int, "sysid", {"type": int, "help": "vehicle system id until its heartbeat is heard (default 1)"}, ""),
    ("--heartbeat-timeout", _NUM, "heartbeat_timeout_s", {
        "type": float, "metavar": "S", "help": "autopilot heartbeat loss after S s (default 3)"}, ""),
    ("--setpoint-rate", _NUM, "setpoint_rate_hz", {
        "type": float, "metavar": "HZ", "help": "GUIDED setpoint rate (default 10)"}, ""),
    ("--lookahead", _NUM, "lookahead_m", {
        "type": float, "metavar": "M", "help": "GUIDED look-ahead distance (default 2 m)"}, ""),
    ("--position-timeout", _NUM, "position_timeout_s", {
        "type": float, "metavar": "S", "help": "wait for a position estimate (default 8 s)"}, ""),
    ("--connect-timeout", _NUM, "connect_timeout_s", {
        "type": float, "metavar": "S", "help": "wait for the autopilot (default 20 s)"}, ""),
    ("--mission-timeout", _NUM, "mission_timeout_s", {
        "type": float, "metavar": "S", "help": "give up a mission after S s (default 900)"}, ""),
    ("--on-link-loss", str, "on_link_loss", {
        "choices": ("resume", "hold"),
        "help": "guided/adrc, when the autopilot link is back after a heartbeat loss: resume the mission (default) "
                "or hold position (POSHOLD); auto always carries on"}, ""),
    ("--gcs-sysid", int, "", {
        "type": int, "metavar": "ID",
        "help": "only this ground station system may command the companion (USER_1/USER_2 ...; default 255)"}, ""),
    ("--any-commander", bool, "", {**_FLAG, "help": "accept commands to component 191 from any system id"}, ""),
    ("--sonar", str, "sonar", {
        "metavar": "HOST:PORT",
        "help": "a Ping360 on UDP (companion-sitl --sonar; 9092 on BlueOS): guided/auto see with it and replan round "
                "what the map lacks (the mission's [sonar] and [replan] tables; docs/sonar.md)"}, ""),
    ("--echosounder", str, "echosounder", {
        "metavar": "HOST:PORT",
        "help": "a Ping2 on UDP (companion-sitl --echosounder; 9090 on BlueOS): its altitude above the seabed goes "
                "to the autopilot as DISTANCE_SENSOR (docs/sonar.md)"}, ""),
    *((flag, typ, "", {}, "signing") for flag, typ in (  # add_signing_arguments adds them
        ("--signing-key", str), ("--signing-passphrase", str), ("--signing-state", str),
        ("--signing-allow-unsigned", bool))),
    ("--controller", str, "controller", {
        "choices": ("ladrc", "nladrc", "pid"),
        "help": "linear ADRC, nonlinear ADRC or ArduSub-structured PID (default ladrc)"}, _ADRC),
    ("--vehicle", str, "vehicle", {
        "help": "whose control constants: bluerov2-heavy (default) or paper-auv (b0, effort limits, speed "
                "feed-forward; companion.control.vehicles)"}, _ADRC),
    ("--control-rate", _NUM, "control_rate_hz", {
        "type": float, "metavar": "HZ", "help": "control and override rate (default 50)"}, _ADRC),
    ("--override-message", str, "override_message", {
        "choices": ("rc", "manual_control"),
        "help": "pilot input as RC_CHANNELS_OVERRIDE (default) or MANUAL_CONTROL"}, _ADRC),
    ("--override-sysid", int, "override_sysid", {
        "type": int, "metavar": "ID",
        "help": "system id for pilot input and the watched GCS: the autopilot's SYSID_MYGCS (default: --gcs-sysid, "
                "255)"}, _ADRC),
    ("--gcs-loss-action", str, "gcs_loss_action", {
        "choices": ("stop", "hold", "surface"),
        "help": "when the GCS's heartbeat stops while overriding: stop overriding, hold depth (ALT_HOLD) or SURFACE "
                "(default hold)"}, _ADRC),
    ("--gcs-timeout", _NUM, "gcs_timeout_s", {
        "type": float, "metavar": "S", "help": "GCS heartbeat loss after S s (default 5)"}, _ADRC),
)
#: flag dest -> (CompanionConfig field, TOML types), from OPTIONS.
_KEYS: dict[str, tuple[str, type | tuple[type, ...]]] = {
    flag[2:].replace("-", "_"): (field, typ) for flag, typ, field, _, _ in OPTIONS}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run the companion: MAVLink router, planner and mission executor",
                       description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    adrc = None
    for flag, _, _, kwargs, group in OPTIONS:
        if flag == "--signing-key":  # the signing group (companion-sitl's too), then --config
            add_signing_arguments(p)
            p.add_argument("--config", metavar="FILE", help="TOML file with the same keys as the flags")
        elif group == _ADRC:
            adrc = adrc or p.add_argument_group(_ADRC, "the companion closes yaw, depth, roll and pitch itself in MANUAL")
            adrc.add_argument(flag, **kwargs)
        elif group != "signing":
            p.add_argument(flag, **kwargs)
    p.set_defaults(func=run)


def load_config_file(path: str) -> dict[str, Any]:
    """TOML config -> {flag dest: value}; paths (mission, log_dir) relative to the file."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MissionFileError(f"config file {p} not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionFileError(f"cannot read config file {p}: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise MissionFileError(f"{p}: not valid TOML: {exc}") from None
    out: dict[str, Any] = {}
    for raw_key, value in data.items():
        key = raw_key.replace("-", "_")
        if key not in _KEYS:
            raise MissionFileError(f"{p}: unknown key {raw_key!r} (known: {', '.join(sorted(_KEYS))})")
        _, typ = _KEYS[key]
        if isinstance(value, bool) and typ is not bool or not isinstance(value, typ):
            raise MissionFileError(f"{p}: {raw_key} has the wrong type ({type(value).__name__})")
        if key in ("gcs", "gcs_listen"):
            value = [value] if isinstance(value, str) else value
            if not all(isinstance(v, str) for v in value):
                raise MissionFileError(f"{p}: {raw_key} must be a connection string or a list of them")
        if key in ("mission", "log_dir", "signing_key", "signing_state", "state_file"):
            value = _beside_config(p, key, value)
        out[key] = value
    return out


def _beside_config(config: Path, key: str, value: str) -> str:
    """A path from the config file, relative to that file; a mission not there may be a shipped
    mission's name (``mission = "simple-20"``), as on the command line."""
    beside = config.parent / value
    if key == "mission" and not beside.exists():
        from companion.mission.shipped import resolve_mission

        shipped = resolve_mission(value)
        if shipped != Path(value):
            return str(shipped)
    return str(beside)


def build_config(args: argparse.Namespace):
    """Flags over config file over defaults -> (CompanionConfig, log_dir or None)."""
    from companion.mavlink.signing import signing_from_options
    from companion.runtime import CompanionConfig

    merged: dict[str, Any] = load_config_file(args.config) if getattr(args, "config", None) else {}
    for key in _KEYS:
        v = getattr(args, key, None)
        if v is not None:
            merged[key] = v
    kw: dict[str, Any] = {}
    kw["signing"] = signing_from_options(key_file=merged.pop("signing_key", None),
                                         passphrase=merged.pop("signing_passphrase", None),
                                         state_file=merged.pop("signing_state", None),
                                         allow_unsigned=merged.pop("signing_allow_unsigned", None), program="companion")
    gcs_sysid = merged.pop("gcs_sysid", 255)
    if isinstance(gcs_sysid, bool) or not 1 <= gcs_sysid <= 255:
        raise UsageError(f"--gcs-sysid must be 1..255, got {gcs_sysid!r}")
    kw["gcs_sysid"] = None if merged.pop("any_commander", None) else gcs_sysid
    for key, value in merged.items():
        field_name = _KEYS[key][0]
        if field_name in ("gcs", "gcs_listen"):
            value = tuple(value)
        if field_name:  # log_dir and no_log choose the recorder below
            kw[field_name] = value
    log_dir = None if merged.get("no_log") else merged.get("log_dir", "logs")
    if "state_file" not in kw and log_dir is not None:
        from companion.stopped import STATE_NAME

        kw["state_file"] = str(Path(log_dir) / STATE_NAME)
    return CompanionConfig(**kw), log_dir


def open_recorder(log_dir: str | None, name: str = "run") -> LogRecorder | None:
    """The MCAP recorder for ``log_dir`` (None: no log)."""
    if log_dir is None:
        return None
    try:
        from companion.recording.process import ProcessRecorder as Recorder  # MCAP writing off the routing core
    except ImportError as exc:
        raise CompanionError(f"logging is not available ({exc}); run with --no-log") from None
    try:
        return Recorder(log_dir, name=name)
    except OSError as exc:
        raise CompanionError(f"cannot write logs to {log_dir}: {exc.strerror or exc}") from None


def run(args: argparse.Namespace) -> int:
    from companion.runtime import Companion

    config, log_dir = build_config(args)
    companion = Companion(config)  # bad links / missions fail here, before a log file exists
    recorder = open_recorder(log_dir)
    try:
        if recorder is not None:
            companion.attach_recorder(recorder)
            print(f"companion: logging to {recorder.path}", file=sys.stderr, flush=True)
        # Ctrl-C stops the loop where it is safe, as SIGTERM does: an exception raised at any
        # bytecode could fall between sending a frame and logging it. A second Ctrl-C stops at once.
        interrupted: list[int] = []

        def on_sigint(*_: object) -> None:
            if interrupted:
                raise KeyboardInterrupt
            interrupted.append(1)
            companion.stop()

        previous = signal.signal(signal.SIGTERM, lambda *_: companion.stop())
        previous_int = signal.signal(signal.SIGINT, on_sigint)
        try:
            code = companion.run()
        finally:
            signal.signal(signal.SIGTERM, previous)
            signal.signal(signal.SIGINT, previous_int)
        if interrupted:
            print("companion: interrupted; stopped cleanly", file=sys.stderr)
            return 130
        return code
    finally:
        if recorder is not None:
            recorder.close()
