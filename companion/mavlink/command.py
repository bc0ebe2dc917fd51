"""COMMAND_LONG / COMMAND_ACK client, sans-I/O: retries and timeouts on an injected clock.

MAVLink's command protocol (mavlink.io "Command Protocol"): send COMMAND_LONG, wait for the
COMMAND_ACK with the same ``command`` from the target; on timeout resend with ``confirmation``
incremented; give up after the retries. ArduPilot answers every command with exactly one ACK.

:class:`CommandClient` keeps the pending commands: :meth:`CommandClient.send` returns a
:class:`PendingCommand` and the messages to send, :meth:`on_message` takes every decoded message,
:meth:`on_tick` the time, and both return what to (re)send. A finished command holds a
:class:`CommandResult` with the MAV_RESULT (None: no ACK after every retry).
"""

from __future__ import annotations

from typing import Any

from dataclasses import dataclass

from companion.errors import ParameterError
from companion.mavlink.link import mavlink

TIMEOUT_S = 1.5
#: Resends after the first try: 5 attempts, 7.5 s in all. An attempt fails when the command or its ACK
#: is lost; at 10 % loss each way that is 1 - 0.9**2 = 0.19, so all 5 fail with 0.19**5 = 2.5e-4
#: (3 attempts: 6.9e-3, which a test flight with its few commands hit about once in 50).
RETRIES = 4


def result_name(result: int | None) -> str:
    """MAV_RESULT number -> its name ("no COMMAND_ACK" for None)."""
    if result is None:
        return "no COMMAND_ACK"
    entry = mavlink.enums["MAV_RESULT"].get(result)
    return entry.name if entry is not None else str(result)


def command_name(command: int) -> str:
    entry = mavlink.enums["MAV_CMD"].get(command)
    return entry.name if entry is not None else str(command)


@dataclass(frozen=True, kw_only=True)
class CommandResult:
    """Outcome of one command: ``result`` is the MAV_RESULT, None when no ACK came back."""

    command: int
    result: int | None
    attempts: int

    @property
    def accepted(self) -> bool:
        return bool(self.result == mavlink.MAV_RESULT_ACCEPTED)

    @property
    def name(self) -> str:
        return result_name(self.result)

    def __str__(self) -> str:
        return f"{command_name(self.command)}: {self.name}"


class PendingCommand:
    """One command in flight (``result`` is set when it is done)."""

    def __init__(self, msg: Any, *, timeout_s: float, retries: int, now: float) -> None:
        self.msg = msg
        self.command = int(msg.command)
        self.timeout_s = timeout_s
        self.retries = retries
        self.attempts = 1
        self.deadline = now + timeout_s
        self.result: CommandResult | None = None

    @property
    def done(self) -> bool:
        return self.result is not None


class CommandClient:
    """Commands to one target (system, component); one pending command per command id."""

    def __init__(self, *, target_system: int, target_component: int = 1, timeout_s: float = TIMEOUT_S,
                 retries: int = RETRIES) -> None:
        self.target_system = target_system
        self.target_component = target_component
        self.timeout_s = timeout_s
        self.retries = retries
        self._pending: dict[int, PendingCommand] = {}
        self.acks_unmatched = 0

    def send(self, command: int, *params: float, now: float, retries: int | None = None,
             timeout_s: float | None = None) -> tuple[PendingCommand, list[Any]]:
        """Start ``command`` with up to 7 params; returns (pending, messages to send).

        A second send of a command still pending replaces it (the older one ends without ACK).
        """
        if len(params) > 7:
            raise ParameterError(f"COMMAND_LONG takes 7 params, got {len(params)}")
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        msg = mavlink.MAVLink_command_long_message(self.target_system, self.target_component, command, 0, *p)
        old = self._pending.pop(command, None)
        if old is not None:
            old.result = CommandResult(command=command, result=None, attempts=old.attempts)
        pending = PendingCommand(msg, timeout_s=self.timeout_s if timeout_s is None else timeout_s,
                                 retries=self.retries if retries is None else retries, now=now)
        self._pending[command] = pending
        return pending, [msg]

    def on_message(self, msg: Any, now: float) -> list[Any]:
        """Match a COMMAND_ACK from the target to its pending command."""
        if msg.get_type() != "COMMAND_ACK" or msg.get_srcSystem() != self.target_system:
            return []
        pending = self._pending.get(int(msg.command))
        if pending is None:
            self.acks_unmatched += 1
            return []
        if int(getattr(msg, "result", 0)) == mavlink.MAV_RESULT_IN_PROGRESS:
            pending.deadline = now + pending.timeout_s  # progress: keep waiting, do not resend
            return []
        del self._pending[pending.command]
        pending.result = CommandResult(command=pending.command, result=int(msg.result), attempts=pending.attempts)
        return []

    def on_tick(self, now: float) -> list[Any]:
        """Resend timed-out commands (confirmation + 1); end those out of retries."""
        if not self._pending:
            return []
        out = []
        for command, pending in list(self._pending.items()):
            if now < pending.deadline:
                continue
            if pending.attempts > pending.retries:
                del self._pending[command]
                pending.result = CommandResult(command=command, result=None, attempts=pending.attempts)
                continue
            m = pending.msg
            pending.msg = mavlink.MAVLink_command_long_message(
                m.target_system, m.target_component, m.command, min(255, pending.attempts), m.param1, m.param2,
                m.param3, m.param4, m.param5, m.param6, m.param7)
            pending.attempts += 1
            pending.deadline = now + pending.timeout_s
            out.append(pending.msg)
        return out

    def settle(self, pending: PendingCommand) -> None:
        """End ``pending`` as ACCEPTED without its ACK: the caller saw the command's effect (the
        HEARTBEAT shows the mode or the arming), which is the truth QGC and MAVProxy go by."""
        if pending.done:
            return
        self._pending.pop(pending.command, None)
        pending.result = CommandResult(command=pending.command, result=mavlink.MAV_RESULT_ACCEPTED,
                                       attempts=pending.attempts)

    def cancel_all(self) -> None:
        for command, pending in list(self._pending.items()):
            pending.result = CommandResult(command=command, result=None, attempts=pending.attempts)
        self._pending.clear()
