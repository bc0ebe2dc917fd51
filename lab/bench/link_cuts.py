"""``companion bench link_cuts`` (also ``companion bench reliability --table link-cuts``): a link
blacked out mid-mission.

Each row is one :func:`lab.testing.link_cut.run_cut` (real emulator process, the companion in
process, fault proxies, a witness on the emulator's own stream): the autopilot link cut for 5 s
of vehicle time with each executor (and GUIDED with ``--on-link-loss hold``), and a ground
station's link cut for 8 s with the emulator's GCS failsafe set to warn, disarm or ALT_HOLD. Shown:
when the companion noticed, what it sent while it knew the link was down (must be 0), what the
autopilot did during the cut (its own failsafes: reported, not hidden) and how the mission ended.
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import dataclass, field

#: (label, run_cut keyword arguments). Speed-ups: auto and guided 5x, adrc 2x (its overrides are the
#: autopilot's pilot input: a loaded machine's stall must not trip FS_PILOT_TIMEOUT by itself).
SCENARIOS: tuple[tuple[str, dict], ...] = (
    ("auto", dict(link="autopilot", execute="auto")),
    ("auto, GCS beating", dict(link="autopilot", execute="auto", gcs_heartbeat=True)),
    ("guided", dict(link="autopilot", execute="guided")),
    ("guided, hold", dict(link="autopilot", execute="guided", on_link_loss="hold")),
    ("adrc", dict(link="autopilot", execute="adrc", speedup=2.0)),
    ("adrc, FS_PILOT_INPUT 1", dict(link="autopilot", execute="adrc", speedup=2.0, params={"FS_PILOT_INPUT": 1})),
    ("adrc, FS_PILOT 1, FS_GCS 0", dict(link="autopilot", execute="adrc", speedup=2.0,
                                        params={"FS_PILOT_INPUT": 1, "FS_GCS_ENABLE": 0})),
    ("auto, FS_GCS_ENABLE 1", dict(link="gcs", execute="auto", cut_s=8.0, params={"FS_GCS_ENABLE": 1})),
    ("auto, FS_GCS_ENABLE 2", dict(link="gcs", execute="auto", cut_s=8.0)),
    ("auto, FS_GCS_ENABLE 3", dict(link="gcs", execute="auto", cut_s=8.0, params={"FS_GCS_ENABLE": 3})),
)


@dataclass
class CutRow:
    label: str
    link: str
    cut_s: float
    speedup: float
    noticed_s: float | None
    sent_while_lost: int
    autopilot: list[str] = field(default_factory=list)
    outcome: str = ""
    completed: bool = False
    crashed: bool = False
    dropped: int = 0
    delivered: int = 0
    wall_s: float = 0.0


def run_scenario(label: str, kw: dict, *, seed: int = 1) -> CutRow:
    from lab.testing.link_cut import run_cut

    kw = {"speedup": 5.0, "cut_s": 5.0, **kw}
    t0 = time.monotonic()
    try:
        r = run_cut(seed=seed, **kw)
    except Exception as exc:  # noqa: BLE001 - one scenario's failure is a row, not the end of the table
        return CutRow(label=label, link=kw["link"], cut_s=kw["cut_s"], speedup=kw["speedup"], noticed_s=None,
                      sent_while_lost=0, outcome=f"did not run: {exc}", crashed=True, wall_s=time.monotonic() - t0)
    st = r.proxy
    outcome = "goal reached" if r.completed else (r.report.reason if r.report is not None else f"exit {r.code}")
    return CutRow(label=label, link=kw["link"], cut_s=r.cut_s, speedup=r.speedup, noticed_s=r.noticed_after_s,
                  sent_while_lost=r.sent_while_lost, autopilot=[e for e in r.autopilot_during_cut if "MYGCS" not in e],
                  outcome=outcome, completed=r.completed, crashed=not r.summary,
                  dropped=st.up.dropped + st.down.dropped, delivered=st.up.delivered + st.down.delivered,
                  wall_s=time.monotonic() - t0)


def link_cut_rows(*, seed: int = 1, scenarios=SCENARIOS) -> list[CutRow]:
    return [run_scenario(label, kw, seed=seed) for label, kw in scenarios]


def print_link_cut_table(rows: list[CutRow]) -> int:
    """Print the rows; returns the number of crashes (a missing emulator summary, a scenario that broke)."""
    print(f"{'link cut':<9} {'scenario':<27} {'cut s':>5} {'x':>3} {'noticed s':>9} {'sent lost':>9} "
          f"{'proxy dropped/delivered':>23} {'wall s':>6}  outcome | the autopilot during the cut")
    for r in rows:
        noticed = "-" if r.noticed_s is None else f"{r.noticed_s:.1f}"
        print(f"{r.link:<9} {r.label:<27} {r.cut_s:>5g} {r.speedup:>3g} {noticed:>9} {r.sent_while_lost:>9} "
              f"{r.dropped:>11}/{r.delivered:<11} {r.wall_s:>6.1f}  {r.outcome}"
              f" | {'; '.join(r.autopilot) or 'nothing (flew on)'}")
    return sum(r.crashed for r in rows)


def print_restart_row(*, seed: int = 1) -> int:
    """SIGKILL ``companion run`` mid-mission (with its log writer), read the log, restart: one row.
    Returns 1 when it crashed or broke (no emulator summary, the log unreadable, an exception)."""
    import tempfile

    from lab.testing.restart import kill_and_restart

    with tempfile.TemporaryDirectory(prefix="restart-") as work:
        try:
            r = kill_and_restart(work, seed=seed)
        except Exception as exc:  # noqa: BLE001 - a row, not the end of the table
            print(f"restart   SIGKILL mid-mission: did not run: {exc}")
            return 1
    links = (r.info.get("links") or {}).get("links", {}).get("master", {})
    print("restart   SIGKILL (process group) at AUTO item 2, 2x: "
          f"log info exit {r.info_code}, complete {r.info.get('complete')}, {r.info.get('messages')} messages, "
          f"link counters {'present' if links else 'MISSING'} (master {links.get('frames_in', '-')} in); "
          f"restart exit {r.restart_code}, {'attached' if r.attach_line else 'did NOT attach'}, "
          f"{'uploaded again' if r.uploaded_again else 'no re-upload'}; {r.seconds:.1f} s")
    if r.attach_line:
        print(f"          {r.attach_line.strip()}")
    return int(not r.summary or r.info_code != 0)


def register(sub: argparse._SubParsersAction) -> None:
    labels = [label for label, _ in SCENARIOS]
    p = sub.add_parser("link_cuts", help="cut the autopilot or a ground station link mid-mission, one row per case",
                       description="Cut a link mid-mission (real emulator process, fault proxies) and say what the "
                                   "companion and the autopilot did; then SIGKILL and restart the companion.")
    p.add_argument("--only", action="append", choices=labels, default=None, metavar="SCENARIO",
                   help="run only these scenarios, repeatable (" + "; ".join(labels) + ")")
    p.add_argument("--no-restart", action="store_true", help="leave out the kill-and-restart row")
    p.add_argument("--seed", type=int, default=1, help="emulator seed (default 1)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """The table; exit 1 when a scenario crashed (no emulator summary, an exception)."""
    chosen = tuple((label, kw) for label, kw in SCENARIOS if args.only is None or label in args.only)
    print(f"load {' '.join(f'{v:.2f}' for v in os.getloadavg())}; link cuts (vehicle seconds; the companion's "
          "clock runs at the emulator's speed-up x)")
    crashes = print_link_cut_table(link_cut_rows(seed=args.seed, scenarios=chosen))
    if not args.no_restart:
        crashes += print_restart_row(seed=args.seed)
    print(f"load {' '.join(f'{v:.2f}' for v in os.getloadavg())} at the end")
    return 1 if crashes else 0
