"""``dotpaint mission``: the mission computer.

Talks to the vehicle only through MAVLink (``--url``, PX4 SITL's API link by
default) and to the world through zenoh.  Receives the drawing from a
ground station by the mission protocol, waits for MAV_CMD_MISSION_START,
paints, returns home.

``--lockstep``: tick on the simulator's frame marks (SYSTEM_TIME) and answer
each with the frame's setpoint, so that runs are deterministic; otherwise
tick every 20 ms of wall time, as against a real autopilot.
"""
from __future__ import annotations

import argparse
import math
import select
import sys
import time
from pathlib import Path

import numpy as np
import zenoh

from dotpaint import airframe, bus, frames
from dotpaint.lifecycle import freeze_startup_heap, stop_on_signals
from dotpaint.mavlink_udp import Payload, PortInUse, payload_encoder, read_key_file
from dotpaint.ports import Port, check_free
from dotpaint.px4 import (AUTOPILOT_SYSID, MISSION_COMPUTER_COMPID, TYPE_MASK_POSITION_YAW, TYPE_MASK_VELOCITY_YAW,
                          LinkPorts)
from mission.actions import VehicleActions
from mission.drawing_upload import DrawingReceiver
from dotpaint.wall import PROJECTIONS
from dotpaint.checks import check_options
from dotpaint.choices import Estimator, Localization, WallModel
from mission.estimator_choice import make_estimator
from mission.estimators import RigidEstimate
from mission.journal import Journal
from mission.link import CameraLink, SerialVehicleLink, VehicleLink, mavlink
from mission.painter import PaintMission
from mission.painter_types import PainterConfig, Setpoint, painter_config
from mission.plan import build_plan
from mission.publisher import StatePublisher
from mission.vehicle_state import VehicleState

