"""Telemetry streams: what each link sends, how often, built from what (PX4's mavlink streams).

Defaults are PX4's "onboard" (API) and "normal" (GCS) profiles; SET_MESSAGE_INTERVAL
changes them per link (:meth:`LinkState.reset_stream`).  Messages are built when due from
the vehicle's current state; the scheduler queues them, the host flushes once per frame.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink

from autopilot import telemetry
from autopilot.commander import Commander
from autopilot.hal import PoseSample, VehicleHal
from autopilot.link import UdpLink
from dotpaint.mavlink_udp import Payload

# Default streams (Hz), as PX4's "onboard" (API) and "normal" (GCS) profiles.
API_STREAMS_HZ = {"HEARTBEAT": 1, "HIGHRES_IMU": 50, "ATTITUDE_QUATERNION": 50, "ATTITUDE": 20,
                  "LOCAL_POSITION_NED": 30, "GLOBAL_POSITION_INT": 5, "EXTENDED_SYS_STATE": 5, "SYS_STATUS": 1,
                  "BATTERY_STATUS": 1, "HOME_POSITION": 0.5, "SYSTEM_TIME": 1, "MISSION_CURRENT": 1}
GCS_STREAMS_HZ = {"HEARTBEAT": 1, "ATTITUDE": 10, "ATTITUDE_QUATERNION": 10, "LOCAL_POSITION_NED": 10,
                  "GLOBAL_POSITION_INT": 5, "EXTENDED_SYS_STATE": 1, "SYS_STATUS": 1, "BATTERY_STATUS": 1,
                  "HOME_POSITION": 0.5, "SYSTEM_TIME": 1, "HIGHRES_IMU": 5, "MISSION_CURRENT": 1}

STREAM_IDS = {name: getattr(mavlink, f"MAVLINK_MSG_ID_{name}") for name in API_STREAMS_HZ}
STREAM_NAMES = {v: k for k, v in STREAM_IDS.items()}


@dataclass
class Stream:
    interval_us: int
    next_due_us: int = 0


@dataclass
class LinkState:
    link: UdpLink
    default_hz: dict[str, float]
    streams: dict[str, Stream] = field(default_factory=dict)
    next_due_us: int = 0  # the earliest stream's: ticks before it skip the scan (most ticks at 250 Hz)

    def reset_stream(self, name: str, interval_us: int | None) -> None:
        """Set a stream's interval; None restores the default, <= 0 stops it."""
        if interval_us is None:
            hz = self.default_hz.get(name, 0)
            interval_us = int(1e6 / hz) if hz > 0 else -1
        if interval_us <= 0:
            self.streams.pop(name, None)
        else:
            self.streams[name] = Stream(interval_us)
        self.next_due_us = 0


class TelemetryBuilder:
    """Builds a stream's message from the vehicle's state of the moment."""

    def __init__(self, hal: VehicleHal, commander: Commander, params, pose: Callable[[], PoseSample]):
        self.hal = hal
        self.commander = commander
        self.params = params
        self.pose = pose  # the pose the autopilot flies on (HAL or external vision)

    def build(self, name: str, mav: mavlink.MAVLink) -> mavlink.MAVLink_message | Payload | None:
        """None: nothing to say (PX4 sends LOCAL_POSITION_NED only while the position is valid,
        which is how a client knows it may arm a vehicle that flies on vision)."""
        c, pose = self.commander, self.pose()
        if name == "HEARTBEAT":
            return telemetry.heartbeat(mav, c)
        if name == "HIGHRES_IMU":
            return telemetry.highres_imu(self.hal.read_imu())
        if name == "ATTITUDE":
            return telemetry.attitude(pose, self.hal.read_imu())
        if name == "ATTITUDE_QUATERNION":
            return telemetry.attitude_quaternion(pose, self.hal.read_imu())
        if name == "LOCAL_POSITION_NED":
            return telemetry.local_position_ned(pose) if pose.valid else None
        if name == "EXTENDED_SYS_STATE":
            return telemetry.extended_sys_state(mav, c)
        if name == "SYS_STATUS":
            return telemetry.sys_status(mav, self.hal.read_battery())
        if name == "BATTERY_STATUS":
            return telemetry.battery_status(mav, self.hal.read_battery(), self.params)
        if name == "HOME_POSITION":
            return telemetry.home_position(mav, c)
        if name == "SYSTEM_TIME":
            return telemetry.system_time(self.hal.time_us())
        if name == "GLOBAL_POSITION_INT":
            return telemetry.global_position_int(mav, pose, c)
        if name == "MISSION_CURRENT":
            return mav.mission_current_encode(min(c.mission_seq, max(0, len(c.mission_legs) - 1)))
        raise KeyError(name)


def queue_due(links: list[LinkState], now_us: int,
              build: Callable[[str, mavlink.MAVLink], mavlink.MAVLink_message | Payload | None]) -> None:
    """Queue every stream message due at ``now_us`` on its link."""
    for state in links:
        if now_us < state.next_due_us:
            continue
        next_due_us = now_us + 1_000_000 if not state.streams else 1 << 62
        for name, stream in state.streams.items():
            if now_us >= stream.next_due_us:
                stream.next_due_us = max(stream.next_due_us + stream.interval_us, now_us)
                msg = build(name, state.link.mav)
                if msg is not None:
                    state.link.queue(msg)
            if stream.next_due_us < next_due_us:  # the earliest, in the same pass (a tick at 250 Hz scans them all)
                next_due_us = stream.next_due_us
        state.next_due_us = next_due_us
