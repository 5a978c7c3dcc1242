"""AUTO.MISSION: flying an uploaded mission, PX4 style.

Supported items: NAV_WAYPOINT (param1 hold time s, param2 acceptance radius
m), NAV_TAKEOFF, NAV_LAND, NAV_RETURN_TO_LAUNCH, in MAV_FRAME_GLOBAL_INT or
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT (lat/lon as 1e7 degrees around the fixed
home of :mod:`dotpaint.frames`).  Local frames are refused, as PX4 does.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from dotpaint import frames

NAV_COMMANDS = {mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_CMD_NAV_LAND,
                mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH}
FRAMES = {mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_FRAME_MISSION}
DEFAULT_ACCEPT_M = 0.3
MAX_ITEMS = 500


def item_error(msg) -> int | None:
    """MAV_MISSION_RESULT for an item PX4 would refuse."""
    if msg.command not in NAV_COMMANDS:
        return mavlink.MAV_MISSION_UNSUPPORTED
    if msg.frame not in FRAMES or (msg.frame == mavlink.MAV_FRAME_MISSION
                                   and msg.command == mavlink.MAV_CMD_NAV_WAYPOINT):
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    return None


@dataclass
class Leg:
    seq: int
    command: int
    target_xy: np.ndarray | None  # None: where the vehicle is (lat = lon = 0)
    target_down_m: float | None  # None: keep altitude (MAV_FRAME_MISSION)
    accept_m: float
    hold_s: float


def legs_from_items(items: list, home_ned: np.ndarray) -> list[Leg]:
    legs = []
    for item in items:
        xy, down = None, None
        if item.frame != mavlink.MAV_FRAME_MISSION:
            if item.x or item.y:
                xy = frames.global_to_ned(item.x * 1e-7, item.y * 1e-7, 0.0)[:2]
            relative = item.frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
            down = home_ned[2] - item.z if relative else frames.DEFAULT_HOME_ALT_M - item.z
        accept = item.param2 if item.command == mavlink.MAV_CMD_NAV_WAYPOINT and item.param2 > 0 else DEFAULT_ACCEPT_M
        hold = item.param1 if item.command == mavlink.MAV_CMD_NAV_WAYPOINT else 0.0
        legs.append(Leg(item.seq, item.command, xy, down, accept, hold))
    return legs
