"""The mission computer receives the drawing as a MAVLink mission (compid 191).

Items are decoded as :mod:`dotpaint.mission_items` says; the protocol itself
is :class:`dotpaint.mission_protocol.MissionServer`.
"""
from __future__ import annotations

from typing import Callable

from pymavlink.dialects.v20 import common as mavlink

from dotpaint import mission_items
from dotpaint.drawing import Dot
from dotpaint.mission_protocol import MissionServer


class DrawingReceiver(MissionServer):
    def __init__(self, send: Callable[[mavlink.MAVLink_message], None], mav: mavlink.MAVLink):
        super().__init__(send, mav, mission_items.item_error, mission_items.MAX_ITEMS, allow_empty=False,
                         on_change=self._on_change)
        self.dots: list[Dot] | None = None  # the last complete drawing

    def _on_change(self, items: list) -> None:
        self.dots = [mission_items.decode_item(i) for i in items] or None