TICK_S = 0.02
LINK_LOST_S = 3.0  # no message from the autopilot for this long (wall clock): it is gone
STALL_S = 1.0  # a loop pass this much later than the last (wall clock): this process was stopped
STATUS_REPEAT_S = 1.0  # the status is put again this often: a late or reconnected listener sees the last one
# Localisation error at contacts, as it matters to the wall fit: ground truth, or the tracker + EKF,
# whose drift moves contacts 3-6 cm off a line fitted over the ~150 s a segment takes.
CONTACT_SIGMA_M = {Localization.GT: 0.002, Localization.VO: 0.015}
HEARTBEAT_S = 1.0
_SET_POSITION_TARGET = payload_encoder(mavlink.MAVLink_set_position_target_local_ned_message)  # once a frame


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="dotpaint mission", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--instance", type=int, default=0, help="vehicle instance N: MAVLink port 14540 + N, zenoh 7447 + 10 N")
    p.add_argument("--url", help="the autopilot: udpin:HOST:PORT (default udpin:127.0.0.1:14540 + N, PX4 SITL's API link, "
                                 "or a router's) or serial:DEVICE:BAUD (a flight controller's TELEM port)")
    p.add_argument("--camera-url", help="where the tracker (camera) sends its ODOMETRY, udpin:HOST:PORT, when it "
                                        "is not routed through the autopilot's link (a camera on the companion "
                                        "computer, as with a real PX4)")
    p.add_argument("--target-system", type=int, default=AUTOPILOT_SYSID, help="the autopilot's MAVLink system id")
    p.add_argument("--signing-key", type=Path, help="MAVLink 2 signing key file: sign everything, accept only signed")
    p.add_argument("--estimator", default=Estimator.PAPER, type=Estimator, choices=list(Estimator))
    p.add_argument("--wall-model", default=WallModel.FLAT, type=WallModel, choices=list(WallModel),
                   help="what the operator knows: a flat wall, or flat segments of unknown number and angles")
    p.add_argument("--projection", default="viewer", choices=PROJECTIONS,
                   help="desired dot positions on a segmented wall: viewer (paper eq. 15) or fresco (unrolled)")
    p.add_argument("--pad-reach", type=float, default=airframe.PAD_REACH_M,
                   help="distance from the centre of gravity to the pad's touching surface along +y_b, m")
    p.add_argument("--nominal-distance", type=float, default=frames.NOMINAL_DISTANCE_M,
                   help="d: operator told to stand d m from O_w")
    p.add_argument("--home-height", type=float, default=airframe.HOME_HEIGHT_M, help="height of the drone's CoG on the home pad, m")
    p.add_argument("--standoff", type=float, default=PainterConfig.standoff_m, help="Delta, m")
    p.add_argument("--approach-speed", type=float, default=PainterConfig.approach_speed_mps, help="m/s")
    p.add_argument("--lockstep", action="store_true", help="tick on the simulator's frame marks")
    p.add_argument("--localization", default=Localization.GT, type=Localization, choices=list(Localization),
                   help="gt: fly on the autopilot's LOCAL_POSITION_NED; vo: fuse HIGHRES_IMU and the tracker's "
                        "ODOMETRY (compid 197) in our EKF and send the result to the autopilot as ODOMETRY")
    p.add_argument("--journal", type=Path, help="durable mission state (JSON lines); resumed from if it exists")
    p.add_argument("--return-battery", type=float, default=PainterConfig.return_battery_fraction,
                   help="go home for a fresh battery below this state of charge (0..1), between dots")
    p.add_argument("--zenoh-port", type=int, help="zenoh listen port on 127.0.0.1 (default 7447 + 10 N)")
    p.add_argument("--vehicle", help="zenoh namespace (default vN)")
    p.add_argument("--wait-listener", type=float, default=0.0, metavar="S",
                   help="before starting, wait up to S s (wall clock) for a subscriber of the mission status")
    p.add_argument("--exit-when-done", action="store_true", help="exit once the mission completed or failed")
    args = p.parse_args(argv)
    try:
        check_options(args, "--standoff", "--approach-speed", "--return-battery", "--instance")
        ports = LinkPorts.for_instance(args.instance)
    except ValueError as exc:  # InputError is one
        p.error(str(exc))
    args.url = args.url or f"udpin:127.0.0.1:{ports.api_remote}"
    scheme, _, address = args.url.partition(":")
    host, _, port = address.rpartition(":")
    if scheme not in ("udpin", "serial") or not host or not port.isdigit() or not 0 < int(port) < 10_000_000:
        p.error(f"--url {args.url!r}: expected udpin:HOST:PORT or serial:DEVICE:BAUD")
    if scheme == "udpin" and int(port) > 65535:
        p.error(f"--url {args.url!r}: port {port} outside 1..65535")
    args.serial = scheme == "serial"
    args.host, args.port = host, int(port)  # serial: the device and its baud rate
    args.camera = None
    if args.camera_url:
        scheme, _, address = args.camera_url.partition(":")
        camera_host, _, camera_port = address.rpartition(":")
        if scheme != "udpin" or not camera_host or not camera_port.isdigit() or not 0 < int(camera_port) < 65536:
            p.error(f"--camera-url {args.camera_url!r}: expected udpin:HOST:PORT")
        args.camera = (camera_host, int(camera_port))
    args.zenoh_port = args.zenoh_port or bus.zenoh_ports(args.instance)[0]
    args.vehicle = args.vehicle or f"v{args.instance}"
    return args


