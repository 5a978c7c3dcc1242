"""``dotpaint sim``: the MuJoCo vehicle hosting the virtual autopilot.

Clock: ``--lockstep`` advances simulated time in frames of 20 ms in step
with the mission computer (PX4's lockstep idea, moved to the offboard link).
The end of frame k is marked by SYSTEM_TIME(time_boot_ms); the mission
computer answers with its SET_POSITION_TARGET_LOCAL_NED stamped with the
same time.  The lockstep is pipelined: frame k+1 is simulated while the
mission computer works on frame k, and frame k+2 starts once the answer to
frame k has been applied, so both processes run at once and every
setpoint acts exactly two frames after the telemetry it answers.  API-link
messages are applied in arrival order, cut right after that answer, so a
run does not depend on process timing.  Without ``--lockstep`` the
simulation follows the wall clock times ``--speed``.
"""
from __future__ import annotations

import argparse
import collections
import math
import select
import sys
import time
from pathlib import Path

import numpy as np
import zenoh
from pymavlink.dialects.v20 import common as mavlink

from autopilot.link import LinkConfig, TlogWriter
from autopilot.node import AutopilotNode, default_links
from autopilot.streams import GCS_STREAMS_HZ
from autopilot.params import ParamStore
from autopilot.vision_source import VisionPositionSource
from dotpaint import bus, frames
from dotpaint.lifecycle import stop_on_signals
from dotpaint.mavlink_udp import PortInUse, enable_signing, read_key_file
from dotpaint.ports import Port, check_free
from dotpaint.px4 import AUTOPILOT_SYSID, MISSION_COMPUTER_COMPID, LinkPorts
from sim_bridge import world
from dotpaint.scenario import BUILTIN, ScenarioError, load_scenario
from sim_bridge.battery import BatteryParams
from sim_bridge.sensors import ImuNoise
from sim_bridge.vehicle import SimVehicle
from sim_bridge.vo import VisualOdometry, VoParams

CONTROL_DT_S = 0.004  # 250 Hz control loop and IMU
FRAME_TICKS = 5  # 20 ms lockstep frame
IDLE_RESEND_S = 0.5  # frame mark + heartbeat again while no mission computer answers yet
LOCKSTEP_RESEND_S = 0.01  # an overdue answer: the frame (or its answer) was lost, send the frame again
SWAP_BELOW_FRACTION = 0.9  # the crew only swaps a pack that has been used


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="dotpaint sim", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", default="flat",
                   help=f"one of {', '.join(BUILTIN)} (open: no wall) or a scenario file (TOML, read over flat.toml)")
    p.add_argument("--gamma", type=float, help="placement angle error gamma, degrees (overrides the scenario)")
    p.add_argument("--delta-x", type=float, help="placement offset delta_x in R_w, m (overrides the scenario)")
    p.add_argument("--delta-y", type=float, help="placement offset delta_y in R_w, m (overrides the scenario)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--instance", type=int, default=0, help="PX4 SITL instance: every port + N")
    p.add_argument("--lockstep", action="store_true", help="advance only with the mission computer")
    p.add_argument("--speed", type=float, default=1.0, help="wall-clock speed factor without lockstep")
    p.add_argument("--lockstep-timeout", type=float, metavar="S",
                   help="the world goes on (in real time) when the mission computer has not answered a frame for "
                        "S wall-clock seconds, and back in step when it answers again (default: it always waits)")
    p.add_argument("--zenoh-port", type=int, help="zenoh listen port on 127.0.0.1 (default: 7448 + 10 N)")
    p.add_argument("--vehicle", help="zenoh namespace of this vehicle (default: vN)")
    p.add_argument("--state-dir", type=Path, default=None,
                   help="where parameters and signing timestamps persist (default ~/.local/state/dotpaint/instance-N)")
    p.add_argument("--signing-key", type=Path, help="MAVLink 2 signing key file (32 bytes, 64 hex digits or passphrase)")
    p.add_argument("--signed-links", default="gcs", help="comma-separated links that require signing (gcs, api, extra names)")
    p.add_argument("--link", action="append", default=[], metavar="NAME:LOCAL:REMOTE",
                   help="an extra MAVLink link (GCS stream set), e.g. qgc:18571:14551")
    p.add_argument("--tlog", type=Path, help="MAVLink telemetry log (.tlog) of every link")
    p.add_argument("--battery-capacity", type=float, help="pack capacity, mAh (overrides the scenario)")
    p.add_argument("--battery-start", type=float, default=1.0, help="state of charge at start, 0..1")
    p.add_argument("--localization", default="gt", choices=["gt", "vo"],
                   help="gt: the autopilot's position is ground truth in R_rho (the paper's GT case); vo: the "
                        "tracker model streams ODOMETRY (compid 197) and the autopilot flies on external vision")
    p.add_argument("--placement-scatter", type=float,
                   help="1-sigma error (m; and the same in degrees x 50) with which the crew re-places the drone "
                        "on its pad after a swap (overrides the scenario)")
    p.add_argument("--swap-time", type=float,
                   help="simulated seconds the ground crew needs to swap the battery (and refill paint) once the "
                        "drone is disarmed on the home pad; < 0: never (overrides the scenario)")
    args = p.parse_args(argv)
    try:
        args.world = load_scenario(args.scenario)
    except ScenarioError as exc:
        p.error(str(exc))
    for attr, section, key in (("gamma", "placement", "gamma_deg"), ("delta_x", "placement", "delta_x_m"),
                               ("delta_y", "placement", "delta_y_m"), ("battery_capacity", "battery", "capacity_mah"),
                               ("swap_time", "battery", "swap_time_s"),
                               ("placement_scatter", "battery", "placement_scatter_m")):
        if getattr(args, attr) is None:
            setattr(args, attr, args.world.get(section, key))
    if args.speed <= 0:
        p.error("--speed must be > 0")
    if args.battery_capacity <= 0 or not 0.0 <= args.battery_start <= 1.0:
        p.error("--battery-capacity must be > 0 and --battery-start within 0..1")
    if args.zenoh_port is None:
        args.zenoh_port = bus.zenoh_ports(args.instance)[1]
    if args.vehicle is None:
        args.vehicle = f"v{args.instance}"
    if args.lockstep_timeout is not None and args.lockstep_timeout <= 0:
        p.error("--lockstep-timeout must be > 0")
    if args.state_dir is None:
        args.state_dir = Path.home() / ".local" / "state" / "dotpaint" / f"instance-{args.instance}"
    try:
        args.links = build_links(args)
    except ValueError as exc:
        p.error(str(exc))
    return args


