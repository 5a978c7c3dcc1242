"""Position source from external vision, as PX4 EKF2 with EV fusion sees it.

The mission computer's localiser sends its pose (ODOMETRY, LOCAL_FRD, or
VISION_POSITION_ESTIMATE) at >= 30 Hz.  Position and velocity come from the
latest one, extrapolated to now; attitude from a complementary filter on
the IMU (gyro integration, roll/pitch from the accelerometer when it sees
only gravity, yaw from the vision heading).  No vision for ``timeout_s``
(PX4: ~0.4 s) makes the position invalid.  A gap longer than the vision's period
(``DEAD_RECKON_AFTER_S``) is bridged by dead reckoning from the accelerometer
(EKF2's inertial prediction without aiding): it drifts, but holds the velocity
long enough for the position-loss failsafe's descent (:mod:`autopilot.commander`).
The vision's return after it is a position reset, counted with its jump, as
EKF2 reports its resets: the commander moves its hold point by the jump
(PX4's flight tasks do likewise), so that a hold stays where it physically was.

On the ground and disarmed, the tilt is checked against the accelerometer: a
still vehicle whose estimate is more than ``ALIGNED_TILT_RAD`` off is realigned
at once from the accelerometer (EKF2's tilt alignment; from 90 deg the filter
alone, at rest, is within 5 deg after ~6 s, but has wound its gyro bias up to
0.16 rad/s meanwhile, which carries it back out to 19 deg: within 5 deg for good
after ~20 s, test_vision_source's case in a loop), and the commander
refuses to arm until the tilt is known to be within that bound
(:meth:`VisionPositionSource.tilt_aligned`).  Seen: a drone tipped against the
wall, put back on its pad by the crew (a move the IMU never saw), armed with
its estimate 73 deg off and flipped at take-off.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numba
import numpy as np

from autopilot.hal import ImuSample, PoseSample
from dotpaint.frames import STANDARD_GRAVITY_MPS2
from dotpaint import frames


ALIGNED_TILT_RAD = math.radians(5.0)  # estimated up vs the accelerometer's, disarmed: beyond it, realign
COS_ALIGNED_TILT = math.cos(ALIGNED_TILT_RAD)
STILL_RADPS = 0.05  # gyro magnitude of a vehicle at rest (its noise and turn-on bias are ~0.01)
AT_REST_ACCEL_MPS2 = 0.5  # |specific force| - g of a vehicle at rest: wider than the filter's gate (a biased
# accelerometer can sit outside that one for good, and arming must not wait on it)
DEAD_RECKON_AFTER_S = 0.1  # vision older than this (3-5 of its periods): integrate the IMU instead of extrapolating
TILT_CHECK_MAX_AGE_S = 0.5  # a tilt check older than this (no still, disarmed sample since) is unknown


class AttitudeFilterGains(NamedTuple):
    """What :func:`_attitude_step` reads, by name (a record numba passes by value)."""

    tilt_p_radps: float  # Mahony k_p: rad/s per unit of tilt error
    gyro_bias_i: float  # Mahony k_i: the gyro's turn-on bias
    gravity_gate_mps2: float  # the accelerometer is a tilt reference only while | |f| - g | is below this


class VisionPositionSource:
    """The attitude filter runs at the IMU rate: its step is one compiled call (:func:`_attitude_step`)."""

    def __init__(self, timeout_s: float = 0.4, accel_gain: float = 0.3, gyro_bias_gain: float = 0.05,
                 gate_mps2: float = 0.1, yaw_gain: float = 1.0):
        """Gains tuned in simulation: 0.5-0.6 deg rms tilt error in 2 m steps (0.5/0.5 m/s^2 gate: 1.8)."""
        self.timeout_s = timeout_s
        self.yaw_gain = yaw_gain
        self.gyro_bias = np.zeros(3)
        self._r = np.eye(3)  # r_ned_from_frd
        self.gains = AttitudeFilterGains(float(accel_gain), float(gyro_bias_gain), float(gate_mps2))
        self._vision_time_s = -math.inf
        self._position = np.zeros(3)
        self._velocity = np.zeros(3)
        self._vision_yaw: float | None = None
        self._last_imu_us: int | None = None
        self._steps = 0
        self._tilt_checked_us: int | None = None  # the last still, disarmed sample that confirmed the tilt
        self._dead_reckoned: tuple[np.ndarray, np.ndarray] | None = None  # (position, velocity) NED, vision stale
        self.position_resets = 0  # vision back after dead reckoning: how many times, and the last jump
        self.last_reset_ned_m = np.zeros(3)

    def on_vision(self, receive_time_s: float, position_ned: Sequence[float], velocity_ned: Sequence[float],
                  yaw_rad: float) -> None:
        """``position_ned``, ``velocity_ned``: three numbers each (NaN velocity axes: unknown, taken as 0)."""
        first = self._vision_yaw is None
        self._vision_time_s = receive_time_s
        self._position = np.array(position_ned, float)
        # per axis in Python, then one array: numpy's where/isfinite on three numbers cost more (50 Hz)
        self._velocity = np.array([float(v) if math.isfinite(v) else 0.0 for v in velocity_ned])
        self._vision_yaw = yaw_rad
        if self._dead_reckoned is not None:
            self.last_reset_ned_m = self._position - self._dead_reckoned[0]
            self.position_resets += 1
        self._dead_reckoned = None
        if first:  # align the heading at once, then track it
            roll, pitch, _ = frames.euler_zyx_of_rotmat(self._r)
            self._r = np.array(frames.rotmat_of_euler_zyx(roll, pitch, yaw_rad), float)

    def on_imu(self, imu: ImuSample, disarmed: bool = False) -> None:
        """One IMU sample; ``disarmed``: on the ground, where a still vehicle's tilt is checked (and
        realigned if it is off)."""
        if self._last_imu_us is None:
            self._last_imu_us = imu.time_us
            return
        dt = (imu.time_us - self._last_imu_us) * 1e-6
        self._last_imu_us = imu.time_us
        if dt <= 0.0:
            return
        gyro, accel = imu.gyro_frd_radps, imu.accel_frd_mps2
        if disarmed:
            self._check_tilt(imu)
        yaw_rate = 0.0  # about R^T (0, 0, 1): toward the vision heading
        if self._vision_yaw is not None:
            yaw_rate = self.yaw_gain * frames.wrap_angle_rad(self._vision_yaw - frames.yaw_of_rotmat(self._r))
        self._r = _attitude_step(self._r, self.gyro_bias, gyro, accel, dt, yaw_rate, self.gains)
        self._steps += 1
        if self._steps % 50 == 0:
            self._r = _orthonormal(self._r)  # rounding creeps in slowly: an SVD now and then is enough
        age_s = imu.time_us * 1e-6 - self._vision_time_s
        if self._vision_yaw is not None and age_s > DEAD_RECKON_AFTER_S:
            self._dead_reckon(accel, dt, age_s)

    def _dead_reckon(self, accel_frd: np.ndarray, dt: float, age_s: float) -> None:
        """One IMU step of inertial navigation from the last vision fix (extrapolated to where it starts)."""
        if self._dead_reckoned is None:
            self._dead_reckoned = (self._position + self._velocity * (age_s - dt), self._velocity.copy())
        position, velocity = self._dead_reckoned
        acceleration = self._r @ accel_frd + frames.GRAVITY_NED_MPS2
        velocity = velocity + acceleration * dt
        self._dead_reckoned = (position + velocity * dt, velocity)

    def _check_tilt(self, imu: ImuSample) -> None:
        """Disarmed: a still sample confirms the tilt, or, the measured up (f/|f|) more than ALIGNED_TILT_RAD
        off the estimated one (R^T (0, 0, -1)), resets it from the accelerometer keeping the heading (the
        filter's step on the same sample then finds nothing left to correct)."""
        gx, gy, gz = imu.gyro_frd_radps.tolist()
        fx, fy, fz = imu.accel_frd_mps2.tolist()
        norm = math.sqrt(fx * fx + fy * fy + fz * fz)
        if gx * gx + gy * gy + gz * gz >= STILL_RADPS ** 2 or abs(norm - STANDARD_GRAVITY_MPS2) >= AT_REST_ACCEL_MPS2:
            return
        self._tilt_checked_us = imu.time_us
        r = self._r
        if -(fx * r[2, 0] + fy * r[2, 1] + fz * r[2, 2]) / norm >= COS_ALIGNED_TILT:
            return
        roll, pitch = frames.roll_pitch_of_specific_force_frd((fx, fy, fz))
        yaw = self._vision_yaw if self._vision_yaw is not None else frames.yaw_of_rotmat(self._r)
        self._r = np.array(frames.rotmat_of_euler_zyx(roll, pitch, yaw), float)

    def tilt_aligned(self, now_us: int) -> bool:
        """The commander's arming check: the tilt was confirmed by a still, disarmed sample lately."""
        return self._tilt_checked_us is not None and now_us - self._tilt_checked_us <= TILT_CHECK_MAX_AGE_S * 1e6

    def pose(self, now_s: float) -> PoseSample:
        age = now_s - self._vision_time_s
        valid = age <= self.timeout_s
        if self._dead_reckoned is not None:
            position, velocity = self._dead_reckoned
            return PoseSample(int(now_s * 1e6), position, velocity, self._r, valid)
        position = self._position + self._velocity * min(max(age, 0.0), self.timeout_s)
        # the velocity and attitude arrays are replaced, never changed in place: the sample may share them (250 Hz)
        return PoseSample(int(now_s * 1e6), position, self._velocity, self._r, valid)


# typed: compiled (or loaded from the cache) at import, not at its first call in flight (README, "Speed")
@numba.njit((numba.float64[:, :], numba.float64[:], numba.float64[:], numba.float64[:], numba.float64, numba.float64,
             numba.typeof(AttitudeFilterGains(0.0, 0.0, 0.0))), cache=True)
def _attitude_step(r, gyro_bias, gyro, accel, dt, yaw_rate, gains):
    """One IMU sample of the complementary filter: the new R (a new array); ``gyro_bias`` is updated in place.

    The gyro minus its bias, plus (while the accelerometer reads only gravity: |f| - g within the gate)
    the tilt error's correction (Mahony's k_p and k_i), plus ``yaw_rate`` about
    R^T (0, 0, 1); then R times the exponential of the rotation over ``dt`` (Rodrigues).
    """
    wx, wy, wz = gyro[0] - gyro_bias[0], gyro[1] - gyro_bias[1], gyro[2] - gyro_bias[2]
    fx, fy, fz = accel[0], accel[1], accel[2]
    norm = math.sqrt(fx * fx + fy * fy + fz * fz)
    if abs(norm - STANDARD_GRAVITY_MPS2) < gains.gravity_gate_mps2:  # only gravity: a tilt reference
        ux, uy, uz = fx / norm, fy / norm, fz / norm  # at rest the specific force points up
        px, py, pz = -r[2, 0], -r[2, 1], -r[2, 2]  # "up" predicted in the body: R^T (0, 0, -1)
        ex, ey, ez = uy * pz - uz * py, uz * px - ux * pz, ux * py - uy * px
        k, kb = gains.tilt_p_radps, gains.gyro_bias_i
        wx, wy, wz = wx + k * ex, wy + k * ey, wz + k * ez
        gyro_bias[0] = gyro_bias[0] - kb * ex * dt
        gyro_bias[1] = gyro_bias[1] - kb * ey * dt
        gyro_bias[2] = gyro_bias[2] - kb * ez * dt
    if yaw_rate != 0.0:
        wx, wy, wz = wx + yaw_rate * r[2, 0], wy + yaw_rate * r[2, 1], wz + yaw_rate * r[2, 2]
    x, y, z = wx * dt, wy * dt, wz * dt
    angle = math.sqrt(x * x + y * y + z * z)
    if angle < 1e-9:
        a, b = 1.0, 0.0
    else:
        a, b = math.sin(angle) / angle, (1 - math.cos(angle)) / angle ** 2
    # exp = I + a K + b K^2 with K the cross-product matrix of (x, y, z)
    xx, yy, zz, xy, xz, yz = x * x, y * y, z * z, x * y, x * z, y * z
    e = np.empty((3, 3))
    e[0, 0], e[0, 1], e[0, 2] = 1.0 - b * (yy + zz), -a * z + b * xy, a * y + b * xz
    e[1, 0], e[1, 1], e[1, 2] = a * z + b * xy, 1.0 - b * (xx + zz), -a * x + b * yz
    e[2, 0], e[2, 1], e[2, 2] = -a * y + b * xz, a * x + b * yz, 1.0 - b * (xx + yy)
    out = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            out[i, j] = r[i, 0] * e[0, j] + r[i, 1] * e[1, j] + r[i, 2] * e[2, j]
    return out


def _orthonormal(r: np.ndarray) -> np.ndarray:
    u, _, vt = np.linalg.svd(r)
    return u @ vt
