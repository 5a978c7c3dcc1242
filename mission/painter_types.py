"""What the painter is configured with, the phases it goes through, and the setpoints it asks for."""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PainterConfig:
    standoff_m: float = 1.0  # Delta: waiting point distance before the target
    approach_speed_mps: float = 0.3
    hold_gain_per_s: float = 1.5  # x/z correction while approaching
    arrive_tolerance_m: float = 0.05
    arrive_speed_mps: float = 0.08
    arrive_yaw_tolerance_rad: float = math.radians(2.0)
    settle_time_s: float = 0.6
    retreat_distance_m: float = 0.3  # back-off before heading for the next dot
    approach_overshoot_m: float = 0.8  # give up if this far past the expected contact
    imu_interval_us: int = 4000  # HIGHRES_IMU requested at 250 Hz
    position_interval_us: int = 20000
    return_battery_fraction: float = 0.25  # go home for a fresh pack below this, between dots
    full_battery_fraction: float = 0.95  # a swapped pack
    swap_timeout_s: float = 900.0  # give up waiting for the crew


class Phase(enum.Enum):
    WAIT_DRAWING = "waiting_drawing"
    READY = "ready"
    CONFIGURE = "configure"
    ARM = "arming"
    TAKEOFF = "takeoff"
    OFFBOARD = "offboard"
    GOTO = "painting"
    APPROACH = "approach"
    RETREAT = "retreat"
    SORTIE_END = "battery_return"  # going home for a fresh pack
    SWAP = "battery_swap"  # on the pad, waiting for the crew
    RETURN = "returning"
    COMPLETE = "complete"
    FAILED = "failed"


@dataclass
class Setpoint:
    """Offboard setpoint in R_rho: position or velocity, with yaw psi; neither: hold where it is (NaN)."""

    psi_rad: float
    position_rho_m: np.ndarray | None = None
    velocity_rho_mps: np.ndarray | None = None
