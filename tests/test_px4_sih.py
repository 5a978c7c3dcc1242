"""The mission computer's own link, vehicle state and actions (mission/) against real PX4 with PX4's own physics
(SIH, no world): take-off, an offboard hold, Return, landing and auto-disarm, judged as the painter judges them
(:mod:`mission.actions`: outcomes from the vehicle's observed state).  Skipped without a PX4 build."""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from dotpaint import frames
from dotpaint.choices import ActionName
from dotpaint.px4 import TYPE_MASK_POSITION_YAW, LinkPorts, Px4Mode
from mission.actions import Outcome, VehicleActions
from mission.link import VehicleLink, mavlink
from mission.vehicle_state import LANDED_ON_GROUND, VehicleState
from sim_bridge.px4_process import SIH_MODEL, Px4Process
from test_px4_sitl import px4_dir

INSTANCE = 43
WALL_LIMIT_S = 120.0
TICK_S = 0.02


class Client:
    """The mission computer's link, vehicle state and actions in a loop of their own: read, update, act, stream."""

    def __init__(self, port: int):
        self.link = VehicleLink(port)
        self.vehicle = VehicleState(use_local_position=True)
        self.actions = VehicleActions(self.link.send, self.link.mav, self.vehicle)

    def pump(self, seconds: float, setpoint_ned: tuple[float, float, float] | None = None) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            for msg in self.link.receive():
                if not self.link.from_autopilot(msg):
                    continue
                self.vehicle.update(msg)
                if msg.get_type() == "COMMAND_ACK":
                    self.actions.handle_ack(msg)
            self.actions.poll(self.vehicle.time_s)
            if setpoint_ned is not None:
                self.link.send(self.link.mav.set_position_target_local_ned_encode(
                    int(self.vehicle.time_s * 1000), 1, 1, mavlink.MAV_FRAME_LOCAL_NED, TYPE_MASK_POSITION_YAW,
                    *setpoint_ned, 0, 0, 0, 0, 0, 0, 0.0, 0.0))
            time.sleep(TICK_S)

    def until(self, done, what: str, setpoint_ned=None) -> None:
        deadline = time.monotonic() + WALL_LIMIT_S
        while not done():
            if time.monotonic() > deadline:
                raise TimeoutError(f"{what}: not seen in {WALL_LIMIT_S:.0f} s")
            self.pump(0.1, setpoint_ned)

    def act(self, start, name: str, setpoint_ned=None) -> None:
        """Start an action and see it done; a refusal or silence is asked again (PX4 refuses to arm while its
        estimate settles), until the wall-clock limit."""
        deadline = time.monotonic() + WALL_LIMIT_S
        start(self.vehicle.time_s)
        while self.actions.outcome(name) != Outcome.DONE:
            if time.monotonic() > deadline:
                raise TimeoutError(f"{name}: {self.actions.current.describe()}")
            if self.actions.outcome(name) in (Outcome.REFUSED, Outcome.NO_ANSWER):
                start(self.vehicle.time_s)
            self.pump(0.1, setpoint_ned)


def test_mission_computer_flies_px4_sih_takeoff_offboard_return_land(tmp_path):
    ports = LinkPorts.for_instance(INSTANCE)
    px4 = Px4Process(Path(px4_dir()), tmp_path / "px4", INSTANCE, ports, 1.0,
                     {"MAV_SYS_ID": 1, "MIS_TAKEOFF_ALT": 2.0, "RTL_RETURN_ALT": 3.0, "RTL_DESCEND_ALT": 3.0},
                     model=SIH_MODEL)
    client = Client(ports.api_remote)
    try:
        client.until(lambda: client.vehicle.heartbeat_seen, "PX4's heartbeat")
        client.until(lambda: client.vehicle.position_rho_m is not None, "a local position")
        client.act(client.actions.arm, ActionName.ARM)
        home = client.vehicle.position_rho_m.copy()  # where it armed: PX4's home (its local origin is where EKF2 began)
        client.act(client.actions.takeoff, ActionName.TAKEOFF)
        client.until(lambda: client.vehicle.position_rho_m is not None and client.vehicle.position_rho_m[2] > 1.5,
                     "2 m after take-off")
        here = client.vehicle.position_rho_m
        hold = tuple(float(v) for v in frames.rho_to_ned(np.array([here[0], here[1], 2.0])))
        client.pump(1.0, hold)  # setpoints streaming before the switch, as PX4 requires
        client.act(client.actions.offboard, ActionName.OFFBOARD, hold)
        client.pump(5.0, hold)
        assert client.vehicle.mode == Px4Mode.OFFBOARD and client.vehicle.armed
        client.act(client.actions.return_home, ActionName.RETURN)
        client.until(lambda: not client.vehicle.armed and client.vehicle.landed_state == LANDED_ON_GROUND,
                     "landed and disarmed after Return")
        # back where it armed, as PX4's estimate has it: SIH's GPS-fused local position wanders about a metre over
        # the flight (seen 1.07 m and 1.13 m from the arming point), so this is PX4's Return semantics, not precision
        assert math.hypot(*(client.vehicle.position_rho_m[:2] - home[:2])) < 1.5
    finally:
        client.link.close()
        px4.stop()
