"""AUTO: upload the route as a MISSION_ITEM_INT mission, read it back, AUTO, arm, follow progress.

The autopilot flies; the companion watches MISSION_CURRENT / MISSION_ITEM_REACHED until the last
item is reached or the mission reports COMPLETE. Upload and read-back use the sans-I/O mission
protocol (:mod:`companion.mission.protocol`) with its own timeouts and retries.

Autopilot link loss: the autopilot flies on by itself; when the link is back the executor asks for
MISSION_CURRENT (MAV_CMD_REQUEST_MESSAGE), says where the mission is and carries on (the items
reached meanwhile were announced while nobody heard; MISSION_CURRENT tells it).

Restart (attach): with ``planned`` given (the mission file's plan, for a companion started with a
mission), a vehicle that is already armed in AUTO is not re-uploaded: its mission is downloaded
and compared with the planned one. The same mission: the executor reports it (item, mode, armed)
and follows it to the end. A different mission: it refuses to touch it (the vehicle is someone
else's to fly) and ends, failed.
"""

from __future__ import annotations

from typing import Callable

from companion.errors import MissionUploadError
from companion.executors.base import ExecutorError, FlightExecutor, Route
from companion.mavlink.link import mavlink
from companion.mission.items import item_mismatch
from companion.mission.protocol import Download, Upload, verify_readback
from companion.vehicle_state import MODES, mode_name

#: How long (s) to wait for a fresh MISSION_CURRENT after the link is back (it streams at 2 Hz).
MISSION_STATE_WAIT_S = 3.0


