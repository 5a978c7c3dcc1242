"""The virtual autopilot: commander + controller + MAVLink links and routing.

The host (``sim_bridge``) calls :meth:`AutopilotNode.poll` to service the
links and :meth:`AutopilotNode.tick` once per control period.  Messages for
other components (e.g. the mission computer, compid 191) are forwarded
between links as PX4 does with forwarding enabled.
"""
from __future__ import annotations

import math
import sys
from typing import Callable

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from autopilot import mission_exec, telemetry
from autopilot.streams import GCS_STREAMS_HZ, API_STREAMS_HZ, STREAM_NAMES, LinkState, TelemetryBuilder, queue_due
from autopilot.commander import ACCEPTED, DENIED, Commander
from autopilot.control import MulticopterController
from autopilot.hal import AirframeParams, VehicleHal
from autopilot.link import LinkConfig, TlogWriter, UdpLink
from autopilot.airframe import NOMINAL_AIRFRAME
from autopilot.failsafe import BatteryFailsafe, FailureDetector
from autopilot.failure_injection import TYPE_NAMES, UNIT_NAMES, FailureInjector, FaultyHal
from autopilot.param_service import ParamService
from autopilot.params import ParamStore
from autopilot.vision_source import VisionPositionSource
from dotpaint import frames
from dotpaint.mission_protocol import MissionServer
from dotpaint.px4 import AUTOPILOT_COMPID, AUTOPILOT_SYSID, FORCE_ARM_MAGIC, Px4Mode

FAILED, UNSUPPORTED = mavlink.MAV_RESULT_FAILED, mavlink.MAV_RESULT_UNSUPPORTED
IDLE_MOTOR_FRACTION = 0.05
LOW_THRUST_OF_HOVER = 0.6  # PX4's land detector, hover thrust known: below 60 % of it is low thrust

