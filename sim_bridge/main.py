"""``dotpaint sim``: the MuJoCo vehicle hosting the virtual autopilot.

Clock: ``--lockstep`` advances simulated time one frame (20 ms) at a time
and, after each frame, waits for the mission computer's setpoint stamped
with that frame's time (PX4's lockstep idea, moved to the offboard link:
the frame's end is marked by SYSTEM_TIME, the answer is the
SET_POSITION_TARGET_LOCAL_NED carrying ``time_boot_ms``).  Without it the
simulation runs on the wall clock times ``--speed``.
"""
from __future__ import annotations

import argparse
import math
import select
import signal
import sys
import time

import zenoh

from autopilot.node import AutopilotNode, default_links
from dotpaint import bus
from dotpaint.px4 import MISSION_COMPUTER_COMPID, LinkPorts
from sim_bridge import world
from sim_bridge.vehicle import SimVehicle

CONTROL_DT_S = 0.004  # 250 Hz control loop and IMU
FRAME_TICKS = 5  # 20 ms lockstep frame
LOCKSTEP_RESEND_S = 0.5


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="dotpaint sim", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", default="flat", choices=["flat"], help="world to build")
    p.add_argument("--gamma", type=float, default=0.0, help="placement angle error gamma, degrees")
    p.add_argument("--delta-x", type=float, default=0.0, help="placement offset delta_x in R_w, m")
    p.add_argument("--delta-y", type=float, default=-1.1, help="placement offset delta_y in R_w, m")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--instance", type=int, default=0, help="PX4 SITL instance: every port + N")
    p.add_argument("--lockstep", action="store_true", help="advance only with the mission computer")
    p.add_argument("--speed", type=float, default=1.0, help="wall-clock speed factor without lockstep")
    p.add_argument("--zenoh-port", type=int, default=7448, help="zenoh listen port on 127.0.0.1")
    p.add_argument("--vehicle", default="v0", help="zenoh namespace of this vehicle")
    args = p.parse_args(argv)
    if args.speed <= 0:
        p.error("--speed must be > 0")
    return args


class SimRunner:
    def __init__(self, args: argparse.Namespace, session: zenoh.Session):
        placement = world.Placement(args.delta_x, args.delta_y, math.radians(args.gamma))
        self.args = args
        self.vehicle = SimVehicle(placement, seed=args.seed)
        self.node = AutopilotNode(self.vehicle, world.AIRFRAME, default_links(LinkPorts.for_instance(args.instance)))
        self.api = next(s.link for s in self.node.links if s.link.name == "api")
        self.session = session
        self.stop = False
        self._ack_ms = -1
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
        return bus.PaintMark(mark.mark, [float(v) for v in mark.pos_w], float(mark.time_s), mark.surface)

    def frame(self) -> None:
        self.node.poll()
        for _ in range(FRAME_TICKS):
            self.node.tick()
            mark = self.vehicle.step(CONTROL_DT_S)
            if mark is not None:
                self.session.put(bus.paint_mark_key(self.args.vehicle, mark.mark), bus.encode(self._mark_payload(mark)))

    def wait_for_mission(self) -> None:
        """Lockstep: block until the mission computer answered this frame."""
        frame_ms = self.vehicle.time_us() // 1000
        sockets = [s.link.sock for s in self.node.links]
        self.api.send(self.api.mav.system_time_encode(0, frame_ms))
        last_send = time.monotonic()
        while self._ack_ms < frame_ms and not self.stop:
            ready, _, _ = select.select(sockets, [], [], LOCKSTEP_RESEND_S)
            if ready:
                self.node.poll()
            if time.monotonic() - last_send > LOCKSTEP_RESEND_S:
                self.api.send(self.api.mav.system_time_encode(0, frame_ms))
                self.node.send_all(lambda mav: self.node.build_message("HEARTBEAT", mav))
                last_send = time.monotonic()

    def run(self) -> None:
        start_wall, start_sim = time.monotonic(), self.vehicle.time_s()
        while not self.stop:
            self.frame()
            if self.args.lockstep:
                self.wait_for_mission()
            else:
                ahead = (self.vehicle.time_s() - start_sim) / self.args.speed - (time.monotonic() - start_wall)
                if ahead > 0:
                    time.sleep(ahead)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    with zenoh.open(bus.loopback_config(listen_port=args.zenoh_port)) as session:
        runner = SimRunner(args, session)

        def stop(_signum, _frame):
            runner.stop = True
        signal.signal(signal.SIGTERM, stop)
        signal.signal(signal.SIGINT, stop)
        try:
            runner.run()
        finally:
            runner.node.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
