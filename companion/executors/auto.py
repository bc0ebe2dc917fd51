"""AUTO: upload the route as a MISSION_ITEM_INT mission, read it back, AUTO, arm, follow progress.

The autopilot flies; the companion watches MISSION_CURRENT / MISSION_ITEM_REACHED until the last
item is reached or the mission reports COMPLETE. Upload and read-back use the sans-I/O mission
protocol (:mod:`companion.mission.protocol`) with its own timeouts and retries.
"""

from __future__ import annotations

from companion.errors import MissionUploadError
from companion.executors.base import ExecutorError, FlightExecutor, Route
from companion.mavlink.link import mavlink
from companion.mission.protocol import Download, Upload, verify_readback
from companion.vehicle_state import MODES

UPLOAD_ATTEMPTS = 3  # whole upload + read-back rounds before the mission fails


class AutoExecutor(FlightExecutor):
    """Fly ``route.items`` in the autopilot's AUTO mode."""

    name = "auto"

    def __init__(self, *args, on_mission=None, **kw) -> None:
        """``on_mission(items)`` is told the read-back mission (for the log)."""
        super().__init__(*args, **kw)
        self.on_mission = on_mission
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

    def _upload_and_verify(self, items):
        ts, tc = self.target
        up = Upload(items, target_system=ts, target_component=tc)
        yield from self._run_transfer(up)
        if up.error:
            err = MissionUploadError(f"mission upload failed: {up.error}")
            # A plain MAV_MISSION_ERROR (or silence) may be the link's doing; a specific refusal is final.
            err.final = up.rejected not in (None, mavlink.MAV_MISSION_ERROR)
            raise err
        down = Download(target_system=ts, target_component=tc)
        yield from self._run_transfer(down)
        if down.error:
            raise MissionUploadError(f"mission read-back failed: {down.error}")
        verify_readback(up.items, down.items)
        return down

    def fly(self, route: Route):
        items = list(route.items)
        ts, tc = self.target
        for attempt in range(1, UPLOAD_ATTEMPTS + 1):
            try:
                down = yield from self._upload_and_verify(items)
                break
            except MissionUploadError as exc:
                # On a lossy link a late duplicate of an item can reach the autopilot after it
                # finished, and its MISSION_ACK error ends the transfer: the upload is idempotent.
                if attempt == UPLOAD_ATTEMPTS or getattr(exc, "final", False):
                    raise
                self.log(f"{exc}: uploading again ({attempt + 1} of {UPLOAD_ATTEMPTS})", "warning")
        if self.on_mission is not None:
            self.on_mission([it.to_message(ts, tc) for it in down.items])
        self.log(f"mission of {len(items)} items uploaded and verified", gcs=True)
        last = len(items) - 1
        st = self.state
        st.reached.clear()
        if st.custom_mode == MODES["AUTO"]:
            # Still in AUTO from the last mission: ArduSub's DO_SET_MODE AUTO and MISSION_START do
            # nothing then, so the new mission would never start. Leave AUTO (GUIDED holds where
            # the vehicle is) and enter it again, which starts the new mission at item 1.
            yield from self.set_mode("GUIDED")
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
        deadline = self.now + self.settings.mission_timeout_s
        shown = None
        seen_active = False
        while True:
            seen_active = seen_active or st.mission_state == mavlink.MISSION_STATE_ACTIVE or bool(st.reached)
            if last in st.reached or (seen_active and st.mission_state == mavlink.MISSION_STATE_COMPLETE):
                return
            self.check_flying(deadline)
            if st.mission_current != shown and st.mission_current is not None:
                shown = st.mission_current
                self.log(f"AUTO: heading for item {shown} of {last}")
            yield from self.sleep(0.05)