class AutoExecutor(FlightExecutor):
    """Fly ``route.items`` in the autopilot's AUTO mode."""

    name = "auto"
    link_loss_note = "the autopilot flies the mission on by itself"

    def __init__(self, *args, on_mission=None, planned: Callable[[], tuple] | None = None, **kw) -> None:
        """``on_mission(items)`` is told the read-back mission (for the log); ``planned()`` gives the
        planned mission's items (MissionItems, seq 0 = home) to attach to a vehicle already flying it."""
        super().__init__(*args, **kw)
        self.on_mission = on_mission
        self.planned = planned
        self.attached = False
        self._transfer = None

    def handle(self, msg, changed) -> None:
        if self._transfer is not None:
            self.emit(*self._transfer.on_message(msg, self.now))

    def tick(self, now: float) -> list:
        if self._transfer is not None and not self.done:
            self.now = now
            self.emit(*self._transfer.on_tick(now))
        return super().tick(now)

    def _run_transfer(self, transfer):
        self._transfer = transfer
        self.emit(*transfer.start(self.now))
        try:
            yield from self.wait(lambda: transfer.done)
        finally:
            self._transfer = None

    def _download(self, what: str):
        ts, tc = self.target
        down = Download(target_system=ts, target_component=tc)
        yield from self._run_transfer(down)
        if down.error:
            raise MissionUploadError(f"{what} failed: {down.error}")
        if self.on_mission is not None:
            self.on_mission([it.to_message(ts, tc) for it in down.items])
        return down.items

    # -- a restarted companion: the vehicle already flies the mission -------------------------------------
    def flying_already(self) -> bool:
        st = self.state
        return self.planned is not None and st.armed and st.custom_mode == MODES["AUTO"]

    def script(self):
        if self.planned is None:
            yield from super().script()
            return
        s = self.settings
        ok = yield from self.wait(lambda: self.link_alive() and self.state.sysid is not None, s.connect_timeout_s)
        if ok and self.flying_already():
            yield from self.attach()
            return
        yield from super().script()  # (returns at once past the heartbeat wait: it was heard)

    def attach(self):
        """Download the vehicle's mission, compare it with the planned one, report and follow it."""
        self.commands.target_system, self.commands.target_component = self.target
        st = self.state
        planned = tuple(self.planned())
        got = yield from self._download("reading the vehicle's mission")
        why = mission_difference(planned, got)
        if why:
            raise ExecutorError(f"the vehicle is already armed in AUTO, flying a mission that is not the planned "
                                f"one ({why}): not uploading over it, the GCS has control")
        yield from self._fresh_mission_state(self.now)
        self.attached = True
        self.started_boot_ms = st.time_boot_ms
        self.log(f"attached to the vehicle: armed in {mode_name(st.custom_mode)}, its mission of {len(got)} items "
                 f"is the planned one, at item {st.mission_current} of {len(got) - 1}"
                 f"{' (complete)' if st.mission_state == mavlink.MISSION_STATE_COMPLETE else ''}: "
                 "following it without re-uploading", "info", True)
        self.expected_mode = MODES["AUTO"]
        yield from self.follow(len(got) - 1, seen_active=True)

    # -- a fresh start -----------------------------------------------------------------------------------
    def fly(self, route: Route):
        items = list(route.items)
        ts, tc = self.target
        up = Upload(items, target_system=ts, target_component=tc)
        yield from self._run_transfer(up)
        if up.error:
            raise MissionUploadError(f"mission upload failed: {up.error}")
        got = yield from self._download("mission read-back")
        verify_readback(up.items, got)
        self.log(f"mission of {len(items)} items uploaded and verified", gcs=True)
        last = len(items) - 1
        st = self.state
        st.reached.clear()
        yield from self.set_mode("AUTO")
        yield from self.arm()
        # Switching to AUTO while disarmed may leave the mission waiting; start it explicitly when
        # no progress shows up (MISSION_START also switches to AUTO on ArduSub).
        started = yield from self.wait(lambda: (st.mission_current or 0) >= 1 and st.armed
                                       and st.mission_state in (None, mavlink.MISSION_STATE_ACTIVE), 2.0)
        if not started or (st.mission_current or 0) <= 1:
            r = yield from self.command(mavlink.MAV_CMD_MISSION_START, 0, 0)
            if r.result not in (mavlink.MAV_RESULT_ACCEPTED, None):
                raise ExecutorError(f"autopilot refused MISSION_START: {r.name}", r)
        self.expected_mode = MODES["AUTO"]
        yield from self.follow(last)

    def follow(self, last: int, *, seen_active: bool = False):
        """Watch the mission until item ``last`` is reached or it reports COMPLETE."""
        st = self.state
        deadline = self.now + self.settings.mission_timeout_s
        shown = None
        while True:
            if not self.link_alive():
                # The autopilot flies on; the run loop's watchdog told the GCS.
                yield from self.wait(self.link_alive)
                self.check_flying(deadline)
                yield from self._fresh_mission_state(self.now)
                self.log(f"AUTO: autopilot link back: the autopilot kept flying, now at item {st.mission_current} "
                         f"of {last}", "info", True)
            seen_active = seen_active or st.mission_state == mavlink.MISSION_STATE_ACTIVE or bool(st.reached)
            if last in st.reached or (seen_active and st.mission_state == mavlink.MISSION_STATE_COMPLETE):
                return
            self.check_flying(deadline)
            if st.mission_current != shown and st.mission_current is not None:
                shown = st.mission_current
                self.log(f"AUTO: heading for item {shown} of {last}")
            yield from self.sleep(0.05)

    def _fresh_mission_state(self, since: float):
        """Ask for MISSION_CURRENT and wait (bounded) until one newer than ``since`` arrived."""
        st = self.state
        fresh = lambda: st.mission_seen_s is not None and st.mission_seen_s >= since  # noqa: E731
        if fresh():
            return
        yield from self.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_MISSION_CURRENT, retries=1)
        yield from self.wait(fresh, MISSION_STATE_WAIT_S)


def mission_difference(planned, got) -> str | None:
    """How the vehicle's mission ``got`` differs from ``planned`` (None: the same; item 0, home, is
    the autopilot's own and not compared)."""
    if len(got) != len(planned):
        return f"{len(got)} items, the plan has {len(planned)}"
    for a, b in zip(planned[1:], got[1:]):
        why = item_mismatch(a, b)
        if why:
            return why
    return None
