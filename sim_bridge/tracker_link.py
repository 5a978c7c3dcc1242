"""The tracker model on the vehicle's API link: VO samples as MAVLink ODOMETRY from compid 197
(MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY), re-initialised at each arming on the pad, signed as the link is."""
from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from dotpaint import frames
from dotpaint.mavlink_udp import Payload, enable_signing, payload_encoder
from dotpaint.px4 import AUTOPILOT_SYSID
from sim_bridge.vehicle import SimVehicle
from sim_bridge.vo import VisualOdometry, VoParams


_ODOMETRY = payload_encoder(mavlink.MAVLink_odometry_message)  # 30 Hz: straight into its payload


class TrackerLink:
    def __init__(self, params: VoParams, rng: np.random.Generator, signing_key: bytes | None):
        self.vo = VisualOdometry(params, rng)
        self.mav = mavlink.MAVLink(None, srcSystem=AUTOPILOT_SYSID, srcComponent=mavlink.MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY)
        if signing_key is not None:
            enable_signing(self.mav, signing_key)
        self._was_armed = False

    def step(self, vehicle: SimVehicle, armed: bool) -> list[Payload]:
        """The ODOMETRY messages of the samples due now (packed by :attr:`mav` when sent)."""
        time_s, armed_now = vehicle.time_s(), armed and not self._was_armed
        self._was_armed = armed
        if not armed_now and not self.vo.has_work(time_s):
            return []  # most ticks: no image taken, none delivered
        position, r_w_flu = vehicle.true_pose_w()
        if armed_now:
            self.vo.reset(time_s, position, r_w_flu)
        messages = []
        for sample in self.vo.step(time_s, position, r_w_flu):
            q = frames.rotmat_to_quat_wxyz(sample.r_frd_from_body_frd)
            cov = [self.vo.params.noise_m ** 2] + [0.0] * 20
            messages.append(_ODOMETRY(
                sample.time_us, mavlink.MAV_FRAME_LOCAL_FRD, mavlink.MAV_FRAME_BODY_FRD,
                *map(float, sample.position_frd_m), list(map(float, q)), math.nan, math.nan, math.nan, math.nan,
                math.nan, math.nan, cov, [math.nan] + [0.0] * 20, sample.reset_counter,
                mavlink.MAV_ESTIMATOR_TYPE_VISION, 100))
        return messages
