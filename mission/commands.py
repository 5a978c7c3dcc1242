"""COMMAND_LONG with acknowledgement and retries, timed in vehicle time."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink

from dotpaint.px4 import AUTOPILOT_COMPID, AUTOPILOT_SYSID

ACK_TIMEOUT_S = 0.5  # MAVSDK's default
MAX_RETRIES = 3


@dataclass
class PendingCommand:
    command: int
    params: tuple[float, ...]
    sent_s: float
    attempts: int = 1
    result: int | None = None  # MAV_RESULT once acknowledged


class CommandSender:
    """Sends one command at a time; :attr:`pending` shows its fate."""

    def __init__(self, send: Callable[[mavlink.MAVLink_message], None], mav: mavlink.MAVLink):
        self._send = send
        self._mav = mav
        self.pending: PendingCommand | None = None

    def send(self, now_s: float, command: int, *params: float) -> None:
        p = (list(params) + [0.0] * 7)[:7]
        self.pending = PendingCommand(command, tuple(p), now_s)
        self._transmit(0)

    def _transmit(self, confirmation: int) -> None:
        c = self.pending
        self._send(self._mav.command_long_encode(AUTOPILOT_SYSID, AUTOPILOT_COMPID, c.command, confirmation, *c.params))

    def handle(self, msg: mavlink.MAVLink_message) -> None:
        c = self.pending
        if c is not None and c.result is None and msg.get_type() == "COMMAND_ACK" and msg.command == c.command:
            if msg.result != mavlink.MAV_RESULT_IN_PROGRESS:
                c.result = msg.result

    def poll(self, now_s: float) -> None:
        c = self.pending
        if c is None or c.result is not None or now_s - c.sent_s < ACK_TIMEOUT_S:
            return
        if c.attempts > MAX_RETRIES:
            c.result = mavlink.MAV_RESULT_FAILED
            return
        c.attempts += 1
        c.sent_s = now_s
        self._transmit(c.attempts - 1)

    def accepted(self, command: int) -> bool:
        return self.pending is not None and self.pending.command == command \
            and self.pending.result == mavlink.MAV_RESULT_ACCEPTED

    def failed(self, command: int) -> bool:
        return self.pending is not None and self.pending.command == command \
            and self.pending.result not in (None, mavlink.MAV_RESULT_ACCEPTED)
