"""``--localization vo``: the tracker's ODOMETRY (compid 197) and the IMU fused in our EKF
(:mod:`mission.localizer`); the fused pose is the mission's vehicle position and goes back to the
autopilot as ODOMETRY (PX4's external vision, >= 30 Hz)."""
from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from dotpaint import frames
from dotpaint.mavlink_udp import Payload, payload_encoder
from mission.localizer import LocalizerParams, VioLocalizer
from mission.vehicle_state import VehicleState


_ODOMETRY = payload_encoder(mavlink.MAVLink_odometry_message)  # once a frame: straight into its payload


class OnboardLocalization:
    def __init__(self, params: LocalizerParams | None = None):
        self.localizer = VioLocalizer(params)
        self._yaw_ned = 0.0  # the tracker's heading, passed on (the EKF estimates position only)
        self._last_vision_us = -1
        self._state_seen: np.ndarray | None = None  # the EKF state array the position below was made from
        self._rho: tuple[np.ndarray, np.ndarray] = (np.zeros(3), np.zeros(3))  # its position and velocity in R_rho

    def tracker(self, msg: mavlink.MAVLink_message) -> None:
        if msg.time_usec <= self._last_vision_us:
            return  # a frame sent again: already seen
        self._last_vision_us = msg.time_usec
        sigma = math.sqrt(msg.pose_covariance[0]) if msg.pose_covariance[0] > 0 else 0.01
        self.localizer.vision(msg.time_usec * 1e-6, np.array([msg.x, msg.y, msg.z]), sigma, msg.reset_counter)
        self._yaw_ned = frames.yaw_of_quat_wxyz(msg.q)

    def imu(self, msg: mavlink.MAVLink_message, vehicle: VehicleState) -> None:
        t = msg.time_usec * 1e-6
        loc = self.localizer
        loc.imu(t, np.array([msg.xacc, msg.yacc, msg.zacc]), vehicle.r_ned_from_frd)
        if loc.ekf.x is not self._state_seen:  # a new state (it predicts every IMU_PER_STEP samples): convert it
            self._state_seen = loc.ekf.x
            self._rho = frames.ned_to_rho(loc.position_ned), frames.ned_to_rho(loc.velocity_ned)
        vehicle.set_position(*self._rho, t)

    def odometry(self, now_s: float) -> Payload | None:
        """Our pose for the autopilot; None until the tracker has been heard (no valid position yet)."""
        loc = self.localizer
        if loc.reset_counter is None:
            return None
        var = loc.position_sigma_m() ** 2
        return _ODOMETRY(
            # LOCAL_NED (the sortie's tracker frame, north = its heading) for pose and velocity: real PX4 showed
            # that LOCAL_FRD never aligns its EKF2's yaw without another heading source (arming refused), and a
            # BODY_FRD velocity is rotated by the attitude
            int(round(now_s * 1e6)), mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_NED,
            *map(float, loc.position_ned), frames.quat_wxyz_of_yaw(self._yaw_ned), *map(float, loc.velocity_ned),
            math.nan, math.nan, math.nan, [var] + [0.0] * 20, [math.nan] + [0.0] * 20, loc.reset_counter,
            mavlink.MAV_ESTIMATOR_TYPE_VIO, 100)
