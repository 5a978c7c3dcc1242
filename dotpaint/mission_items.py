"""How a drawing travels as a MAVLink mission (MISSION_ITEM_INT).

The ground station uploads the drawing to the mission computer (sysid 1,
compid 191) through the autopilot's forwarding, as a GCS reaches any
component behind PX4.  One item per dot: MAV_CMD_NAV_WAYPOINT in
MAV_FRAME_LOCAL_ENU holding *wall-frame* coordinates (x along the wall,
y = 0 the surface, z up): ``x = round(x_m * 1e4)``, ``y = 0``,
``z = z_m``; ``seq`` is the dot's index in the drawing file.  The mission
computer applies the paint order itself.
"""
from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from dotpaint.drawing import Dot

ITEM_FRAME = mavlink.MAV_FRAME_LOCAL_ENU
ITEM_COMMAND = mavlink.MAV_CMD_NAV_WAYPOINT
SCALE = 1e4
MAX_ITEMS = 2000


def encode_item(mav: mavlink.MAVLink, target_system: int, target_component: int, seq: int,
                dot: Dot) -> mavlink.MAVLink_message:
    return mav.mission_item_int_encode(target_system, target_component, seq, ITEM_FRAME, ITEM_COMMAND,
                                       0, 1, 0.0, 0.0, 0.0, float("nan"), int(round(dot.x_m * SCALE)), 0,
                                       float(dot.z_m), mavlink.MAV_MISSION_TYPE_MISSION)


def decode_item(msg: mavlink.MAVLink_message) -> Dot:
    return Dot(msg.x / SCALE, float(msg.z))


def item_error(msg: mavlink.MAVLink_message) -> int | None:
    """MAV_MISSION_RESULT for an item this protocol cannot take, else None."""
    if msg.frame != ITEM_FRAME:
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    if msg.command != ITEM_COMMAND:
        return mavlink.MAV_MISSION_UNSUPPORTED
    if msg.z < 0:
        return mavlink.MAV_MISSION_INVALID_PARAM7
    return None
