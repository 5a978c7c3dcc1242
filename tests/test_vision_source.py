"""The autopilot on external vision never touches the HAL's pose."""
import numpy as np

from autopilot.hal import BatterySample, ImuSample
from autopilot.link import LinkConfig
from autopilot.node import AutopilotNode
from autopilot.vision_source import VisionPositionSource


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
        assert node.commander.arm(0.4, True, False, 1.0) == 0
    finally:
        node.close()


def test_vision_times_out_like_px4():
    src = VisionPositionSource()
    src.on_vision(1.0, np.zeros(3), np.zeros(3), 0.0)
    assert src.pose(1.3).valid and not src.pose(1.5).valid
