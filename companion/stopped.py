"""An operator's stop of the startup mission, kept in a small state file across restarts.

When the mission ``companion run --mission FILE`` flies at start is stopped by USER_2 or by a mode
the companion did not ask for (a ground station took control, or a failsafe switched the mode), a
restart (systemd's ``Restart=on-failure`` after a crash) must not fly that mission again by itself. The record names
the mission by a SHA-256 of its file and its map, so an edited mission flies again; ``--fly-again``
clears it. The file is JSON, written atomically; an unreadable one counts as "stopped" (the safe
side) and is said so.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from pathlib import Path
from typing import Any

STATE_NAME = "companion-state.json"


def mission_fingerprint(mission_path: str | Path, map_path: str | Path) -> str:
    """SHA-256 (hex) of the mission file's bytes followed by its map file's bytes."""
    h = hashlib.sha256()
    for p in (mission_path, map_path):
        h.update(Path(p).read_bytes())
        h.update(b"\0")
    return h.hexdigest()


class StopRecord:
    """The state file at ``path``: which mission an operator stopped, when and why."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def stopped(self, fingerprint: str) -> dict[str, Any] | None:
        """The record when the mission with ``fingerprint`` was stopped by an operator, else None."""
        try:
            data = json.loads(self.path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as exc:
            return {"reason": f"the state file {self.path} is unreadable ({exc}); delete it or use --fly-again",
                    "at": "?"}
        stop = data.get("operator_stop") if isinstance(data, dict) else None
        if isinstance(stop, dict) and stop.get("mission_sha256") == fingerprint:
            return stop
        return None

    def record(self, fingerprint: str, mission: str, reason: str) -> None:
        """Write the stop (raises OSError when the file cannot be written)."""
        data = {"operator_stop": {"mission": mission, "mission_sha256": fingerprint, "reason": reason,
                                  "at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}}
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(self.path.name + ".tmp")
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(json.dumps(data))
            f.flush()
            os.fsync(f.fileno())  # a power cut right after the stop must not lose it
        os.replace(tmp, self.path)

    def clear(self) -> None:
        try:
            self.path.unlink()
        except FileNotFoundError:
            pass
