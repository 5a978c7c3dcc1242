"""Mission-protocol server: the mission computer receives the drawing.

Standard MAVLink mission upload (MISSION_COUNT -> MISSION_REQUEST_INT ->
MISSION_ITEM_INT ... -> MISSION_ACK) addressed to compid 191, items encoded
as :mod:`dotpaint.mission_items` says.  Requests are re-sent after
``retry_s`` of wall time, up to ``max_retries``, as the protocol wants.
"""
from __future__ import annotations

import time
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink

from dotpaint import mission_items
from dotpaint.drawing import Dot

RETRY_S = 0.25
MAX_RETRIES = 5


class DrawingReceiver:
    def __init__(self, send: Callable[[mavlink.MAVLink_message], None], mav: mavlink.MAVLink,
                 clock: Callable[[], float] = time.monotonic):
        self.send = send
        self.mav = mav
        self.clock = clock
        self.dots: list[Dot] | None = None  # the last complete drawing
        self._pending: list[Dot | None] = []
        self._peer = (0, 0)
        self._next_seq = 0
        self._last_request_s = 0.0
        self._retries = 0
        self.locked = False  # once painting has started, no new drawing

    def handle(self, msg: mavlink.MAVLink_message) -> None:
        kind = msg.get_type()
        if kind == "MISSION_COUNT" and msg.mission_type == mavlink.MAV_MISSION_TYPE_MISSION:
            self._on_count(msg)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM") and self._pending:
            self._on_item(msg)
        elif kind == "MISSION_REQUEST_LIST":
            self._ack(msg.get_srcSystem(), msg.get_srcComponent(), mavlink.MAV_MISSION_UNSUPPORTED)

    def poll(self) -> None:
        """Re-request the awaited item, or give up, on timeout."""
        if not self._pending or self.clock() - self._last_request_s < RETRY_S:
            return
        if self._retries >= MAX_RETRIES:
            self._pending = []
            self._ack(*self._peer, mavlink.MAV_MISSION_OPERATION_CANCELLED)
            return
        self._retries += 1
        self._request()

    def _on_count(self, msg: mavlink.MAVLink_message) -> None:
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        if self.locked:
            self._ack(*peer, mavlink.MAV_MISSION_DENIED)
        elif msg.count == 0:
            self._ack(*peer, mavlink.MAV_MISSION_INVALID)
        elif msg.count > mission_items.MAX_ITEMS:
            self._ack(*peer, mavlink.MAV_MISSION_NO_SPACE)
        else:
            self._peer = peer
            self._pending = [None] * msg.count
            self._next_seq = 0
            self._retries = 0
            self._request()

    def _on_item(self, msg: mavlink.MAVLink_message) -> None:
        if msg.seq != self._next_seq:
            self._request()  # out of sequence: ask again for the one we need
            return
        error = mission_items.item_error(msg) if msg.get_type() == "MISSION_ITEM_INT" else mavlink.MAV_MISSION_UNSUPPORTED
        if error is not None:
            self._pending = []
            self._ack(*self._peer, error)
            return
        self._pending[msg.seq] = mission_items.decode_item(msg)
        self._next_seq += 1
        self._retries = 0
        if self._next_seq == len(self._pending):
            self.dots = list(self._pending)  # type: ignore[arg-type]
            self._pending = []
            self._ack(*self._peer, mavlink.MAV_MISSION_ACCEPTED)
        else:
            self._request()

    def _request(self) -> None:
        self._last_request_s = self.clock()
        self.send(self.mav.mission_request_int_encode(*self._peer, self._next_seq, mavlink.MAV_MISSION_TYPE_MISSION))

    def _ack(self, sysid: int, compid: int, result: int) -> None:
        self.send(self.mav.mission_ack_encode(sysid, compid, result, mavlink.MAV_MISSION_TYPE_MISSION))
