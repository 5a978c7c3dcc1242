"""Position source from external vision, as PX4 EKF2 with EV fusion sees it.

The mission computer's localiser sends its pose (ODOMETRY, LOCAL_FRD, or
VISION_POSITION_ESTIMATE) at >= 30 Hz.  Position and velocity come from the
latest one, extrapolated to now; attitude from a complementary filter on
the IMU (gyro integration, roll/pitch from the accelerometer when it sees
only gravity, yaw from the vision heading).  No vision for ``timeout_s``
(PX4: ~0.4 s) makes the position invalid.
"""
from __future__ import annotations

import math

import numpy as np

from autopilot.hal import ImuSample, PoseSample
from dotpaint.frames import STANDARD_GRAVITY_MPS2
from dotpaint import frames



class VisionPositionSource:
    def __init__(self, timeout_s: float = 0.4, accel_gain: float = 0.3, gyro_bias_gain: float = 0.05,
                 gate_mps2: float = 0.1, yaw_gain: float = 1.0):
        """Gains tuned in simulation: 0.5-0.6 deg rms tilt error in 2 m steps (0.5/0.5 m/s^2 gate: 1.8)."""
        self.timeout_s = timeout_s
        self.accel_gain = accel_gain  # rad/s per unit of tilt error (Mahony k_p)
        self.gyro_bias_gain = gyro_bias_gain  # Mahony k_i: the gyro's turn-on bias
        self.gate = gate_mps2  # use the accelerometer only when it reads ~ g
        self.yaw_gain = yaw_gain
        self.gyro_bias = np.zeros(3)
        self.r_ned_from_frd = np.eye(3)
        self._vision_time_s = -math.inf
        self._position = np.zeros(3)
        self._velocity = np.zeros(3)
        self._vision_yaw: float | None = None
        self._last_imu_us: int | None = None
        self._steps = 0

    def on_vision(self, receive_time_s: float, position_ned: np.ndarray, velocity_ned: np.ndarray,
                  yaw_rad: float) -> None:
        first = self._vision_yaw is None
        self._vision_time_s = receive_time_s
        self._position = np.asarray(position_ned, float)
        self._velocity = np.where(np.isfinite(velocity_ned), velocity_ned, 0.0)
        self._vision_yaw = yaw_rad
        if first:  # align the heading at once, then track it
            roll, pitch, _ = frames.euler_zyx_of_rotmat(self.r_ned_from_frd)
            self.r_ned_from_frd = frames.rotmat_of_euler_zyx(roll, pitch, yaw_rad)

    def on_imu(self, imu: ImuSample) -> None:
        if self._last_imu_us is None:
            self._last_imu_us = imu.time_us
            return
        dt = (imu.time_us - self._last_imu_us) * 1e-6
        self._last_imu_us = imu.time_us
        if dt <= 0.0:
            return
        r = self.r_ned_from_frd
        omega = np.array(imu.gyro_frd_radps, float) - self.gyro_bias
        f = np.array(imu.accel_frd_mps2, float)
        norm = np.linalg.norm(f)
        if abs(norm - STANDARD_GRAVITY_MPS2) < self.gate:  # only gravity: a tilt reference
            measured_up = f / norm  # at rest the specific force points up
            predicted_up = r.T @ np.array([0.0, 0.0, -1.0])
            error = np.cross(measured_up, predicted_up)
            omega = omega + self.accel_gain * error
            self.gyro_bias -= self.gyro_bias_gain * error * dt
        if self._vision_yaw is not None:
            yaw_error = frames.wrap_angle_rad(self._vision_yaw - frames.yaw_of_rotmat(r))
            omega = omega + self.yaw_gain * yaw_error * (r.T @ np.array([0.0, 0.0, 1.0]))
        r = r @ _exp_so3(omega * dt)
        self._steps += 1
        if self._steps % 50 == 0:
            r = _orthonormal(r)  # rounding creeps in slowly: an SVD now and then is enough
        self.r_ned_from_frd = r

    def pose(self, now_s: float) -> PoseSample:
        age = now_s - self._vision_time_s
        valid = age <= self.timeout_s
        position = self._position + self._velocity * min(max(age, 0.0), self.timeout_s)
        return PoseSample(int(now_s * 1e6), position, self._velocity.copy(), self.r_ned_from_frd.copy(), valid)


def _exp_so3(w: np.ndarray) -> np.ndarray:
    angle = float(np.linalg.norm(w))
    k = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    if angle < 1e-9:
        return np.eye(3) + k
    return np.eye(3) + math.sin(angle) / angle * k + (1 - math.cos(angle)) / angle ** 2 * (k @ k)


def _orthonormal(r: np.ndarray) -> np.ndarray:
    u, _, vt = np.linalg.svd(r)
    return u @ vt
