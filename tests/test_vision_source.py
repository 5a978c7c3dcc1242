"""The autopilot on external vision never touches the HAL's pose, and arms only with its tilt aligned."""
import math

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from autopilot.hal import BatterySample, ImuSample
from autopilot.link import LinkConfig
from autopilot.node import AutopilotNode
from autopilot.vision_source import VisionPositionSource
from dotpaint import frames

G = frames.STANDARD_GRAVITY_MPS2


class NoPoseHal:
    def __init__(self):
        self.t_us = 0
        self.motors = np.zeros(4)

    def time_us(self):
        return self.t_us

    def read_imu(self):
        return ImuSample(self.t_us, np.array([0.0, 0.0, -9.80665]), np.zeros(3))

    def read_pose(self):
        raise AssertionError("ground truth read")

    def read_battery(self):
        return BatterySample(12.0, 1.0, 0.0, 1.0, 3)

    def write_motors(self, m):
        self.motors = m


def test_node_on_vision_runs_without_the_hal_pose():
    hal = NoPoseHal()
    node = AutopilotNode(hal, [LinkConfig("api", 0, 9)], vision=VisionPositionSource())
    try:
        for k in range(100):
            hal.t_us = k * 4000
            if k % 8 == 0:
                node.vision.on_vision(hal.t_us * 1e-6, np.array([1.0, 2.0, 0.0]), np.zeros(3), 0.3)
            node.tick()
        assert node.pose.valid and node.pose.position_ned_m[0] == 1.0
        assert abs(np.degrees(np.arctan2(node.pose.r_ned_from_frd[1, 0], node.pose.r_ned_from_frd[0, 0])) - 17.19) < 0.5
        assert node.commander.arm(0.4, True, False, 1.0, node.vision.tilt_aligned(hal.t_us)) == 0
    finally:
        node.close()


def test_vision_times_out_like_px4():
    src = VisionPositionSource()
    src.on_vision(1.0, np.zeros(3), np.zeros(3), 0.0)
    assert src.pose(1.3).valid and not src.pose(1.5).valid


def lying(pitch_rad: float, t_us: int, gyro=(0.0, 0.0, 0.0)) -> ImuSample:
    """The IMU of a vehicle at rest pitched by ``pitch_rad``: the specific force R^T (0, 0, -g)."""
    return ImuSample(t_us, np.array([G * math.sin(pitch_rad), 0.0, -G * math.cos(pitch_rad)]), np.array(gyro))


def tilt_error_rad(src: VisionPositionSource, pitch_rad: float) -> float:
    up_estimated = -np.array(src.pose(0.0).r_ned_from_frd)[2]  # "up" in the body, as the filter has it
    up_true = np.array([math.sin(pitch_rad), 0.0, -math.cos(pitch_rad)])
    return math.acos(min(1.0, float(up_estimated @ up_true)))


def test_a_vehicle_moved_while_unpowered_is_realigned_on_the_ground_and_only_there():
    """A drone lying against the wall (pitch 90 deg, which the filter followed) is carried back to its pad
    by the crew, a move its IMU never saw.  Disarmed and still, the first sample realigns the tilt from the
    accelerometer; armed, the filter alone is still tens of degrees off after a second."""
    for disarmed, bound_deg in ((True, 0.5), (False, None)):
        src = VisionPositionSource()
        t_us = 0
        for _ in range(2000):  # 8 s lying on its side: the estimate follows
            t_us += 4000
            src.on_imu(lying(math.pi / 2, t_us), disarmed=True)
        assert tilt_error_rad(src, math.pi / 2) < math.radians(0.5)
        for _ in range(250):  # 1 s upright on the pad
            t_us += 4000
            src.on_imu(lying(0.0, t_us), disarmed=disarmed)
        if bound_deg is not None:
            assert tilt_error_rad(src, 0.0) < math.radians(bound_deg) and src.tilt_aligned(t_us)
        else:
            assert tilt_error_rad(src, 0.0) > math.radians(40.0)


def test_arming_waits_for_a_still_vehicle_s_tilt_and_says_not_now():
    """Turning (or just moved): the tilt is not confirmed, arming is TEMPORARILY_REJECTED; once the vehicle
    lies still a moment it is confirmed (a normal pad start is never refused: its estimate is within 5 deg)."""
    hal = NoPoseHal()
    turning = [0.0, 0.0, 0.3]
    hal.read_imu = lambda: ImuSample(hal.t_us, np.array([0.0, 0.0, -G]), np.array(turning))
    said = []
    node = AutopilotNode(hal, [LinkConfig("api", 0, 9)], vision=VisionPositionSource())
    node.commander.status_text = lambda severity, text: said.append(text)
    try:
        def run(ticks: int, start: int) -> None:
            for k in range(start, start + ticks):
                hal.t_us = k * 4000
                if k % 8 == 0:
                    node.vision.on_vision(hal.t_us * 1e-6, np.zeros(3), np.zeros(3), 0.0)
                node.tick()
        run(100, 0)
        assert node.commander.arm(0.4, True, False, 1.0, node.vision.tilt_aligned(hal.t_us)) == \
            mavlink.MAV_RESULT_TEMPORARILY_REJECTED and said[-1] == "Arming denied: attitude not aligned"
        turning[2] = 0.0
        run(10, 100)
        assert node.commander.arm(0.44, True, False, 1.0, node.vision.tilt_aligned(hal.t_us)) == 0
    finally:
        node.close()
