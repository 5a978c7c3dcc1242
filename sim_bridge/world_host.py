"""The world whatever flies it: the vehicle, the tracker, the crew, the paint on zenoh and the flight log.

:class:`sim_bridge.main.SimRunner` (the own autopilot) and :class:`sim_bridge.px4_host.Px4Host` (real PX4)
are this world with a flight controller attached; the seeded draws are made in one order for both.
"""
from __future__ import annotations

import argparse

import numpy as np
import zenoh

from autopilot.hal import PoseSample
from dotpaint import bus, frames
from dotpaint.choices import Localization
from dotpaint.lifecycle import stop_on_signals
from sim_bridge import world
from sim_bridge.battery import BatteryParams
from sim_bridge.crew import GroundCrew
from sim_bridge.flight_log import FlightLog
from sim_bridge.paint import PaintEvents
from sim_bridge.sensors import ImuNoise
from sim_bridge.tracker_link import TrackerLink
from sim_bridge.vehicle import SimVehicle
from sim_bridge.vo import VoParams

PAD_GAP_ANSWER_S = 5.0  # how long the world waits for whoever asked for a pad-gap alarm
PAD_GAP_REARM_M = 0.15  # after an alarm the next one waits for the pad to be this far from the wall again

class WorldHost:
    def __init__(self, args: argparse.Namespace, session: zenoh.Session, ground_truth_source: bool,
                 tracker_signing_key: bytes | None = None):
        """``ground_truth_source``: whether the vehicle's HAL offers the true pose (the own autopilot in vo
        must not see it; real PX4 gets it only as the gt run's external vision)."""
        scenario = args.world
        self.args = args
        self.stop = False
        vo_mode = args.localization == Localization.VO
        wall = scenario.wall_geometry() if scenario.world.walls else None
        self.vehicle = SimVehicle(world.Placement.from_section(scenario.placement), seed=args.seed,
                                  battery=BatteryParams(capacity_mah=scenario.battery.capacity_mah), wall=wall,
                                  ground_truth_source=ground_truth_source,
                                  imu_noise=ImuNoise.from_section(scenario.imu), disturbances=scenario.disturbances)
        self.tracker = (TrackerLink(VoParams.from_section(scenario.vo), np.random.default_rng([args.seed, 1]),
                                    tracker_signing_key) if vo_mode else None)
        self.vehicle.battery.set_remaining(args.battery_start)
        self.crew = GroundCrew(self.vehicle, scenario.battery.swap_time_s, scenario.battery.placement_scatter_m,
                               np.random.default_rng([args.seed, 2]), self.status_text)
        self.flight_log = FlightLog(args.flight_log) if args.flight_log is not None else None
        self.session = session
        session.declare_queryable(bus.paint_all_key(args.vehicle), self._on_paint_query)
        self._gap_alarms_m = sorted(args.pad_gap_alarm, reverse=True)  # still to ring, the widest first
        self._gap_armed = True  # False from an alarm until the pad has backed off: one alarm an approach

    def status_text(self, severity: int, text: str) -> None:
        """What the world tells the operator (the crew's swap): a flight controller's STATUSTEXT where it has one."""
        raise NotImplementedError

    def install_signals(self) -> None:
        stop_on_signals(self)

    def _on_paint_query(self, query: zenoh.Query) -> None:
        marks = [self._mark_payload(m) for m in list(self.vehicle.paint.marks)]
        query.reply(bus.paint_all_key(self.args.vehicle), "[" + ",".join(bus.encode(m) for m in marks) + "]")

    @staticmethod
    def _mark_payload(mark) -> bus.PaintMark:
        drone = None if mark.drone_rho is None else [float(v) for v in mark.drone_rho]
        return bus.PaintMark(mark.mark, [float(v) for v in mark.pos_w], float(mark.time_s), mark.surface, drone)

    def publish_paint(self, paint: PaintEvents) -> None:
        """The truth at each mark's first touch (for scoring), and every finished mark on zenoh."""
        for mark in paint.opened:
            mark.drone_rho = self._truth_rho(self.vehicle.true_pose_w()[0])
        for mark in paint.final:
            self.session.put(bus.paint_mark_key(self.args.vehicle, mark.mark), bus.encode(self._mark_payload(mark)))

    def watch_pad_gap(self) -> None:
        """``--pad-gap-alarm``: as the pad comes within the widest gap still to ring, ask on :func:`bus.pad_gap_key`
        and wait for the answer (at most ``PAD_GAP_ANSWER_S``), simulated time standing still meanwhile; one gap
        an approach (the next rings once the pad was ``PAD_GAP_REARM_M`` away again)."""
        if not self._gap_alarms_m:
            return
        gap_m = self.vehicle.pad_gap_m()
        if not self._gap_armed:
            self._gap_armed = gap_m > PAD_GAP_REARM_M
            return
        if gap_m > self._gap_alarms_m[0]:
            return
        gap_m, self._gap_armed = self._gap_alarms_m.pop(0), False
        for _reply in self.session.get(bus.pad_gap_key(self.args.vehicle), payload=f"{gap_m}",
                                       timeout=PAD_GAP_ANSWER_S):
            pass

    def log_flight(self, autopilot_pose: PoseSample, armed: bool, mode: str) -> None:
        if self.flight_log is None or not self.flight_log.due(self.vehicle.time_s()):
            return
        position, r_w_flu = self.vehicle.true_pose_w()
        self.flight_log.write(self.vehicle.time_s(), position, r_w_flu, self._truth_rho(position), autopilot_pose,
                              self.vehicle.battery.remaining_fraction(), armed, mode)

    def _truth_rho(self, position_w: np.ndarray) -> np.ndarray:
        """Ground truth in the frame the mission computer works in (the tracker's, in vo)."""
        return (self.tracker.vo.true_in_frame(position_w) if self.tracker is not None
                else frames.wall_to_rho(position_w, self.vehicle.origin_w, self.vehicle.gamma_rad))

    def close(self) -> None:
        if self.flight_log is not None:
            self.flight_log.close()