def build_links(args: argparse.Namespace) -> list[LinkConfig]:
    links = default_links(LinkPorts.for_instance(args.instance))
    for spec in args.link:
        try:
            name, local, remote = spec.split(":")
            links.append(LinkConfig(name, int(local), int(remote), streams_hz=dict(GCS_STREAMS_HZ)))
        except ValueError:
            raise ValueError(f"--link {spec!r}: expected NAME:LOCAL_PORT:REMOTE_PORT") from None
    signed = {n.strip() for n in args.signed_links.split(",") if n.strip()}
    unknown = signed - {l.name for l in links}
    if args.signing_key is not None:
        if unknown:
            raise ValueError(f"--signed-links: no link named {', '.join(sorted(unknown))}")
        key = read_key_file(args.signing_key)
        for link in links:
            if link.name in signed:
                link.signing_key = key
                link.signing_state = args.state_dir / f"signing-{link.name}.timestamp"
    return links


class SimRunner:
    def __init__(self, args: argparse.Namespace, session: zenoh.Session):
        placement = world.Placement(args.delta_x, args.delta_y, math.radians(args.gamma))
        self.args = args
        battery = BatteryParams(capacity_mah=args.battery_capacity)
        vo_mode = args.localization == "vo"
        wall = args.world.wall() if args.world.get("world", "walls") else None
        self.vehicle = SimVehicle(placement, seed=args.seed, battery=battery, wall=wall, ground_truth_source=not vo_mode,
                                  imu_noise=ImuNoise.from_section(args.world.section("imu")))
        self.crew_rng = np.random.default_rng([args.seed, 2])
        vo_params = VoParams.from_section(args.world.section("vo"))
        self.vo = VisualOdometry(vo_params, np.random.default_rng([args.seed, 1])) if vo_mode else None
        self._vo_mav = mavlink.MAVLink(None, srcSystem=AUTOPILOT_SYSID, srcComponent=mavlink.MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY)
        api_config = next(link for link in args.links if link.name == "api")
        if api_config.signing_key is not None:  # the tracker shares the API link: it signs as the link does
            enable_signing(self._vo_mav, api_config.signing_key)
        self._was_armed = False
        self.vehicle.battery.consumed_mah = (1.0 - args.battery_start) * args.battery_capacity
        tlog = None
        if args.tlog is not None:
            args.tlog.parent.mkdir(parents=True, exist_ok=True)
            start_us = int(time.time() * 1e6)  # the log's timeline: wall clock at start + simulated time
            tlog = TlogWriter(open(args.tlog, "wb"), lambda: start_us + self.vehicle.time_us())
        params = ParamStore(args.state_dir / "params.json")
        self.node = AutopilotNode(self.vehicle, world.AIRFRAME, args.links, params, tlog,
                                  VisionPositionSource() if vo_mode else None)
        self.api_state = self.node.link_state("api")
        self.api = self.api_state.link
        self.session = session
        self.stop = False
        self._ack_ms = -1
        self._api_queue: collections.deque = collections.deque()
        self._idle_since_s: float | None = None
        self.free_running = False  # lockstep suspended: the mission computer stopped answering
        self.node.message_hooks.append(self._on_message)
        session.declare_queryable(bus.paint_all_key(args.vehicle), self._on_paint_query)

    def _on_message(self, link, msg) -> None:
        if (link is self.api and msg.get_srcComponent() == MISSION_COMPUTER_COMPID
                and msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED"):
            self._ack_ms = max(self._ack_ms, msg.time_boot_ms)

    def _on_paint_query(self, query: zenoh.Query) -> None:
        marks = [self._mark_payload(m) for m in list(self.vehicle.paint.marks)]
        query.reply(bus.paint_all_key(self.args.vehicle), "[" + ",".join(bus.encode(m) for m in marks) + "]")

    @staticmethod
    def _mark_payload(mark) -> bus.PaintMark:
        drone = None if mark.drone_rho is None else [float(v) for v in mark.drone_rho]
        return bus.PaintMark(mark.mark, [float(v) for v in mark.pos_w], float(mark.time_s), mark.surface, drone)

    def _ground_crew(self) -> None:
        """Swap the battery when the drone has sat disarmed on its pad for --swap-time."""
        v, c = self.vehicle, self.node.commander
        waiting = (not c.armed and v.battery.remaining_fraction() < SWAP_BELOW_FRACTION and v.on_home_pad()
                   and self.args.swap_time >= 0)
        if not waiting:
            self._idle_since_s = None
        elif self._idle_since_s is None:
            self._idle_since_s = v.time_s()
        elif v.time_s() - self._idle_since_s >= self.args.swap_time:
            v.battery.swap()
            sigma = self.args.placement_scatter
            dx, dy = self.crew_rng.normal(0.0, sigma, 2)
            v.place_on_pad(dx, dy, math.radians(self.crew_rng.normal(0.0, sigma * 50.0)))
            self._idle_since_s = None
            self.node.status_text(6, "Battery swapped, paint refilled")

    def _tracker(self) -> None:
        """The VO model: re-initialised at each arming on the pad, samples out on the API link."""
        armed = self.node.commander.armed
        position, r_w_flu = self.vehicle.true_pose_w()
        if armed and not self._was_armed:
            self.vo.reset(self.vehicle.time_s(), position, r_w_flu)
        self._was_armed = armed
        for sample in self.vo.step(self.vehicle.time_s(), position, r_w_flu):
            q = frames.rotmat_to_quat_wxyz(sample.r_frd_from_body_frd)
            cov = [self.vo.params.noise_m ** 2] + [0.0] * 20
            msg = self._vo_mav.odometry_encode(sample.time_us, mavlink.MAV_FRAME_LOCAL_FRD, mavlink.MAV_FRAME_BODY_FRD,
                                               *map(float, sample.position_frd_m), list(map(float, q)),
                                               math.nan, math.nan, math.nan, math.nan, math.nan, math.nan, cov,
                                               [math.nan] + [0.0] * 20, sample.reset_counter,
                                               mavlink.MAV_ESTIMATOR_TYPE_VISION, 100)
            self.api.queue(msg, self._vo_mav)

    def frame(self) -> None:
        self._ground_crew()
        if self.args.lockstep:
            self._dispatch_link("gcs")  # the API link is applied in wait_for_mission
        else:
            self.node.poll()
        for _ in range(FRAME_TICKS):
            if self.vo is not None:
                self._tracker()
            self.node.tick()
            if not self.args.lockstep:
                self.node.flush()  # interactive clients get telemetry at once
            mark = self.vehicle.step(CONTROL_DT_S)
            if mark is not None:
                position, _ = self.vehicle.true_pose_w()
                mark.drone_rho = (self.vo.true_in_frame(position) if self.vo is not None
                                  else frames.wall_to_rho(position, self.vehicle.origin_w, self.vehicle.gamma_rad))
                self.session.put(bus.paint_mark_key(self.args.vehicle, mark.mark), bus.encode(self._mark_payload(mark)))

    def _dispatch_link(self, name: str) -> None:
        state = self.node.link_state(name)
        for msg in state.link.receive():
            self.node.dispatch(state, msg)

    def wait_for_mission(self, answer_ms: int) -> None:
        """Lockstep: apply API messages in order until the answer to ``answer_ms``.

        An overdue answer means a lost frame or a lost answer: the frame is sent
        again (freshly packed), every LOCKSTEP_RESEND_S.  With
        ``--lockstep-timeout`` a mission computer silent for that long is left
        behind: the world goes on in real time (:attr:`free_running`).
        """
        sockets = [s.link.sock for s in self.node.links]
        engaged = self._ack_ms >= 0  # the mission computer has answered before
        resend_s = LOCKSTEP_RESEND_S if engaged else IDLE_RESEND_S
        timeout_s = self.args.lockstep_timeout if engaged else None
        waiting_since = last_send = time.monotonic()
        while self._ack_ms < answer_ms and not self.stop:
            if self._api_queue:
                self.node.dispatch(self.api_state, self._api_queue.popleft())
                continue
            now = time.monotonic()  # on the clock, not on silence: a flood of strangers must not starve it
            if timeout_s is not None and now - waiting_since > timeout_s:
                self.free_running = True
                self.node.status_text(4, "Lockstep: mission computer silent, the world goes on")
                return
            if now - last_send >= resend_s:
                self.api.resend_last()
                self.node.send_all(lambda mav: self.node.telemetry.build("HEARTBEAT", mav))
                last_send = now
            ready, _, _ = select.select(sockets, [], [], max(0.0, resend_s - (now - last_send)))
            if ready:
                self._dispatch_link("gcs")
                self._api_queue.extend(self.api.receive())

    def _mark_frame(self) -> None:
        """Close the frame: its telemetry and the SYSTEM_TIME mark, in one datagram per link."""
        self.api.queue(self.api.mav.system_time_encode(0, self.vehicle.time_us() // 1000))
        self.node.flush()

    def run(self) -> None:
        start_wall, start_sim = time.monotonic(), self.vehicle.time_s()
        previous_frame_ms = -1
        while not self.stop:
            self.frame()
            if self.args.lockstep and not self.free_running:
                self._mark_frame()
                self.wait_for_mission(previous_frame_ms)
                start_wall, start_sim = time.monotonic(), self.vehicle.time_s()
            elif self.args.lockstep:
                self._mark_frame()
                self._apply_api()
                self.free_running = self._ack_ms < previous_frame_ms
                self._keep_real_time(start_wall, start_sim, 1.0)
            else:
                self._keep_real_time(start_wall, start_sim, self.args.speed)
            previous_frame_ms = self.vehicle.time_us() // 1000

    def _apply_api(self) -> None:
        self._api_queue.extend(self.api.receive())
        while self._api_queue:
            self.node.dispatch(self.api_state, self._api_queue.popleft())

    def _keep_real_time(self, start_wall: float, start_sim: float, speed: float) -> None:
        ahead = (self.vehicle.time_s() - start_sim) / speed - (time.monotonic() - start_wall)
        if ahead > 0:
            time.sleep(ahead)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        check_free([Port("udp", link.local_port, f"vehicle {link.name} link") for link in args.links]
                   + [Port("tcp", args.zenoh_port, "simulator zenoh")], args.instance)
    except PortInUse as exc:
        print(f"dotpaint sim: error: {exc}", file=sys.stderr)
        return 2
    with zenoh.open(bus.loopback_config(listen_port=args.zenoh_port)) as session:
        runner = SimRunner(args, session)
        stop_on_signals(runner)
        try:
            runner.run()
        finally:
            runner.node.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
