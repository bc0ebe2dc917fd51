"""``companion-sitl`` / ``python -m sitl``: the ArduSub-style emulator on a UDP port.

Prints one startup line to stderr; on Ctrl-C, SIGTERM or after ``--duration`` it prints the JSON
summary (distance, energy, collisions, dangerous passes, final pose, time) as the last stdout line.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import time
from pathlib import Path

from companion.argtypes import OneLineParser, current_ne, non_negative_float, non_negative_int, positive_float, speedup
from companion.errors import CompanionError
from companion.mavlink.signing_args import add_signing_arguments


def build_parser() -> argparse.ArgumentParser:
    from sitl.vehicle import PRESETS

    from importlib.metadata import PackageNotFoundError, version

    from sitl.autopilot.telemetry import FIRMWARE_NAME

    try:
        ours = version("uw-companion")  # the distribution's, as `companion --version` (the emulator ships in it)
    except PackageNotFoundError:
        ours = "(not installed)"
    p = OneLineParser(prog="companion-sitl", description="ArduSub-style vehicle emulator (MAVLink over UDP)")
    p.add_argument("--version", action="version", version=f"companion-sitl {ours} (imitates {FIRMWARE_NAME})")
    p.add_argument("--listen", default="127.0.0.1:14551", help="UDP HOST:PORT to listen on (default 127.0.0.1:14551)")
    p.add_argument("--out", action="append", default=[], metavar="HOST:PORT", help="also stream to this peer (repeatable)")
    p.add_argument("--speedup", type=speedup, default=1.0, help="N times real time, or 'max' (default 1)")
    p.add_argument("--vehicle", choices=sorted(PRESETS), default="bluerov2-heavy")
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed for sensor noise and currents (default 0)")
    p.add_argument("--current", type=current_ne, default=(0.0, 0.0), metavar="N,E", help="mean current, m/s north,east")
    p.add_argument("--current-std", type=non_negative_float, default=None, metavar="M_S",
                   help="Gauss-Markov current standard deviation, m/s (default: the physics default, 0.02)")
    p.add_argument("--disturb", action="append", default=[], metavar="KEY=VALUE",
                   help="a disturbance from boot (repeatable; keys as a mission's [disturbances]: current_ne_m_s=N,E, "
                        "current_std_m_s, current_time_constant_s, payload_kg, cop_offset_m=X,Y,Z, tether=true|false); "
                        "wins over --current and the mission file")
    p.add_argument("--disturb-at", action="append", default=[], metavar="T:KEY=VALUE",
                   help="change a disturbance at T s of vehicle time (repeatable), e.g. 30:payload_kg=0.5")
    p.add_argument("--no-position", action="store_true", help="no DVL/USBL: no position estimate")
    p.add_argument("--params", type=Path, default=None, metavar="FILE", help="load/save parameters (.parm NAME VALUE)")
    p.add_argument("--mission", type=Path, default=None, metavar="FILE", help="mission TOML: world, start, home")
    p.add_argument("--heading", type=float, default=None, metavar="DEG",
                   help="initial heading (default: towards the mission goal, else 185 as ArduSub's autotest)")
    p.add_argument("--danger-clearance", type=non_negative_float, default=None, metavar="M",
                   help="hull-to-obstacle gap below which a pass counts as dangerous (default: the mission's "
                        "[vehicle] danger_clearance_m, else 0.5 m)")
    p.add_argument("--physics-hz", type=positive_float, default=400.0, metavar="HZ",
                   help="fixed physics step rate, >= 200 (default 400, as ArduPilot SITL's loop)")
    p.add_argument("--duration", type=non_negative_float, default=None, metavar="S", help="stop after S simulated seconds")
    p.add_argument("--log-dir", type=Path, default=None, metavar="DIR", help="write the ground-truth log here")
    p.add_argument("--summary", type=Path, default=None, metavar="FILE",
                   help="also write the final JSON summary to FILE (as lab.launch reads it)")
    p.add_argument("--wait-for-connection", action="store_true",
                   help="hold the vehicle's clock at boot until the first datagram arrives (as ArduPilot SITL "
                        "waits for its first connection), so a companion that starts late finds it unmoved")
    p.add_argument("--echosounder", default=None, metavar="[HOST:]PORT",
                   help="serve an emulated Ping2 echosounder (altitude above the seabed, Ping protocol over UDP) "
                        "there, e.g. 12346 (docs/sonar.md)")
    p.add_argument("--sonar", default=None, metavar="[HOST:]PORT",
                   help="serve an emulated Ping360 (Ping protocol over UDP) there, e.g. 12345 or "
                        "127.0.0.1:12345 (docs/sonar.md)")
    add_signing_arguments(p)
    return p


def _open_recorder(log_dir: Path):
    """The ground-truth MCAP logger (sitl.truth_log), or None with a note when it is unavailable."""
    try:
        from sitl.truth_log import TruthLogger
    except ImportError as exc:
        print(f"companion-sitl: ground-truth logging unavailable ({exc}); ignoring --log-dir {log_dir}",
              file=sys.stderr)
        return None
    try:
        log_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CompanionError(f"cannot create --log-dir {log_dir}: {exc.strerror}") from None
    return TruthLogger.open(log_dir)


def disturbances_from_args(assignments: list[str], timed: list[str]):
    """``--disturb`` and ``--disturb-at`` as (Disturbances or None, steps); bad ones are a
    SimulationError naming the flag."""
    from sitl.disturbances import from_mapping, parse_assignment
    from sitl.errors import SimulationError

    table: dict = {}
    for text in assignments:
        table.update(parse_assignment(text, "--disturb"))
    steps = []
    for text in timed:
        at, sep, rest = text.partition(":")
        try:
            at_s = float(at)
        except ValueError:
            raise SimulationError(f"--disturb-at expects T:KEY=VALUE (T in s), got {text!r}") from None
        if not sep:
            raise SimulationError(f"--disturb-at expects T:KEY=VALUE (T in s), got {text!r}")
        steps.append({"at_s": at_s, **parse_assignment(rest, "--disturb-at")})
    start, timed_steps = from_mapping({**table, "step": steps}, "--disturb")
    return (start if table else None), timed_steps


def emulator_config(args: argparse.Namespace):
    """The :class:`sitl.emulator.EmulatorConfig` the parsed command line asks for (the tests build
    an in-process emulator from the same flags)."""
    from sitl.emulator import EmulatorConfig

    disturbances, steps = disturbances_from_args(args.disturb, args.disturb_at)
    return EmulatorConfig(disturbances=disturbances, disturbance_steps=steps, vehicle=args.vehicle, seed=args.seed, current_ne_m_s=args.current,
                          current_std_m_s=args.current_std, no_position=args.no_position,
                          params_file=args.params, mission_file=args.mission, heading_deg=args.heading,
                          danger_clearance_m=args.danger_clearance, physics_hz=args.physics_hz,
                          unix_time_at_boot_s=time.time())


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from sitl.emulator import Emulator
    from companion.mavlink.signing import signing_from_options
    from sitl.server import ServerConfig, UdpServer, parse_address

    try:
        signing = signing_from_options(key_file=args.signing_key, passphrase=args.signing_passphrase,
                                       state_file=args.signing_state, allow_unsigned=args.signing_allow_unsigned,
                                       program="sitl")
        listen = parse_address(args.listen, what="--listen")
        outs = tuple(parse_address(o, what="--out") for o in args.out)
        emulator = Emulator(emulator_config(args))
        sonar = None
        if args.sonar is not None:
            from sitl.sonar.udp import SonarUdp

            text = args.sonar if ":" in args.sonar else f"127.0.0.1:{args.sonar}"
            sonar = SonarUdp(emulator, parse_address(text, what="--sonar"), seed=args.seed)
            emulator.devices.append(sonar)
        echo = None
        if args.echosounder is not None:
            from sitl.sonar.udp import EchosounderUdp

            text = args.echosounder if ":" in args.echosounder else f"127.0.0.1:{args.echosounder}"
            echo = EchosounderUdp(emulator, parse_address(text, what="--echosounder"), seed=args.seed)
            emulator.devices.append(echo)
        if args.log_dir is not None:
            emulator.recorder = _open_recorder(args.log_dir)
        server = UdpServer(emulator, ServerConfig(listen=listen, outs=outs, speedup=args.speedup,
                                                  duration_s=args.duration, signing=signing,
                                                  signing_key_file=args.signing_key))
    except CompanionError as exc:
        print(f"companion-sitl: error: {exc}", file=sys.stderr)
        return 2

    def _stop(signum, frame):
        server.stop_requested = True

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    host, port = server.address
    home = emulator.home
    speed = "max" if math.isinf(args.speedup) else f"{args.speedup:g}x"
    print(f"companion-sitl: {args.vehicle} listening on udp {host}:{port}, speedup {speed}, home "
          f"{home.lat_deg:.7f},{home.lon_deg:.7f}{', no position' if args.no_position else ''}"
          f"{', signing required' if signing is not None and signing.require else ''}"
          f"{', signing (unsigned accepted)' if signing is not None and not signing.require else ''}"
          f"{', waiting for a connection' if args.wait_for_connection else ''}"
          f"{f', Ping360 on udp {sonar.address[0]}:{sonar.address[1]}' if sonar is not None else ''}"
          f"{f', Ping2 on udp {echo.address[0]}:{echo.address[1]}' if echo is not None else ''}",
          file=sys.stderr, flush=True)
    for warning in emulator.warnings:  # after the startup line, which launchers wait for first
        print(f"companion-sitl: warning: {warning}", file=sys.stderr, flush=True)
    connected = False
    try:
        if args.wait_for_connection:
            connected = server.wait_for_connection()
            emulator.link.unix_time_at_boot_s = time.time()  # the vehicle boots now (SYSTEM_TIME)
        else:
            connected = True
        if connected:
            server.run()
    except CompanionError as exc:
        print(f"companion-sitl: error: {exc}", file=sys.stderr)
        return 2
    finally:
        server.close()
        emulator.save_params()  # the last PARAM_SETs (saving is delayed: sitl.emulator.PARAM_SAVE_DELAY_S)
        for device in (sonar, echo):
            if device is not None:
                device.close()
    summary = emulator.summary()
    if sonar is not None:
        summary["sonar"] = sonar.summary()
    if echo is not None:
        summary["echosounder"] = echo.summary()
    summary["wall_s"] = round(server.wall_s, 3)
    summary["cpu_s"] = round(server.cpu_s, 3)
    summary["messages_sent"] = server.sent
    summary["link"] = server.counters.as_dict()
    summary["rejected"] = {**emulator.link.rejected, "mission_items": emulator.link.missions.rejected_items}
    if emulator.recorder is not None:
        if connected and emulator.recorder.path is not None:
            summary["truth_log"] = str(emulator.recorder.path)
        emulator.recorder.close(summary)
        if not connected and emulator.recorder.path is not None:
            # Stopped while still waiting (the launcher's plan failed): the vehicle never ran, so
            # the ground-truth log would hold nothing but its header; leave no empty log behind.
            emulator.recorder.path.unlink(missing_ok=True)
            print(f"companion-sitl: stopped before any connection: no ground-truth log kept "
                  f"({emulator.recorder.path.name})", file=sys.stderr, flush=True)
    if args.summary is not None:
        _write_summary(args.summary, summary)
    print(json.dumps(summary), flush=True)
    return 0


def _write_summary(path: Path, summary: dict) -> None:
    """Write the summary whole or not at all (a reader never sees half a file)."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(json.dumps(summary))
        os.replace(tmp, path)
    except OSError as exc:
        print(f"companion-sitl: warning: cannot write --summary {path}: {exc.strerror or exc}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
