"""The MAVLink mission protocol, server side, shared by every component.

Upload (MISSION_COUNT -> MISSION_REQUEST_INT ... -> MISSION_ACK) with the
protocol's re-requests after ``RETRY_S`` and cancellation after
``MAX_RETRIES``; download (MISSION_REQUEST_LIST -> MISSION_COUNT,
MISSION_REQUEST_INT -> MISSION_ITEM_INT); MISSION_CLEAR_ALL.  What items are
acceptable is the owner's business (``validate``).
"""
from __future__ import annotations

import time
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink

RETRY_S = 0.25
MAX_RETRIES = 5

Send = Callable[[mavlink.MAVLink_message], None]


class MissionServer:
    """Holds one mission (MAV_MISSION_TYPE_MISSION) of MISSION_ITEM_INT messages."""

    def __init__(self, send: Send, mav: mavlink.MAVLink, validate: Callable[[mavlink.MAVLink_message], int | None],
                 max_items: int, allow_empty: bool = True, clock: Callable[[], float] = time.monotonic,
                 on_change: Callable[[list], None] = lambda items: None):
        self.send = send
        self.mav = mav
        self.validate = validate
        self.max_items = max_items
        self.allow_empty = allow_empty  # MISSION_COUNT 0 clears (PX4); a drawing cannot be empty
        self.clock = clock
        self.on_change = on_change
        self.items: list[mavlink.MAVLink_message] = []
        self.locked = False  # True while the mission is being flown: uploads are denied
        self._pending: list[mavlink.MAVLink_message | None] = []
        self._peer = (0, 0)
        self._next_seq = 0
        self._last_request_s = 0.0
        self._retries = 0

    def handle(self, msg: mavlink.MAVLink_message, locked: bool | None = None) -> bool:
        """Process a mission-protocol message; False if it is not one.  ``locked``: the owner's word
        on whether the mission is being flown now (uploads and clears are then denied)."""
        if locked is not None:
            self.locked = locked
        kind = msg.get_type()
        if getattr(msg, "mission_type", 0) != mavlink.MAV_MISSION_TYPE_MISSION:
            if kind in ("MISSION_COUNT", "MISSION_REQUEST_LIST", "MISSION_CLEAR_ALL"):
                self._ack(self._source(msg), mavlink.MAV_MISSION_UNSUPPORTED, getattr(msg, "mission_type", 0))
                return True
            return kind.startswith("MISSION_")
        if kind == "MISSION_COUNT":
            self._on_count(msg)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._on_item(msg)
        elif kind == "MISSION_REQUEST_LIST":
            self.send(self.mav.mission_count_encode(*self._source(msg), len(self.items),
                                                    mavlink.MAV_MISSION_TYPE_MISSION))
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and not self._pending:
            self._serve(msg)
        elif kind == "MISSION_CLEAR_ALL":
            if self.locked:
                self._ack(self._source(msg), mavlink.MAV_MISSION_DENIED)
            else:
                self.items = []
                self.on_change(self.items)
                self._ack(self._source(msg), mavlink.MAV_MISSION_ACCEPTED)
        else:
            return kind.startswith("MISSION_")
        return True

    def lock(self) -> None:
        """The mission is being flown: from now on uploads and clears are denied."""
        self.locked = True

    def poll(self) -> None:
        """Re-request the awaited item, or cancel the upload, on timeout."""
        if not self._pending or self.clock() - self._last_request_s < RETRY_S:
            return
        if self._retries >= MAX_RETRIES:
            self._pending = []
            self._ack(self._peer, mavlink.MAV_MISSION_OPERATION_CANCELLED)
            return
        self._retries += 1
        self._request()

    @staticmethod
    def _source(msg) -> tuple[int, int]:
        return msg.get_srcSystem(), msg.get_srcComponent()

    def _on_count(self, msg) -> None:
        peer = self._source(msg)
        if self.locked:
            self._ack(peer, mavlink.MAV_MISSION_DENIED)
        elif msg.count > self.max_items:
            self._ack(peer, mavlink.MAV_MISSION_NO_SPACE)
        elif msg.count == 0 and not self.allow_empty:
            self._ack(peer, mavlink.MAV_MISSION_INVALID)
        elif msg.count == 0:
            self._pending = []
            self.items = []
            self.on_change(self.items)
            self._ack(peer, mavlink.MAV_MISSION_ACCEPTED)
        else:
            self._peer = peer
            self._pending = [None] * msg.count
            self._next_seq = 0
            self._retries = 0
            self._request()

    def _on_item(self, msg) -> None:
        if not self._pending:
            return
        if msg.seq != self._next_seq:
            self._request()  # out of sequence: ask again for the one we need
            return
        error = self.validate(msg) if msg.get_type() == "MISSION_ITEM_INT" else mavlink.MAV_MISSION_UNSUPPORTED
        if error is not None:
            self._pending = []
            self._ack(self._peer, error)
            return
        self._pending[msg.seq] = msg
        self._next_seq += 1
        self._retries = 0
        if self._next_seq == len(self._pending):
            self.items, self._pending = list(self._pending), []
            self.on_change(self.items)
            self._ack(self._peer, mavlink.MAV_MISSION_ACCEPTED)
        else:
            self._request()

    def _serve(self, msg) -> None:
        if msg.seq >= len(self.items):
            self._ack(self._source(msg), mavlink.MAV_MISSION_INVALID_SEQUENCE)
            return
        item = self.items[msg.seq]
        self.send(self.mav.mission_item_int_encode(*self._source(msg), item.seq, item.frame, item.command,
                                                   item.current, item.autocontinue, item.param1, item.param2,
                                                   item.param3, item.param4, item.x, item.y, item.z,
                                                   mavlink.MAV_MISSION_TYPE_MISSION))

    def _request(self) -> None:
        self._last_request_s = self.clock()
        self.send(self.mav.mission_request_int_encode(*self._peer, self._next_seq, mavlink.MAV_MISSION_TYPE_MISSION))

    def _ack(self, peer: tuple[int, int], result: int, mission_type: int = mavlink.MAV_MISSION_TYPE_MISSION) -> None:
        self.send(self.mav.mission_ack_encode(*peer, result, mission_type))
