"""Offboard setpoints as PX4 takes them: SET_POSITION_TARGET_LOCAL_NED in LOCAL_NED or BODY_NED,
position / velocity / both, yaw or yaw rate (type_mask bits set = ignore), NaN axes holding."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autopilot.control import Setpoint
from dotpaint import frames
from dotpaint.px4 import IGNORE_POSITION, IGNORE_VELOCITY, IGNORE_YAW, IGNORE_YAW_RATE

MAV_FRAME_LOCAL_NED, MAV_FRAME_BODY_NED = 1, 8


@dataclass
class OffboardTarget:
    time_s: float
    type_mask: int
    position_ned_m: np.ndarray
    velocity_ned_mps: np.ndarray
    yaw_rad: float
    yaw_rate_radps: float


def parse_target(now_s: float, frame: int, type_mask: int, pos, vel, yaw: float, yaw_rate: float,
           here_ned_m: np.ndarray, here_yaw_rad: float) -> OffboardTarget | None:
    """The target of one setpoint message, in LOCAL_NED; None for a frame PX4 refuses."""
    # per axis in Python, then one array each: numpy's where/isfinite on three numbers cost more (one per frame)
    pos = np.array([float(p) if math.isfinite(p) else h for p, h in zip(pos, here_ned_m.tolist())])  # NaN: held
    vel = np.array([float(v) if math.isfinite(v) else 0.0 for v in vel])
    yaw = yaw if math.isfinite(yaw) else here_yaw_rad
    yaw_rate = yaw_rate if math.isfinite(yaw_rate) else 0.0
    if frame == MAV_FRAME_BODY_NED:  # body-yaw-aligned, origin at the vehicle
        rot = frames.rot_z(here_yaw_rad)
        pos, vel = rot @ pos + here_ned_m, rot @ vel
    elif frame != MAV_FRAME_LOCAL_NED:
        return None
    return OffboardTarget(now_s, type_mask, pos, vel, yaw, yaw_rate)


def to_setpoint(t: OffboardTarget) -> Setpoint:
    """What the controller follows for a target: the axes its type_mask does not ignore."""
    mask = t.type_mask
    return Setpoint(
        position_ned_m=None if mask & IGNORE_POSITION == IGNORE_POSITION else t.position_ned_m,
        velocity_ned_mps=None if mask & IGNORE_VELOCITY == IGNORE_VELOCITY else t.velocity_ned_mps,
        yaw_rad=None if mask & IGNORE_YAW else t.yaw_rad,
        yaw_rate_radps=0.0 if mask & IGNORE_YAW_RATE else t.yaw_rate_radps,
    )