class AutopilotNode:
    def __init__(self, hal: VehicleHal, links: list[LinkConfig], params: ParamStore | None = None,
                 tlog: TlogWriter | None = None, vision: VisionPositionSource | None = None,
                 airframe: AirframeParams = NOMINAL_AIRFRAME):
        """``vision``: take position from external vision (ODOMETRY / VISION_POSITION_ESTIMATE)
        instead of the HAL's pose; then the HAL's pose is never read."""
        self.params = params or ParamStore()
        self.failures = FailureInjector(self.params)
        self.hal = FaultyHal(hal, self.failures)
        self.vision = vision
        self.tlog = tlog
        self.links = [LinkState(UdpLink(c, tlog), c.streams_hz) for c in links]
        for state in self.links:
            for name in state.default_hz:
                state.reset_stream(name, None)
        self.commander = Commander(self.params, self.status_text)
        self.telemetry = TelemetryBuilder(self.hal, self.commander, self.params, lambda: self.pose)
        self.controller = MulticopterController(airframe, self.params.gains())
        self.param_service = ParamService(self.params, self.send_all,
                                          on_gains=lambda: self.controller.set_gains(self.params.gains()))
        self.battery_failsafe = BatteryFailsafe(self.params, self.commander, self.status_text)
        self.failure_detector = FailureDetector(self.params, self.commander, self.status_text)
        self._position_resets = 0  # the vision source's, as last passed on to the commander
        self._low_thrust_n = LOW_THRUST_OF_HOVER * airframe.mass_kg * frames.STANDARD_GRAVITY_MPS2
        # One mission store for all links; answers go back on the link that asked.
        self._reply_link: UdpLink | None = None
        self.missions = MissionServer(self._reply, self.links[0].link.mav, mission_exec.item_error,
                                      mission_exec.MAX_ITEMS, clock=lambda: hal.time_us() * 1e-6,
                                      on_change=self._mission_changed)
        self.message_hooks: list[Callable[[UdpLink, mavlink.MAVLink_message], None]] = []
        self._last_tick_us: int | None = None
        self.pose = self.vision.pose(0.0) if vision is not None else hal.read_pose()

    # -- I/O ---------------------------------------------------------------
    def poll(self) -> int:
        """Read every link; handle or forward each message.  Returns the count."""
        count = 0
        for state in self.links:
            for msg in state.link.receive():
                count += 1
                self.dispatch(state, msg)
        return count

    def link_state(self, name: str) -> LinkState:
        return next(s for s in self.links if s.link.name == name)

    def _reply(self, msg: mavlink.MAVLink_message) -> None:
        if self._reply_link is not None:
            self._reply_link.send(msg)

    def _mission_changed(self, items: list) -> None:
        self.commander.load_mission(mission_exec.legs_from_items(items, self.commander.home_ned))

    def status_text(self, severity: int, text: str) -> None:
        self.send_all(lambda mav: mav.statustext_encode(severity, text.encode()[:50]))

    def send_all(self, build: Callable[[mavlink.MAVLink], mavlink.MAVLink_message],
                 links: list[LinkState] | None = None) -> None:
        """``build(mav)`` packed for each of ``links`` (default: every link), in its own sequence."""
        for state in self.links if links is None else links:
            state.link.send(build(state.link.mav))

    def dispatch(self, source: LinkState, msg: mavlink.MAVLink_message) -> None:
        """Handle a message addressed to us and forward what is for others."""
        target_sys = getattr(msg, "target_system", 0)
        target_comp = getattr(msg, "target_component", 0)
        for_us = target_sys in (0, AUTOPILOT_SYSID) and target_comp in (0, AUTOPILOT_COMPID)
        if not for_us or target_sys == 0 or target_comp == 0:
            self._forward(source, msg, target_sys, target_comp)
        for hook in self.message_hooks:
            hook(source.link, msg)
        if for_us:
            try:
                self._handle(source, msg)
            except Exception as exc:  # one malformed message must never stop the vehicle
                print(f"autopilot: dropped {msg.get_type()} from {msg.get_srcSystem()}/{msg.get_srcComponent()}: "
                      f"{exc!r}", file=sys.stderr)

    def _forward(self, source: LinkState, msg: mavlink.MAVLink_message, target_sys: int, target_comp: int) -> None:
        if msg.get_type() == "SETUP_SIGNING":
            return
        others = [s for s in self.links if s is not source]
        known = [s for s in others if any(sys == target_sys and (target_comp == 0 or comp == target_comp)
                                          for sys, comp in s.link.seen)] if target_sys else []
        for state in known or others:
            state.link.forward(msg.get_msgbuf())

    # -- message handling ----------------------------------------------------
    def _handle(self, source: LinkState, msg: mavlink.MAVLink_message) -> None:
        kind = msg.get_type()
        now_s = self.hal.time_us() * 1e-6
        if kind == "SET_POSITION_TARGET_LOCAL_NED":
            self.commander.offboard_setpoint(now_s, msg.coordinate_frame, msg.type_mask, (msg.x, msg.y, msg.z),
                                             (msg.vx, msg.vy, msg.vz), msg.yaw, msg.yaw_rate)
        elif kind in ("COMMAND_LONG", "COMMAND_INT"):
            self._command(source, msg, now_s)
        elif kind.startswith("PARAM_"):
            self.param_service.handle(source.link, msg)
        elif kind.startswith("MISSION_"):
            self._reply_link = source.link
            self.missions.handle(msg, locked=self.commander.mode == Px4Mode.MISSION)
        elif kind == "TIMESYNC" and msg.tc1 == 0:
            source.link.send(source.link.mav.timesync_encode(self.hal.time_us() * 1000, msg.ts1))
        elif kind == "SETUP_SIGNING":
            self._setup_signing(source, msg)
        elif kind in ("ODOMETRY", "VISION_POSITION_ESTIMATE") and self.vision is not None:
            self._on_vision(msg, now_s)

    def _on_vision(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        if msg.get_type() == "ODOMETRY":
            if msg.frame_id not in (mavlink.MAV_FRAME_LOCAL_FRD, mavlink.MAV_FRAME_LOCAL_NED):
                return
            velocity = (msg.vx, msg.vy, msg.vz)
            if msg.child_frame_id == mavlink.MAV_FRAME_BODY_FRD and all(map(math.isfinite, velocity)):
                velocity = tuple(frames.quat_wxyz_to_rotmat(np.array(msg.q)) @ np.array(velocity))  # as PX4 does
            measurement = self.failures.vision(((msg.x, msg.y, msg.z), velocity, frames.yaw_of_quat_wxyz(msg.q)))
        else:
            measurement = self.failures.vision(((msg.x, msg.y, msg.z), (math.nan,) * 3, msg.yaw))
        if measurement is not None:
            self.vision.on_vision(now_s, *measurement)

    def _setup_signing(self, source: LinkState, msg: mavlink.MAVLink_message) -> None:
        """Accept a new key on this link only while disarmed (PX4); never forwarded."""
        if self.commander.armed:
            self.status_text(4, "SETUP_SIGNING refused: armed")
            return
        source.link.set_signing_key(bytes(msg.secret_key))
        self.status_text(6, f"Signing key set on {source.link.name} link")

    def _command(self, source: LinkState, msg: mavlink.MAVLink_message, now_s: float) -> None:
        """Exactly one COMMAND_ACK per command (MAVSDK sends unused params as NaN)."""
        cmd = msg.command
        p = [v if math.isfinite(v) else 0.0 for v in (msg.param1, msg.param2, msg.param3, msg.param4)]
        try:
            result = self._execute(source, cmd, p, now_s)
        except (ValueError, IndexError, KeyError) as exc:
            self.status_text(3, f"Command {cmd} failed: {exc}"[:50])
            result = FAILED
        source.link.send(source.link.mav.command_ack_encode(cmd, result, 0, 0, msg.get_srcSystem(),
                                                            msg.get_srcComponent()))

    def _execute(self, source: LinkState, cmd: int, p: list[float], now_s: float) -> int:
        c = self.commander
        if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            aligned = self.vision is None or self.vision.tilt_aligned(self.hal.time_us())
            result = c.arm(now_s, p[0] > 0.5, int(p[1]) == FORCE_ARM_MAGIC, self.hal.read_battery().remaining_fraction,
                           aligned)
        elif cmd == mavlink.MAV_CMD_NAV_TAKEOFF:
            result = c.takeoff(now_s)
        elif cmd == mavlink.MAV_CMD_NAV_LAND:
            result = c.set_mode(now_s, Px4Mode.LAND)
        elif cmd == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            result = c.set_mode(now_s, Px4Mode.RTL)
        elif cmd == mavlink.MAV_CMD_DO_SET_MODE:
            mode = Px4Mode.from_main_sub(int(p[1]), int(p[2])) if int(p[0]) & 1 else None
            result = c.set_mode(now_s, mode) if mode else UNSUPPORTED
        elif cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(source, int(p[0]), p[1])
        elif cmd == mavlink.MAV_CMD_REQUEST_MESSAGE:
            result = self._send_requested(source, int(p[0]))
        elif cmd == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            result = self._send_requested(source, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        elif cmd == mavlink.MAV_CMD_MISSION_START:
            result = c.start_mission(now_s, int(p[0]) if p[0] > 0 else 0)
        elif cmd == mavlink.MAV_CMD_INJECT_FAILURE:
            result = self._inject_failure(int(p[0]), int(p[1]), int(p[2]))
        elif cmd == mavlink.MAV_CMD_DO_SET_HOME:
            result = FAILED if self.commander.armed else ACCEPTED
            if result == ACCEPTED and p[0] >= 0.5:
                self.commander.set_home(self.pose.position_ned_m)
        else:
            result = UNSUPPORTED
        return result

    def _inject_failure(self, unit: int, failure_type: int, instance: int) -> int:
        if self.params["SYS_FAILURE_EN"] != 1:
            self.status_text(4, "Failure injection disabled (SYS_FAILURE_EN)")
            return DENIED
        result = self.failures.inject(unit, failure_type, instance)
        if result == ACCEPTED:
            self.status_text(4, f"Failure injected: {UNIT_NAMES[unit]} {TYPE_NAMES[failure_type]}"
                                + (f" (instance {instance})" if instance else ""))
        return result

    def _set_interval(self, source: LinkState, msg_id: int, interval_us: float) -> int:
        name = STREAM_NAMES.get(msg_id)
        if name is None:
            return DENIED
        source.reset_stream(name, None if interval_us == 0 else int(interval_us))
        return ACCEPTED

    def _send_requested(self, source: LinkState, msg_id: int) -> int:
        mav = source.link.mav
        if msg_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            source.link.send(telemetry.autopilot_version(mav))
        elif msg_id in STREAM_NAMES:
            msg = self.telemetry.build(STREAM_NAMES[msg_id], mav)
            if msg is None:
                return FAILED  # e.g. LOCAL_POSITION_NED without a valid position
            source.link.send(msg)
        else:
            return DENIED
        return ACCEPTED

    # -- control tick --------------------------------------------------------
    def tick(self) -> None:
        """One control period: mode logic, control, motor output, streams."""
        now_us = self.hal.time_us()
        dt_s = 0.0 if self._last_tick_us is None else (now_us - self._last_tick_us) * 1e-6
        self._last_tick_us = now_us
        imu = self.hal.read_imu()
        if self.vision is not None:
            self.vision.on_imu(imu, disarmed=not self.commander.armed)
            self.pose = self.vision.pose(now_us * 1e-6)
            if self.vision.position_resets != self._position_resets:
                self._position_resets = self.vision.position_resets
                self.commander.position_reset(self.vision.last_reset_ned_m)
        else:
            self.pose = self.hal.read_pose()
        pose = self.pose
        self.battery_failsafe.update(now_us * 1e-6, self.hal.read_battery().remaining_fraction)
        self.failure_detector.update(now_us * 1e-6, pose.r_ned_from_frd)
        setpoint = self.commander.step(now_us * 1e-6, pose)
        if setpoint is None:
            self.controller.reset()
            motors = np.full(4, IDLE_MOTOR_FRACTION if self.commander.armed else 0.0)
            self.commander.low_thrust = True
        else:
            control = self.controller.update(dt_s, setpoint, pose, imu.gyro_frd_radps)
            motors = control.motors
            self.commander.low_thrust = control.thrust_n < self._low_thrust_n
        self.hal.write_motors(motors)
        self.missions.poll()  # re-request a lost item, cancel a stalled upload (PX4: every 250 ms)
        self._mission_progress()
        queue_due(self.links, now_us, self.telemetry.build)

    def _mission_progress(self) -> None:
        for kind, seq in self.commander.take_mission_events():
            if kind == "reached":
                self.send_all(lambda mav, s=seq: mav.mission_item_reached_encode(s))
            else:
                self.send_all(lambda mav, s=seq: mav.mission_current_encode(s))

    def flush(self) -> None:
        """Send the queued telemetry of every link."""
        for state in self.links:
            state.link.flush()

    def close(self) -> None:
        for state in self.links:
            state.link.close()
        if self.tlog is not None:
            self.tlog.close()


def default_links(ports) -> list[LinkConfig]:
    """GCS and API links on PX4 SITL's ports (see :class:`dotpaint.px4.LinkPorts`)."""
    return [LinkConfig("gcs", ports.gcs_local, ports.gcs_remote, streams_hz=dict(GCS_STREAMS_HZ)),
            LinkConfig("api", ports.api_local, ports.api_remote, streams_hz=dict(API_STREAMS_HZ))]
