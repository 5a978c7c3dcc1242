"""The hardware-abstraction interface between flight code and a vehicle.

``sim_bridge`` implements it over MuJoCo; a hardware port would implement it
over drivers.  Everything is in MAVLink conventions: body FRD, local NED,
SI units, microseconds of vehicle time.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass
class ImuSample:
    time_us: int
    accel_frd_mps2: np.ndarray  # specific force, body FRD
    gyro_frd_radps: np.ndarray  # body rates, FRD
    temperature_degc: float = 25.0


@dataclass
class PoseSample:
    """Output of the selected position source, in the local NED frame."""

    time_us: int
    position_ned_m: np.ndarray
    velocity_ned_mps: np.ndarray
    r_ned_from_frd: np.ndarray  # attitude as a rotation matrix
    valid: bool = True


@dataclass
class BatterySample:
    voltage_v: float
    current_a: float
    consumed_mah: float
    remaining_fraction: float  # 0..1
    cell_count: int


class VehicleHal(Protocol):
    """What the autopilot may read from and write to the vehicle."""

    def time_us(self) -> int: ...

    def read_imu(self) -> ImuSample: ...

    def read_pose(self) -> PoseSample: ...

    def read_battery(self) -> BatterySample: ...

    def write_motors(self, thrust_fraction: np.ndarray) -> None:
        """Four motor commands in [0, 1] of full thrust, PX4 quad-X order."""
        ...


@dataclass(frozen=True)
class AirframeParams:
    """What the controller needs to know of the airframe (nominal, not truth)."""

    mass_kg: float
    arm_length_m: float  # centre to motor, each axis (quad X: motors at (+-a, +-a))
    max_thrust_per_motor_n: float
    yaw_torque_per_thrust_m: float
    inertia_kgm2: tuple[float, float, float]
