"""PX4 identities every MAVLink side agrees on: modes, ids, ports.

Values follow PX4 SITL (see shared/notes/px4-compat.md) so that a client
written against this vehicle flies a real PX4 unchanged.
"""
from __future__ import annotations

import enum
import os
from dataclasses import dataclass
from pathlib import Path

PX4_DIR_ENV = "DOTPAINT_PX4_DIR"  # where a real PX4 SITL build is, when --px4-dir is not given
AUTOPILOT_SYSID = 1
AUTOPILOT_COMPID = 1
MISSION_COMPUTER_COMPID = 191  # MAV_COMP_ID_ONBOARD_COMPUTER
GCS_SYSID = 255
GCS_COMPID = 190  # MAV_COMP_ID_MISSIONPLANNER
FORCE_ARM_MAGIC = 21196  # MAV_CMD_COMPONENT_ARM_DISARM param2: arm or disarm whatever the checks say (PX4)

# PX4 SITL port plan, instance 0.  Instance i adds i to each.
GCS_LOCAL_PORT = 18570
GCS_REMOTE_PORT = 14550
API_LOCAL_PORT = 14580
API_REMOTE_PORT = 14540
PX4_SIMULATOR_PORT = 4560  # real PX4: its simulator_mavlink connects here (TCP), the MuJoCo world listens
PERIPHERAL_LOCAL_PORT = 14280  # real PX4: its link for the simulated peripherals (PX4's "onboard payload" port)
PERIPHERAL_REMOTE_PORT = 14030
CAMERA_PORT = 19410  # real PX4: the mission computer's camera input (the tracker's ODOMETRY straight from the world)


@dataclass(frozen=True)
class LinkPorts:
    """Where one vehicle instance listens and sends, per link."""

    gcs_local: int
    gcs_remote: int
    api_local: int
    api_remote: int
    px4_simulator: int  # TCP, real PX4 only (the world listens, PX4 connects)
    peripheral_local: int  # UDP, real PX4 only: PX4 binds it
    peripheral_remote: int  # UDP, real PX4 only: the simulator's battery monitor binds it
    camera: int  # UDP, real PX4 in vo only: the mission computer binds it, the tracker model sends to it

    @classmethod
    def for_instance(cls, instance: int) -> "LinkPorts":
        """PX4 SITL's plan (each port + N) for N < 10; above, where PX4's plan would make
        instance N's GCS port instance N+10's API port, a block of eight from 20000 + 10 N."""
        if not 0 <= instance < 4000:
            raise ValueError(f"vehicle instance {instance} outside 0..3999")
        if instance < 10:
            return cls(GCS_LOCAL_PORT + instance, GCS_REMOTE_PORT + instance,
                       API_LOCAL_PORT + instance, API_REMOTE_PORT + instance, PX4_SIMULATOR_PORT + instance,
                       PERIPHERAL_LOCAL_PORT + instance, PERIPHERAL_REMOTE_PORT + instance, CAMERA_PORT + instance)
        base = 20000 + 10 * instance
        return cls(*range(base, base + 8))


class Px4Mode(enum.Enum):
    """PX4 flight modes as (main_mode, sub_mode)."""

    MANUAL = (1, 0)
    ALTCTL = (2, 0)
    POSCTL = (3, 0)
    TAKEOFF = (4, 2)
    LOITER = (4, 3)
    MISSION = (4, 4)
    RTL = (4, 5)
    LAND = (4, 6)
    OFFBOARD = (6, 0)

    @property
    def custom_mode(self) -> int:
        main, sub = self.value
        return (main << 16) | (sub << 24)

    @classmethod
    def from_main_sub(cls, main: int, sub: int) -> "Px4Mode | None":
        """The mode of a DO_SET_MODE request; sub only matters for AUTO (4)."""
        key = (int(main), int(sub) if int(main) == 4 else 0)
        return next((mode for mode in cls if mode.value == key), None)

    @classmethod
    def from_custom_mode(cls, custom_mode: int) -> "Px4Mode | None":
        return cls.from_main_sub((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)


# MAV_CMD_INJECT_FAILURE's units and types by the names of PX4's ``failure`` command (MAVLink's FAILURE_UNIT_*,
# FAILURE_TYPE_* values; written here so that this module needs no pymavlink)
FAILURE_UNITS = {"gyro": 0, "accel": 1, "mag": 2, "baro": 3, "gps": 4, "optical_flow": 5, "vio": 6,
                 "distance_sensor": 7, "airspeed": 8, "battery": 100, "motor": 101, "servo": 102, "avoidance": 103,
                 "rc_signal": 104, "mavlink_signal": 105}
FAILURE_TYPES = {"ok": 0, "off": 1, "stuck": 2, "garbage": 3, "wrong": 4, "slow": 5, "delayed": 6, "intermittent": 7}


# SET_POSITION_TARGET_LOCAL_NED type_mask bits (1 = ignore).
IGNORE_POSITION = 0b111
IGNORE_VELOCITY = 0b111 << 3
IGNORE_ACCEL = 0b111 << 6
FORCE_SETPOINT = 1 << 9
IGNORE_YAW = 1 << 10
IGNORE_YAW_RATE = 1 << 11
TYPE_MASK_POSITION_YAW = 0x09F8  # what MAVSDK sends for position + yaw
TYPE_MASK_VELOCITY_YAW = 0x09C7  # velocity + yaw


class Px4NotFound(ValueError):
    """No PX4 build where the user pointed (or nowhere pointed)."""


def find_px4_dir(px4_dir: str | Path | None) -> Path:
    """The PX4 build folder from the option or :data:`PX4_DIR_ENV`; :class:`Px4NotFound` with a one-line reason."""
    chosen = px4_dir or os.environ.get(PX4_DIR_ENV)
    if not chosen:
        raise Px4NotFound(f"--autopilot px4 needs a PX4 SITL build: give --px4-dir DIR or set {PX4_DIR_ENV} "
                          "(DIR holds bin/px4 and etc/, e.g. PX4-Autopilot/build/px4_sitl_default)")
    folder = Path(chosen).expanduser().resolve()
    for needed in ("bin/px4", "etc/init.d-posix/rcS"):
        if not (folder / needed).is_file():
            raise Px4NotFound(f"--px4-dir {folder}: no {needed} there (expected a px4_sitl_default build folder)")
    return folder
