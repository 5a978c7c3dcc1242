"""MAV_CMD_INJECT_FAILURE, as PX4's ``failure`` command (obeyed only with SYS_FAILURE_EN 1).

A failure is applied where the autopilot meets its vehicle, as PX4 applies it in its drivers and
simulator: :class:`FaultyHal` wraps the HAL (a stuck gyro or accelerometer, a motor off, a battery that reads
wrong) and :meth:`FailureInjector.vision` filters the external vision (off), so the
flight code, the telemetry and the mission computer all see the failed sensor.  A battery that reads wrong
reports, as PX4's failure injection does, the remaining charge just below the threshold ``SYS_FAIL_BAT_LVL``
selects (1 low, 2 critical, 3 emergency), so that stage of the low-battery failsafe acts.  What each does to a
mission is in docs/reliability.md ("Vehicle faults").
"""
from __future__ import annotations

import dataclasses

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from autopilot.hal import BatterySample, ImuSample, PoseSample, VehicleHal
from autopilot.params import ParamStore
from dotpaint.px4 import FAILURE_TYPES, FAILURE_UNITS

SUPPORTED = {
    mavlink.FAILURE_UNIT_SENSOR_GYRO: (mavlink.FAILURE_TYPE_STUCK,),
    mavlink.FAILURE_UNIT_SENSOR_ACCEL: (mavlink.FAILURE_TYPE_STUCK,),
    mavlink.FAILURE_UNIT_SENSOR_VIO: (mavlink.FAILURE_TYPE_OFF,),  # stuck: EKF2 rejects it by its innovations; not here
    mavlink.FAILURE_UNIT_SYSTEM_MOTOR: (mavlink.FAILURE_TYPE_OFF,),
    mavlink.FAILURE_UNIT_SYSTEM_BATTERY: (mavlink.FAILURE_TYPE_WRONG,),
}
BATTERY_WRONG_MARGIN = 0.01  # below the selected threshold (PX4's trigger_margin)
BATTERY_LEVEL_THRESHOLDS = {1: "BAT_LOW_THR", 2: "BAT_CRIT_THR", 3: "BAT_EMERGEN_THR"}  # SYS_FAIL_BAT_LVL ->
UNIT_NAMES = {value: name for name, value in FAILURE_UNITS.items()}
TYPE_NAMES = {value: name for name, value in FAILURE_TYPES.items()}
Vision = tuple[tuple[float, float, float], tuple[float, float, float], float]  # position, velocity NED, yaw


class FailureInjector:
    """The active failures: unit -> (type, instance); instance 0 is every instance (PX4)."""

    def __init__(self, params: ParamStore):
        self.params = params
        self.active: dict[int, tuple[int, int]] = {}
        self._stuck_imu: ImuSample | None = None

    def inject(self, unit: int, failure_type: int, instance: int) -> int:
        """A MAV_RESULT: ACCEPTED, or UNSUPPORTED for a unit or type this vehicle cannot fail."""
        if failure_type == mavlink.FAILURE_TYPE_OK and unit in SUPPORTED:
            self.active.pop(unit, None)
        elif failure_type in SUPPORTED.get(unit, ()):
            self.active[unit] = (failure_type, instance)
        else:
            return mavlink.MAV_RESULT_UNSUPPORTED
        if unit in (mavlink.FAILURE_UNIT_SENSOR_GYRO, mavlink.FAILURE_UNIT_SENSOR_ACCEL):
            self._stuck_imu = None  # a new failure sticks at the next sample
        return mavlink.MAV_RESULT_ACCEPTED

    def imu(self, sample: ImuSample) -> ImuSample:
        gyro = mavlink.FAILURE_UNIT_SENSOR_GYRO in self.active
        accel = mavlink.FAILURE_UNIT_SENSOR_ACCEL in self.active
        if not (gyro or accel):
            return sample
        if self._stuck_imu is None:
            self._stuck_imu = sample
        return dataclasses.replace(sample, gyro_frd_radps=self._stuck_imu.gyro_frd_radps if gyro else sample.gyro_frd_radps,
                                   accel_frd_mps2=self._stuck_imu.accel_frd_mps2 if accel else sample.accel_frd_mps2)

    def vision(self, measurement: Vision) -> Vision | None:
        """The vision measurement the estimator gets: None while the vision is off."""
        return None if mavlink.FAILURE_UNIT_SENSOR_VIO in self.active else measurement

    def battery(self, sample: BatterySample) -> BatterySample:
        if mavlink.FAILURE_UNIT_SYSTEM_BATTERY not in self.active:
            return sample
        threshold = self.params[BATTERY_LEVEL_THRESHOLDS[int(self.params["SYS_FAIL_BAT_LVL"])]]
        return dataclasses.replace(sample, remaining_fraction=max(threshold - BATTERY_WRONG_MARGIN, 0.0))

    def motors(self, thrust_fraction: np.ndarray) -> np.ndarray:
        failure = self.active.get(mavlink.FAILURE_UNIT_SYSTEM_MOTOR)
        if failure is None:
            return thrust_fraction
        out = np.array(thrust_fraction, float)
        if failure[1] == 0:
            out[:] = 0.0
        elif 1 <= failure[1] <= len(out):
            out[failure[1] - 1] = 0.0
        return out


class FaultyHal:
    """The vehicle as the autopilot sees it through its failed parts (a :class:`VehicleHal`)."""

    def __init__(self, hal: VehicleHal, failures: FailureInjector):
        self._hal = hal
        self.failures = failures

    def time_us(self) -> int:
        return self._hal.time_us()

    def read_imu(self) -> ImuSample:
        return self.failures.imu(self._hal.read_imu())

    def read_pose(self) -> PoseSample:
        return self._hal.read_pose()

    def read_battery(self) -> BatterySample:
        return self.failures.battery(self._hal.read_battery())

    def write_motors(self, thrust_fraction: np.ndarray) -> None:
        self._hal.write_motors(self.failures.motors(thrust_fraction))
