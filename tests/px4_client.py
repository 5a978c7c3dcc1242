"""A small pymavlink client for the compatibility tests (GCS side, real UDP)."""
from __future__ import annotations

import collections
import math
import time

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from dotpaint.px4 import LinkPorts, Px4Mode


class Client:
    def __init__(self, port: int, sysid: int = 255, compid: int = 190):
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=sysid, source_component=compid)
        self.last: dict[str, object] = {}
        self.statustexts: list[str] = []
        self.backlog: collections.deque = collections.deque(maxlen=5000)  # received, not yet waited for
        self.sim_s = 0.0  # the vehicle's clock (time_boot_ms of its telemetry): test windows run on it
        self.wait(lambda: self.last.get("HEARTBEAT") is not None, 15, "no heartbeat")

    @classmethod
    def gcs(cls, instance: int, **kw) -> "Client":
        return cls(LinkPorts.for_instance(instance).gcs_remote, **kw)

    def pump(self, timeout: float = 0.05, most: int = 100):
        """Up to ``most`` messages: a caller that also sends (setpoints) must get control back."""
        msg = self.conn.recv_match(blocking=True, timeout=timeout)
        for _ in range(most):
            if msg is None:
                return
            kind = msg.get_type()
            if kind == "STATUSTEXT":
                self.statustexts.append(msg.text)
            if kind != "HEARTBEAT" or msg.get_srcComponent() == 1:
                self.last[kind] = msg
            if msg.get_srcComponent() == 1 and hasattr(msg, "time_boot_ms"):
                self.sim_s = max(self.sim_s, msg.time_boot_ms * 1e-3)
            self.backlog.append(msg)
            yield msg
            msg = self.conn.recv_match(blocking=False)

    def wait(self, predicate, timeout: float, what: str):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for _ in self.pump():
                pass
            if predicate():
                return
        raise AssertionError(f"timed out: {what}")

    def drain(self) -> None:
        """Forget what arrived so far: the next waits see only newer messages."""
        list(self.pump(0.0))
        self.backlog.clear()

    def wait_msg(self, kind: str, timeout: float = 3.0, cond=lambda m: True):
        """The oldest matching message not yet waited for (see :meth:`drain`)."""
        deadline = time.monotonic() + timeout
        while True:
            for msg in list(self.backlog):
                if msg.get_type() == kind and cond(msg):
                    self.backlog.remove(msg)
                    return msg
            if time.monotonic() > deadline:
                raise AssertionError(f"no {kind}")
            for _ in self.pump():
                pass

    def command(self, cmd: int, *params: float, target=(1, 1)) -> int:
        self.drain()
        p = (list(params) + [0.0] * 7)[:7]
        self.conn.mav.command_long_send(*target, cmd, 0, *p)
        return self.wait_msg("COMMAND_ACK", cond=lambda m: m.command == cmd).result

    def set_mode(self, mode: Px4Mode) -> int:
        main, sub = mode.value
        return self.command(mavlink.MAV_CMD_DO_SET_MODE, 1 | 128, main, sub)

    @property
    def mode(self) -> Px4Mode | None:
        return Px4Mode.from_custom_mode(self.last["HEARTBEAT"].custom_mode)

    @property
    def armed(self) -> bool:
        return bool(self.last["HEARTBEAT"].base_mode & 128)

    def wait_mode(self, mode: Px4Mode, timeout: float = 10.0):
        self.wait(lambda: self.mode == mode, timeout, f"mode {mode.name}")

    def position(self):
        self.drain()
        m = self.wait_msg("LOCAL_POSITION_NED")
        return m.x, m.y, m.z

    def arm_and_takeoff(self):
        assert self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
        assert self.command(mavlink.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)) == mavlink.MAV_RESULT_ACCEPTED
        self.wait(lambda: self.mode == Px4Mode.LOITER and self.last["LOCAL_POSITION_NED"].z < -1.9, 20,
                  "takeoff to MIS_TAKEOFF_ALT, then Hold")

    def setpoint(self, x=0.0, y=0.0, z=-2.0, vx=0.0, vy=0.0, vz=0.0, velocity=False, yaw=0.0, frame=1):
        mask = 0x09C7 if velocity else 0x09F8
        self.conn.mav.set_position_target_local_ned_send(0, 1, 1, frame, mask, x, y, z, vx, vy, vz, 0, 0, 0, yaw, 0)

    def set_param(self, name: str, value: float) -> float:
        self.drain()
        self.conn.mav.param_set_send(1, 1, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32)
        return self.wait_msg("PARAM_VALUE", cond=lambda m: m.param_id == name).param_value

    def for_sim_s(self, seconds: float):
        """A predicate: true once the vehicle's clock has run ``seconds`` from now."""
        end = self.sim_s + seconds
        return lambda: self.sim_s >= end

    def stream(self, until, timeout: float, what: str, **setpoint) -> None:
        """Keep streaming a setpoint (about 50 Hz wall) until ``until()``."""
        deadline = time.monotonic() + timeout
        while not until():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out: {what}")
            self.setpoint(**setpoint)
            list(self.pump(0.02))

    def landed_state(self) -> int:
        self.drain()
        return self.wait_msg("EXTENDED_SYS_STATE").landed_state
