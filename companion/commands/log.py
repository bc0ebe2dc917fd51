"""``companion log info|plot|export|repair FILE``: look at, plot, export and repair MCAP logs."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from companion.errors import UsageError

DESCRIPTION = """\
Tools for the MCAP logs that `companion run` / `companion demo` write (one file per run in logs/).

  info FILE [--json]          duration, channels with counts and rates, vehicle, modes, mission, errors
  plot FILE --out DIR [--truth TRUTH.mcap]
                              PNG plots: track (planned vs flown), depth, attitude, controller error,
                              battery and power, thrust (only what the log contains); with --truth
                              the emulator's ground truth is drawn over them
  export FILE --tlog OUT      MAVProxy/QGroundControl telemetry log (pymavlink mavlogdump.py reads it)
  export FILE --csv DIR       one CSV per MAVLink message type
  repair FILE [--out FILE]    rewrite an unfinished/damaged file (no footer, e.g. after a crash) as a
                              valid MCAP; default output FILE-repaired.mcap

Missing, empty, truncated and non-MCAP files give a one-line error and exit code 2.
"""


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("log", help="inspect, plot, export or repair an MCAP log", description=DESCRIPTION,
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    tools = parser.add_subparsers(dest="log_command", metavar="TOOL", required=True)

    info = tools.add_parser("info", help="summary of a log")
    info.add_argument("file", metavar="FILE")
    info.add_argument("--json", action="store_true", help="print one JSON object")
    info.set_defaults(func=_info)

    plot = tools.add_parser("plot", help="PNG plots of a log")
    plot.add_argument("file", metavar="FILE")
    plot.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")
    plot.add_argument("--truth", metavar="TRUTH.mcap", help="the emulator's ground-truth log of the same run, "
                      "drawn over the telemetry (true track, depth, attitude, thrust, power)")
    plot.set_defaults(func=_plot)

    export = tools.add_parser("export", help="export to tlog or CSV")
    export.add_argument("file", metavar="FILE")
    export.add_argument("--tlog", metavar="OUT.tlog", help="write a telemetry log")
    export.add_argument("--csv", metavar="DIR", help="write one CSV per message type into DIR")
    export.add_argument("--link", metavar="NAME", help="tlog: only frames of this link (e.g. master)")
    export.set_defaults(func=_export)

    rep = tools.add_parser("repair", help="rewrite a damaged/unfinished log as a valid MCAP")
    rep.add_argument("file", metavar="FILE")
    rep.add_argument("--out", metavar="FILE", help="output file (default FILE-repaired.mcap)")
    rep.set_defaults(func=_repair)


def _info(args: argparse.Namespace) -> int:
    from companion.recording.reader import open_log
    from companion.recording.summary import format_summary, summarize

    log = open_log(args.file)
    info = summarize(log)
    print(json.dumps(info, indent=2) if args.json else format_summary(info))
    if log.damage:  # what came before is shown; the file itself is not whole
        print(f"companion: error: {args.file} is {log.damage}: shown is what comes before; "
              f"'companion log repair {args.file}' writes a whole copy of that part", file=sys.stderr)
        return 2
    return 0


def _warn_if_damaged(log, what: str) -> None:
    """One warning line when ``log`` was cut short or damaged: what was written ends there."""
    if log.damage:
        print(f"companion: warning: {log.path} is {log.damage}: the {what} end there", file=sys.stderr)


def _plot(args: argparse.Namespace) -> int:
    from companion.recording.reader import open_log
    from companion.recording.plots import collect_series, merge_truth, plot_all

    log = open_log(args.file)
    series = collect_series(log)
    _warn_if_damaged(log, "plots")
    if args.truth:
        truth = open_log(args.truth)
        series = merge_truth(series, collect_series(truth))
        _warn_if_damaged(truth, "ground-truth curves")
    written = plot_all(series, Path(args.out))
    for path in written:
        print(path)
    if not written:
        print(f"{args.file}: nothing to plot (no telemetry, planner or controller channels)", file=sys.stderr)
    return 0


def _export(args: argparse.Namespace) -> int:
    from companion.recording.export import export_csv, export_tlog
    from companion.recording.reader import open_log

    if not args.tlog and not args.csv:
        raise UsageError("log export: give --tlog OUT.tlog and/or --csv DIR")
    log = open_log(args.file)
    _warn_if_damaged(log, "exported files")
    if args.tlog:
        n = export_tlog(log, args.tlog, link=args.link)
        print(f"{args.tlog}: {n} frames")
    if args.csv:
        counts = export_csv(log, args.csv)
        for name, rows in sorted(counts.items()):
            print(f"{Path(args.csv) / f'{name}.csv'}: {rows} rows")
        print(f"{args.csv}: {len(counts)} CSV files, {sum(counts.values())} rows")
    return 0


def _repair(args: argparse.Namespace) -> int:
    from companion.recording.reader import repair

    result = repair(args.file, args.out)
    state = "was complete" if result.was_complete else "had no footer" + (
        f", stopped at damaged data ({result.damage})" if result.damage else "")
    print(f"{result.out}: {result.messages} messages on {result.channels} channels ({args.file} {state})")
    return 0