class MissionComputer:
    def __init__(self, args: argparse.Namespace, session: zenoh.Session):
        self.args = args
        self.localization = None
        if args.localization == Localization.VO:
            # imported only here: filterpy pulls in scipy.stats (0.9 s of start-up a gt run does not need)
            from mission.localizer import localizer_params
            from mission.onboard_localization import OnboardLocalization
            self.localization = OnboardLocalization(localizer_params(args.estimator))
        key = read_key_file(args.signing_key) if args.signing_key else None
        self.link = (SerialVehicleLink(args.host, args.port, args.target_system, key) if args.serial
                     else VehicleLink(args.port, args.target_system, key, args.host))
        self.camera = CameraLink(*args.camera) if args.camera is not None else None
        self.vehicle = VehicleState(use_local_position=args.localization == Localization.GT)
        self.publisher = StatePublisher(session, args.vehicle)
        self.actions = VehicleActions(self.link.send, self.link.mav, self.vehicle)
        initial = RigidEstimate(np.array([0.0, -args.nominal_distance, args.home_height]), 0.0, 0)
        config = painter_config(args.estimator, args.localization, standoff_m=args.standoff,
                                approach_speed_mps=args.approach_speed, return_battery_fraction=args.return_battery)
        self.journal = Journal(args.journal) if args.journal else None
        saved = self.journal.load() if self.journal else None
        estimator = make_estimator(args.estimator, initial, args.wall_model, args.projection, args.pad_reach,
                                   CONTACT_SIGMA_M[args.localization])
        self.mission = PaintMission(config, estimator, self.actions,
                                    self.publisher, self.vehicle, self.journal, odometry_resets=self.localization is not None,
                                    send_now=self._send_setpoint, pad_reach_m=args.pad_reach)
        self.receiver = DrawingReceiver(self.link.send, self.link.mav)
        if saved is not None:
            self.receiver.lock()
            self.mission.resume(saved, 0.0)
        self.stop = False
        self._last_heartbeat_wall = 0.0
        self._heartbeat_peer: tuple[str, int] | None = None  # the autopilot address the last idle heartbeat went to
        self._last_heartbeat_vehicle = -math.inf
        self._last_status_wall = 0.0
        self._last_imu_us = -1
        self._answered_ms = -1  # the last lockstep frame answered
        self._last_setpoint: Payload | None = None
        self._sockets = [self.link.fileno()] + ([self.camera.fileno()] if self.camera is not None else [])

    # -- message handling -----------------------------------------------------
    def handle(self, msg) -> float | None:
        """Process one message; returns a lockstep frame time if it is a frame mark."""
        kind = msg.get_type()
        if kind == "ODOMETRY" and msg.get_srcComponent() == mavlink.MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY:
            if self.localization is not None and msg.get_srcSystem() == self.link.target_system:
                self.localization.tracker(msg)
            return None
        if kind.startswith("MISSION_") and getattr(msg, "target_component", None) == MISSION_COMPUTER_COMPID:
            self._drawing(msg)
        elif kind == "COMMAND_LONG" and msg.target_component == MISSION_COMPUTER_COMPID:
            self._command(msg)
        if not self.link.from_autopilot(msg):
            return None  # the vehicle state is the autopilot's word only
        if kind == "HIGHRES_IMU":
            if msg.time_usec <= self._last_imu_us:
                return None  # a frame sent again: already seen
            self._last_imu_us = msg.time_usec
        self.vehicle.update(msg)
        if kind == "HIGHRES_IMU":
            if self.localization is not None:
                self.localization.imu(msg, self.vehicle)
            self.mission.imu(msg.time_usec * 1e-6, msg.yacc)
        elif kind == "COMMAND_ACK":
            self.actions.handle_ack(msg)
        elif kind == "SYSTEM_TIME":
            return msg.time_boot_ms * 1e-3
        return None

    def _drawing(self, msg) -> None:
        self.receiver.handle(msg)
        if self.receiver.dots is not None and not self.mission.running and not self.receiver.locked:
            self.mission.load(build_plan(self.receiver.dots, self.mission.estimator.registration_sides))

    def _command(self, msg) -> None:
        if msg.command == mavlink.MAV_CMD_MISSION_START:
            started = self.mission.start(self.vehicle.time_s)  # a repeated start is accepted, not a refusal
            if started:
                self.receiver.lock()
            result = mavlink.MAV_RESULT_ACCEPTED if started else mavlink.MAV_RESULT_DENIED
        else:
            result = mavlink.MAV_RESULT_UNSUPPORTED
        self.link.send(self.link.mav.command_ack_encode(msg.command, result, 0, 0, msg.get_srcSystem(),
                                                        msg.get_srcComponent()))

    # -- outputs --------------------------------------------------------------
    def tick(self, now_s: float) -> None:
        with self.link.datagram():
            self._answer(now_s)

    def _answer(self, now_s: float) -> None:
        """Everything one tick sends, the setpoint last."""
        setpoint = self.mission.tick(now_s)
        for seq in self.mission.reached:
            self.link.send(self.link.mav.mission_item_reached_encode(seq))
            self.link.send(self.link.mav.mission_current_encode(seq))
        self.mission.reached.clear()
        if now_s - self._last_heartbeat_vehicle >= HEARTBEAT_S:
            self._last_heartbeat_vehicle = now_s
            self._heartbeat()
        self._stream_pose(now_s)
        self._send_setpoint(now_s, setpoint)  # last: in lockstep it closes the frame

    def _stream_pose(self, now_s: float) -> None:
        """Our pose for the autopilot (vo): in every tick, and before the mission on the wall clock too, as a VIO
        companion streams it, so that its estimator has converged when we ask it to arm (PX4 refuses before)."""
        odometry = self.localization.odometry(now_s) if self.localization is not None else None
        if odometry is not None:
            self.link.send(odometry)

    def _send_setpoint(self, now_s: float, sp: Setpoint) -> None:
        yaw = frames.psi_to_ned_yaw(sp.psi_rad) if math.isfinite(sp.psi_rad) else math.nan
        if sp.position_rho_m is None and sp.velocity_rho_mps is None:
            pos, vel = np.full(3, math.nan), np.zeros(3)  # NaN: hold this axis where the vehicle is
        else:
            pos = np.zeros(3) if sp.position_rho_m is None else frames.rho_to_ned(sp.position_rho_m)
            vel = np.zeros(3) if sp.velocity_rho_mps is None else frames.rho_to_ned(sp.velocity_rho_mps)
        mask = TYPE_MASK_VELOCITY_YAW if sp.velocity_rho_mps is not None else TYPE_MASK_POSITION_YAW
        self._last_setpoint = _SET_POSITION_TARGET(
            int(round(now_s * 1000)), self.link.target_system, 1, mavlink.MAV_FRAME_LOCAL_NED, mask,
            *map(float, pos), *map(float, vel), 0.0, 0.0, 0.0, yaw, 0.0)
        self.link.send(self._last_setpoint)

    def _heartbeat(self) -> None:
        self.link.send(self.link.mav.heartbeat_encode(mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID,
                                                      0, 0, mavlink.MAV_STATE_ACTIVE))

    # -- loops ----------------------------------------------------------------
    def run(self) -> int:
        next_tick = loop_wall_s = time.monotonic()
        while not self.stop and not (self.args.exit_when_done and self.mission.done):
            ready, _, _ = select.select(self._sockets, [], [], 0.05)
            wall_s = time.monotonic()
            if wall_s - loop_wall_s >= STALL_S:  # this process was stopped: its backlog is the vehicle's past
                self.actions.catching_up = True
            loop_wall_s = wall_s
            messages = self.link.receive() if self.link.fileno() in ready else []
            if self.camera is not None and self.camera.fileno() in ready:
                for msg in self.camera.receive():
                    self.handle(msg)
            if self._link_lost(messages):  # right after draining the socket: a thawed process's backlog counts
                return 3
            for msg in messages:
                was_running = self.mission.running
                frame_s = self.handle(msg)
                if self.args.lockstep and self.mission.running and not was_running and self._answered_ms >= 0:
                    self._frame(self._answered_ms * 1e-3, again=True)  # started: answer the awaited frame now
                if frame_s is not None and self.args.lockstep:
                    self._frame(frame_s)
            self.receiver.poll()
            if not self.mission.running:
                self._idle_heartbeat()  # no frame answered: simulated time stands still
            if not self.args.lockstep and time.monotonic() >= next_tick:
                next_tick += TICK_S
                if self.mission.running:
                    self.tick(self.vehicle.time_s)
                else:
                    self._stream_pose(self.vehicle.time_s)
            self._repeat_status()
            if self.actions.catching_up and (self.link.fileno() not in ready or self.link.drained):
                self.actions.catching_up = False  # the backlog is read: the vehicle's time counts again
        return 0 if self.mission.phase.name == "COMPLETE" or not self.args.exit_when_done else 1

    def _frame(self, frame_s: float, again: bool = False) -> None:
        """Lockstep: answer each frame once, in order; a frame sent again gets the same answer again."""
        frame_ms = int(round(frame_s * 1000))
        if not self.mission.running:
            self._answered_ms = max(self._answered_ms, frame_ms) if again else frame_ms
            return
        if frame_ms > self._answered_ms or again:
            self._answered_ms = frame_ms
            self.tick(frame_s)
        elif self._last_setpoint is not None:
            self.link.send(self._last_setpoint)  # its answer was lost: the same answer, freshly signed

    def _link_lost(self, messages: list) -> bool:
        """The autopilot (the simulator) went silent: say so and stop; the journal keeps the mission.

        Silence is judged on a drained socket: a process frozen between its read and this check (a 3 s
        SIGSTOP in test_faults once landed there, and the thawed mission computer declared a live link lost)
        reads its backlog first, onto ``messages``, in order."""
        if not self._silent():
            return False
        messages.extend(self.link.receive())
        if not self._silent():
            return False
        self.mission.fail(self.vehicle.time_s, f"vehicle link lost: no MAVLink from the autopilot for {LINK_LOST_S:.0f} s")
        print(f"dotpaint mission: error: {self.mission.message}", file=sys.stderr, flush=True)
        return True

    def _silent(self) -> bool:
        heard = self.link.last_heard_s
        return heard >= 0 and time.monotonic() - heard >= LINK_LOST_S

    def _repeat_status(self) -> None:
        now = time.monotonic()
        if now - self._last_status_wall >= STATUS_REPEAT_S:
            self._last_status_wall = now
            self.mission.publish_status(self.vehicle.time_s)

    def _idle_heartbeat(self) -> None:
        """Every second, and at once for an autopilot just heard (a lockstep simulator starts its
        clock when it hears us)."""
        now = time.monotonic()
        if now - self._last_heartbeat_wall >= HEARTBEAT_S or self.link.peer != self._heartbeat_peer:
            self._last_heartbeat_wall = now
            self._heartbeat_peer = self.link.peer
            self._heartbeat()


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        check_free([*([] if args.serial else [Port("udp", args.port, "mission computer MAVLink")]),
                    Port("tcp", args.zenoh_port, "mission computer zenoh"),
                    *([Port("udp", args.camera[1], "mission computer camera input")] if args.camera else [])],
                   args.instance)
    except PortInUse as exc:
        print(f"dotpaint mission: error: {exc}", file=sys.stderr)
        return 2
    with zenoh.open(bus.loopback_config(listen_port=args.zenoh_port)) as session:
        try:
            computer = MissionComputer(args, session)
        except (ValueError, OSError) as exc:  # a corrupt journal, an unreadable key: refuse to guess
            print(f"dotpaint mission: error: {exc}", file=sys.stderr)
            return 2
        stop_on_signals(computer)
        freeze_startup_heap()
        if args.wait_listener > 0:
            computer.publisher.wait_for_listener(args.wait_listener)
        try:
            return computer.run()
        finally:
            computer.link.close()
            if computer.camera is not None:
                computer.camera.close()
            if computer.journal is not None:
                computer.journal.close()


if __name__ == "__main__":
    sys.exit(main())
