"""What the mission computer knows of the vehicle, from standard telemetry."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pymavlink.dialects.v20 import common as mavlink

from dotpaint import frames
from dotpaint.px4 import Px4Mode

LANDED_ON_GROUND = mavlink.MAV_LANDED_STATE_ON_GROUND
LANDED_IN_AIR = mavlink.MAV_LANDED_STATE_IN_AIR
POSITION_FRESH_S = 0.5  # the autopilot's position counts as valid this long after its last LOCAL_POSITION_NED


@dataclass
class VehicleState:
    time_s: float = 0.0  # latest vehicle time seen (time_boot_ms / time_usec)
    heartbeats: int = 0  # HEARTBEATs received from the autopilot so far
    armed: bool = False
    mode: Px4Mode | None = None
    landed_state: int = 0
    position_rho_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    velocity_rho_mps: np.ndarray = field(default_factory=lambda: np.zeros(3))
    position_time_s: float = -1.0
    autopilot_position_time_s: float = -1.0  # the autopilot's last LOCAL_POSITION_NED: it has a valid position
    psi_rad: float = 0.0  # yaw in R_rho
    battery_fraction: float = 1.0
    battery_seen: bool = False  # a BATTERY_STATUS arrived (until then the fraction is a guess)
    use_local_position: bool = True  # False: the mission's own localiser sets position and velocity
    attitude_q_wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)  # the autopilot's, body FRD to NED
    last_warning: str = ""  # the autopilot's latest STATUSTEXT of warning severity or worse
    _r_ned_from_frd: np.ndarray | None = field(default=None, repr=False)  # made from it when first asked

    @property
    def r_ned_from_frd(self) -> np.ndarray:
        """The autopilot's attitude as a matrix, made when asked: the quaternions come at 50 Hz and
        most of a mission (transits, gt) never reads them."""
        if self._r_ned_from_frd is None:
            self._r_ned_from_frd = frames.quat_wxyz_to_rotmat(self.attitude_q_wxyz)
        return self._r_ned_from_frd

    @property
    def heartbeat_seen(self) -> bool:
        return self.heartbeats > 0

    def update(self, msg) -> None:
        """Take one message from the autopilot (the caller checks where it came from)."""
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            self.heartbeats += 1
            self.armed = bool(msg.base_mode & 128)
            self.mode = Px4Mode.from_custom_mode(msg.custom_mode)
        elif kind == "LOCAL_POSITION_NED":
            self.autopilot_position_time_s = msg.time_boot_ms * 1e-3
            if not self.use_local_position:
                return
            self.position_rho_m = frames.ned_to_rho(np.array([msg.x, msg.y, msg.z]))
            self.velocity_rho_mps = frames.ned_to_rho(np.array([msg.vx, msg.vy, msg.vz]))
            self.position_time_s = msg.time_boot_ms * 1e-3
            self.time_s = max(self.time_s, self.position_time_s)
        elif kind == "ATTITUDE":
            self.psi_rad = frames.ned_yaw_to_psi(msg.yaw)
        elif kind == "ATTITUDE_QUATERNION":
            self.attitude_q_wxyz, self._r_ned_from_frd = (msg.q1, msg.q2, msg.q3, msg.q4), None
        elif kind == "EXTENDED_SYS_STATE":
            self.landed_state = msg.landed_state
        elif kind == "BATTERY_STATUS" and msg.battery_remaining >= 0:
            self.battery_fraction = msg.battery_remaining / 100.0
            self.battery_seen = True
        elif kind == "HIGHRES_IMU":
            self.time_s = max(self.time_s, msg.time_usec * 1e-6)
        elif kind == "STATUSTEXT" and msg.severity <= mavlink.MAV_SEVERITY_WARNING:
            self.last_warning = msg.text

    def autopilot_has_position(self, now_s: float) -> bool:
        """PX4 streams LOCAL_POSITION_NED only while its position is valid: arm only then."""
        return 0.0 <= now_s - self.autopilot_position_time_s <= POSITION_FRESH_S

    def set_position(self, position_rho_m: np.ndarray, velocity_rho_mps: np.ndarray, time_s: float) -> None:
        """The mission's own localisation (``use_local_position`` False) sets the position here."""
        self.position_rho_m = position_rho_m
        self.velocity_rho_mps = velocity_rho_mps
        self.position_time_s = time_s

    def position_at(self, time_s: float) -> np.ndarray:
        """Position extrapolated with the velocity from the last fix to ``time_s``."""
        dt = min(max(time_s - self.position_time_s, 0.0), 0.1)
        return self.position_rho_m + self.velocity_rho_mps * dt

    def speed_mps(self) -> float:
        return float(np.linalg.norm(self.velocity_rho_mps))


def yaw_error_rad(a: float, b: float) -> float:
    return abs(frames.wrap_angle_rad(a - b)) if math.isfinite(a) and math.isfinite(b) else math.inf
