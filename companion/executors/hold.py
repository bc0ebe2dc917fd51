"""Hold: stay where the vehicle is after an operator abort (POSHOLD, else GUIDED at its position)."""

from __future__ import annotations

from companion.executors.base import Executor, ExecutorError
from companion.executors.guided import position_target


class HoldExecutor(Executor):
    """POSHOLD; if the autopilot refuses it, GUIDED with one position target where the vehicle is."""

    name = "hold"

    def script(self):
        try:
            confirmed = yield from self.set_mode("POSHOLD")
            self._held("POSHOLD", confirmed)
            return
        except ExecutorError as exc:
            self.log(f"POSHOLD refused ({exc}); holding in GUIDED", "warning")
        confirmed = yield from self.set_mode("GUIDED")
        st = self.state
        if st.local_ned is not None:
            self.emit(position_target(st, st.local_north_m, st.local_east_m, st.depth_m or st.local_down_m,
                                      st.yaw_rad))
        self._held("GUIDED", confirmed)

    def _held(self, mode: str, confirmed: bool) -> None:
        if confirmed:
            self.log(f"holding position ({mode})", gcs=True)
        else:  # ACKed, but no HEARTBEAT showed it within 3 s (a lossy link): say so, do not claim it
            self.log(f"{mode} accepted but not yet shown by the autopilot's HEARTBEAT: hold not confirmed",
                     "warning", gcs=True)
