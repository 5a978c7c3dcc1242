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
import threading
import time

import zenoh

from autopilot import telemetry
from autopilot.link import TlogWriter
from autopilot.node import AutopilotNode
from autopilot.params import ParamStore
from autopilot.streams import LinkState
from autopilot.vision_source import VisionPositionSource
from dotpaint import bus
from dotpaint.choices import Autopilot, Localization
from dotpaint.lifecycle import freeze_startup_heap
from dotpaint.mavlink_udp import PortInUse
from dotpaint.ports import Port, check_free
from dotpaint.px4 import MISSION_COMPUTER_COMPID
from dotpaint.records import RecordFile
from sim_bridge.cli import parse_args
from sim_bridge.vehicle import CONTROL_DT_S
from sim_bridge.world_host import WorldHost

FRAME_TICKS = 5  # 20 ms lockstep frame
IDLE_RESEND_S = 0.5  # frame mark + heartbeat again while no mission computer answers yet
VIEWER_SYNC_S = 1 / 30  # the viewer is redrawn at most this often (wall clock)
GREETING_S = 0.1  # lockstep, before the first frame: a heartbeat this often until the mission computer is heard
LOCKSTEP_RESEND_S = 0.01  # an overdue answer: the frame (or its answer) was lost, send the frame again


class SimRunner(WorldHost):
    def __init__(self, args: argparse.Namespace, session: zenoh.Session):
        api_config = next(link for link in args.links if link.name == "api")
        vo_mode = args.localization == Localization.VO
        super().__init__(args, session, ground_truth_source=not vo_mode, tracker_signing_key=api_config.signing_key)
        tlog = None
        if args.tlog is not None:
            args.tlog.parent.mkdir(parents=True, exist_ok=True)
            start_us = int(time.time() * 1e6)  # the log's timeline: wall clock at start + simulated time
            tlog = TlogWriter(RecordFile(args.tlog, binary=True), lambda: start_us + self.vehicle.time_us())
        params = ParamStore(args.state_dir / "params.json")
        self.node = AutopilotNode(self.vehicle, args.links, params, tlog,
                                  VisionPositionSource() if vo_mode else None)
        self.api_state = self.node.link_state("api")
        self.gcs_state = self.node.link_state("gcs")
        self.api = self.api_state.link
        self.viewer = None
        self._viewer_threads: list[threading.Thread] = []
        if args.viewer:
            import mujoco.viewer  # only with a display: it loads GLFW
            before = set(threading.enumerate())
            self.viewer = mujoco.viewer.launch_passive(self.vehicle.model, self.vehicle.data)
            self._viewer_threads = [t for t in threading.enumerate() if t not in before]
        self._viewer_synced = 0.0
        self._ack_ms = -1
        self._mission_computer_heard = False
        self._api_queue: collections.deque = collections.deque()
        self.free_running = False  # lockstep suspended: the mission computer stopped answering
        self.node.message_hooks.append(self._on_message)

    def status_text(self, severity: int, text: str) -> None:
        self.node.status_text(severity, text)

    def _on_message(self, link, msg) -> None:
        if link is self.api and msg.get_srcComponent() == MISSION_COMPUTER_COMPID:
            self._mission_computer_heard = True
            if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
                self._ack_ms = max(self._ack_ms, msg.time_boot_ms)

    def frame(self) -> None:
        self.crew.step(self.node.commander.armed)
        if self.args.lockstep:
            self._dispatch_link(self.gcs_state)  # the API link is applied in wait_for_mission
        else:
            self.node.poll()
        for _ in range(FRAME_TICKS):
            if self.tracker is not None:
                for msg in self.tracker.step(self.vehicle, self.node.commander.armed):
                    self.api.queue(msg, self.tracker.mav)
            self.node.tick()
            if not self.args.lockstep:
                self.node.flush()  # interactive clients get telemetry at once
            self.publish_paint(self.vehicle.step(CONTROL_DT_S))
            self.watch_pad_gap()
        self.log_flight(self.node.pose, self.node.commander.armed, self.node.commander.mode.name)

    def _dispatch_link(self, state: LinkState) -> None:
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
        # engaged, the API link gets the frame as it was and nothing else (see _mark_frame); the other links'
        # clients (a ground station) hear the vehicle go on. Idle: every link hears what changes
        heartbeat_links = [s for s in self.node.links if s.link is not self.api] if engaged else None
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
                self._send_heartbeat(heartbeat_links)
                last_send = now
            ready, _, _ = select.select(sockets, [], [], max(0.0, resend_s - (now - last_send)))
            for state in self.node.links:  # only the sockets with something to read: an empty read is a system call
                if state.link.sock in ready:
                    if state is self.api_state:
                        self._api_queue.extend(self.api.receive())
                    else:
                        self._dispatch_link(state)

    def _send_heartbeat(self, links: list[LinkState] | None = None) -> None:
        """A HEARTBEAT of the vehicle's state now, on ``links`` (default: every link)."""
        self.node.send_all(lambda mav: self.node.telemetry.build("HEARTBEAT", mav), links)

    def wait_for_mission_computer(self) -> None:
        """Lockstep: simulated time starts once the mission computer is heard, so that the first
        frame (its HEARTBEAT, BATTERY_STATUS, ...) reaches it.  Started first, the simulator used
        to send frame 0 to a socket not bound yet: the mission computer then learnt the battery
        state a second of simulated time later, and the whole run shifted by 1 s (seen between
        two runs of the same seed on a loaded machine)."""
        sockets = [s.link.sock for s in self.node.links]
        last_greeting = -math.inf
        while not self._mission_computer_heard and not self.stop:
            now = time.monotonic()
            if now - last_greeting >= GREETING_S:
                self._send_heartbeat()
                last_greeting = now
            ready, _, _ = select.select(sockets, [], [], GREETING_S)
            if ready:
                self._dispatch_link(self.gcs_state)
                self._apply_api()

    def _mark_frame(self) -> None:
        """Close the frame: its telemetry and the SYSTEM_TIME mark, in one datagram per link.

        What the mission computer learns comes in frames only: a frame's resends on the API link are that
        datagram again, with no heartbeat beside it.  A heartbeat there, even one of the frame's own state,
        told the mission computer of an arming or a mode up to a second before the frame's 1 Hz HEARTBEAT
        would, at times that depend on the machine's load (seen: two runs of one seed, the take-off 0.5 s
        apart, on a loaded machine).  A restarted mission computer finds its vehicle by the resent frame
        (mission/link.py adopts its autopilot on any of its messages)."""
        self.api.queue(telemetry.system_time(self.vehicle.time_us()))
        self.node.flush()

    def run(self) -> None:
        if self.args.lockstep:
            self.wait_for_mission_computer()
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
            self._sync_viewer()

    def close_viewer(self) -> None:
        """Close the window and join the viewer's thread: GLFW torn down at exit while that thread
        still destroys its window crashes the process (SIGSEGV, seen on Xvfb)."""
        self.viewer.close()
        for thread in self._viewer_threads:  # a daemon thread: exit would not wait for it
            thread.join(timeout=5.0)

    def _sync_viewer(self) -> None:
        """Show the latest state; a closed viewer window is left closed, the simulation goes on."""
        if self.viewer is None:
            return  # the usual case, every frame: nothing more to do
        now = time.monotonic()
        if now - self._viewer_synced < VIEWER_SYNC_S:
            return
        self._viewer_synced = now
        if self.viewer.is_running():
            self.viewer.sync()
        else:
            self.viewer = None

    def _apply_api(self) -> None:
        self._api_queue.extend(self.api.receive())
        while self._api_queue:
            self.node.dispatch(self.api_state, self._api_queue.popleft())

    def _keep_real_time(self, start_wall: float, start_sim: float, speed: float) -> None:
        ahead = (self.vehicle.time_s() - start_sim) / speed - (time.monotonic() - start_wall)
        if ahead > 0:
            time.sleep(ahead)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv, __doc__)
    px4_host = None
    if args.autopilot == Autopilot.PX4:
        from sim_bridge import px4_host  # only here: the own autopilot's runs do not load it
        ports = px4_host.ports_bound(args)
    else:
        ports = [Port("udp", link.local_port, f"vehicle {link.name} link") for link in args.links]
    try:
        check_free(ports + [Port("tcp", args.zenoh_port, "simulator zenoh")], args.instance)
    except PortInUse as exc:
        print(f"dotpaint sim: error: {exc}", file=sys.stderr)
        return 2
    if px4_host is not None:
        return px4_host.main(args)
    with zenoh.open(bus.loopback_config(listen_port=args.zenoh_port)) as session:
        runner = SimRunner(args, session)
        runner.install_signals()
        freeze_startup_heap()
        try:
            runner.run()
        finally:
            runner.node.close()
            runner.close()
            if runner.viewer is not None:
                runner.close_viewer()
    return 0


if __name__ == "__main__":
    sys.exit(main())
