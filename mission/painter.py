"""The dot-painting mission as a state machine ticked in vehicle time.

For each planned dot i (paper section 3.2): hold the waiting point
Q_i = P_i* - Delta d_i (R_rho; d_i the estimator's approach direction, +y_rho
in the paper) with the yaw reference, approach along d_i under velocity
control until the IMU contact detector fires, record
the contact point (the localisation's position of the drone then), update
the wall estimate, go back to Q_i, continue.  Everything reaches the vehicle
as standard MAVLink (arm, NAV_TAKEOFF, DO_SET_MODE offboard, setpoints, RTL).
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from dotpaint import bus
from dotpaint.px4 import Px4Mode
from mission.commands import CommandSender
from mission.contact import ContactDetector
from mission.estimators import RigidEstimate, WallEstimator
from mission.journal import Journal, JournalState
from mission.plan import PlannedDot
from mission.vehicle_state import LANDED_IN_AIR, LANDED_ON_GROUND, VehicleState, yaw_error_rad


@dataclass(frozen=True)
class PainterConfig:
    standoff_m: float = 1.0  # Delta: waiting point distance before the target
    approach_speed_mps: float = 0.3
    hold_gain_per_s: float = 1.5  # x/z correction while approaching
    arrive_tolerance_m: float = 0.05
    arrive_speed_mps: float = 0.08
    arrive_yaw_tolerance_rad: float = math.radians(2.0)
    settle_time_s: float = 0.6
    retreat_distance_m: float = 0.3  # back-off before heading for the next dot
    approach_overshoot_m: float = 0.8  # give up if this far past the expected contact
    imu_interval_us: int = 4000  # HIGHRES_IMU requested at 250 Hz
    position_interval_us: int = 20000
    return_battery_fraction: float = 0.25  # go home for a fresh pack below this, between dots
    full_battery_fraction: float = 0.95  # a swapped pack
    swap_timeout_s: float = 900.0  # give up waiting for the crew


class Phase(enum.Enum):
    WAIT_DRAWING = "waiting_drawing"
    READY = "ready"
    CONFIGURE = "configure"
    ARM = "arming"
    TAKEOFF = "takeoff"
    OFFBOARD = "offboard"
    GOTO = "painting"
    APPROACH = "approach"
    RETREAT = "retreat"
    SORTIE_END = "battery_return"  # going home for a fresh pack
    SWAP = "battery_swap"  # on the pad, waiting for the crew
    RETURN = "returning"
    COMPLETE = "complete"
    FAILED = "failed"


@dataclass
class Setpoint:
    """Offboard setpoint in R_rho: position or velocity, with yaw psi."""

    psi_rad: float
    position_rho_m: np.ndarray | None = None
    velocity_rho_mps: np.ndarray | None = None


class PaintMission:
    def __init__(self, config: PainterConfig, estimator: WallEstimator, commands: CommandSender,
                 publisher, vehicle: VehicleState, journal: Journal | None = None, odometry_resets: bool = False):
        self.config = config
        self.journal = journal
        self.odometry_resets = odometry_resets  # on-board odometry: R_rho restarts at every take-off
        self.sortie = 0
        self.estimator = estimator
        self.commands = commands
        self.publisher = publisher
        self.vehicle = vehicle
        self.detector = ContactDetector()
        self.phase = Phase.WAIT_DRAWING
        self.plan: list[PlannedDot] = []
        self.states: list[bus.DotState] = []
        self.current = 0
        self.message = ""
        self._since_s = 0.0
        self._settled_since: float | None = None
        self._hold = np.zeros(3)
        self._retreat_psi_rad = 0.0
        self._config_step = 0
        self.reached: list[int] = []  # item seqs painted since the last tick (MISSION_ITEM_REACHED)

    # -- inputs --------------------------------------------------------------
    def load(self, plan: list[PlannedDot]) -> None:
        self.plan = plan
        self.states = [bus.DotState(d.index, d.kind, d.ref_w.tolist(), self.estimator.target_rho(d.ref_w).tolist())
                       for d in plan]
        for s in self.states:
            self.publisher.dot(s)
        self._publish_estimate(self.estimator.estimate(), 0.0)
        self._enter(Phase.READY, 0.0)

    def resume(self, saved: JournalState, now_s: float) -> None:
        """Continue a journaled mission: estimator re-fed in painting order, first unpainted dot next."""
        self.plan = [PlannedDot(d.index, d.kind, np.array(d.ref_w), seq) for d, seq in zip(saved.dots, saved.item_seqs)]
        self.states = saved.dots
        sortie = None
        for index in saved.painted_order:
            if self.odometry_resets and sortie is not None and self.states[index].sortie != sortie:
                self.estimator.new_frame()
            sortie = self.states[index].sortie
            state = self.states[index]
            self.estimator.add_contact(self.plan[index].ref_w, np.array(state.contact_rho), state.contact_psi_rad or 0.0)
        if self.odometry_resets and sortie is not None and sortie != saved.sortie:
            self.estimator.new_frame()
        self.sortie = saved.sortie
        self._refresh_targets(0)
        for s in self.states:
            self.publisher.dot(s)
        self._publish_estimate(self.estimator.estimate(), now_s)
        self._publish_wall_model(now_s)
        self.current = next((s.index for s in self.states if not s.painted), len(self.states))
        if self.current >= len(self.states):
            self.message = "resumed from journal: every dot already painted"
            self._enter(Phase.COMPLETE, now_s)
            return
        self.message = f"resumed from journal at dot {self.current}"
        self._enter(Phase.CONFIGURE, now_s)

    def start(self, now_s: float) -> bool:
        if self.phase != Phase.READY:
            return False
        if self.journal is not None:
            self.journal.write_plan(self.states, [d.item_seq for d in self.plan])
        self._enter(Phase.CONFIGURE, now_s)
        return True

    def imu(self, time_s: float, accel_y_frd_mps2: float) -> None:
        event = self.detector.feed(time_s, accel_y_frd_mps2)
        if event is not None and self.phase == Phase.APPROACH:
            self._on_contact(event.time_s)

    @property
    def running(self) -> bool:
        return self.phase not in (Phase.WAIT_DRAWING, Phase.READY)

    @property
    def done(self) -> bool:
        return self.phase in (Phase.COMPLETE, Phase.FAILED)

    # -- tick ----------------------------------------------------------------
    def tick(self, now_s: float) -> Setpoint:
        self.commands.poll(now_s)
        handler = getattr(self, f"_tick_{self.phase.name.lower()}", None)
        if handler is not None:
            handler(now_s)
        return self._setpoint(now_s)

    def _tick_configure(self, now_s: float) -> None:
        """Ask for the telemetry rates contact detection needs (refusal is tolerated)."""
        cmd = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
        pending = self.commands.pending
        if pending is not None and pending.command == cmd and pending.result is None:
            return
        if not self.vehicle.heartbeat_seen or self.vehicle.landed_state == 0:
            return  # armed? flying? not known yet (a resumed mission decides on it)
        requests = [(mavlink.MAVLINK_MSG_ID_HIGHRES_IMU, self.config.imu_interval_us),
                    (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, self.config.position_interval_us)]
        if self._config_step < len(requests):
            self.commands.send(now_s, cmd, *requests[self._config_step])
            self._config_step += 1
        elif self.vehicle.armed and self.vehicle.landed_state == LANDED_IN_AIR:
            self._hold = self.vehicle.position_rho_m.copy()  # resumed in flight: take over where it hovers
            self._enter(Phase.OFFBOARD, now_s)
        else:
            self._arm(now_s)

    def _arm(self, now_s: float) -> None:
        self._enter(Phase.ARM, now_s)
        self.commands.send(now_s, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)

    def _tick_arm(self, now_s: float) -> None:
        cmd = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
        if self.commands.failed(cmd):
            self._fail(now_s, "arming refused")
        elif self.commands.accepted(cmd) and self.vehicle.armed:
            self.sortie += 1
            if self.journal is not None:
                self.journal.write_sortie(self.sortie)
            self._enter(Phase.TAKEOFF, now_s)
            self.commands.send(now_s, mavlink.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7))

    def _tick_takeoff(self, now_s: float) -> None:
        cmd = mavlink.MAV_CMD_NAV_TAKEOFF
        if self.commands.failed(cmd):
            self._fail(now_s, "takeoff refused")
        elif self.commands.accepted(cmd) and self.vehicle.landed_state == LANDED_IN_AIR \
                and self.vehicle.mode == Px4Mode.LOITER:
            self._hold = self.vehicle.position_rho_m.copy()
            self._enter(Phase.OFFBOARD, now_s)

    def _tick_offboard(self, now_s: float) -> None:
        cmd = mavlink.MAV_CMD_DO_SET_MODE
        if self.commands.pending is None or self.commands.pending.command != cmd:
            if now_s - self._since_s > 0.3:  # setpoints must stream before the switch
                main, sub = Px4Mode.OFFBOARD.value
                self.commands.send(now_s, cmd, 1 | 128, main, sub)
        elif self.commands.failed(cmd):
            self._fail(now_s, "offboard refused")
        elif self.commands.accepted(cmd) and self.vehicle.mode == Px4Mode.OFFBOARD:
            self._next_dot(now_s, first=True)

    def _tick_goto(self, now_s: float) -> None:
        if self._interrupted(now_s):
            return
        if self._arrived(now_s, self._waiting_point()):
            self.detector.arm()
            self._enter(Phase.APPROACH, now_s)

    def _tick_approach(self, now_s: float) -> None:
        if self._interrupted(now_s):
            return
        direction = self.estimator.approach_direction_rho(self._ref())
        travelled = (self.vehicle.position_rho_m - self._waiting_point()) @ direction
        if travelled > self.config.standoff_m + self.config.approach_overshoot_m:
            self.detector.disarm()
            self._fail(now_s, f"no contact for dot {self.current}")

    def _tick_retreat(self, now_s: float) -> None:
        if self._interrupted(now_s):
            return
        if np.linalg.norm(self.vehicle.position_rho_m - self._hold) < 0.1:
            self._next_dot(now_s)

    def _tick_sortie_end(self, now_s: float) -> None:
        if not self.vehicle.armed and self.vehicle.landed_state == LANDED_ON_GROUND and now_s - self._since_s > 1.0:
            self._enter(Phase.SWAP, now_s)

    def _tick_swap(self, now_s: float) -> None:
        if now_s - self._since_s > self.config.swap_timeout_s:
            self._fail(now_s, f"no fresh battery after {self.config.swap_timeout_s:.0f} s on the ground")
        elif self.vehicle.battery_fraction >= self.config.full_battery_fraction:
            if self.odometry_resets:
                self.estimator.new_frame()  # the tracker re-initialises at take-off
            self._arm(now_s)

    def _interrupted(self, now_s: float) -> bool:
        """The autopilot left OFFBOARD by itself (battery failsafe, setpoint loss): follow it."""
        mode = self.vehicle.mode
        if mode == Px4Mode.OFFBOARD or now_s - self._since_s < 1.0:
            return False
        self.detector.disarm()
        if mode in (Px4Mode.RTL, Px4Mode.LAND):
            self.message = f"autopilot {mode.name} during dot {self.current}: resuming after a battery swap"
            self._enter(Phase.SORTIE_END, now_s)
        else:
            self._hold = self.vehicle.position_rho_m.copy()
            self._enter(Phase.OFFBOARD, now_s)
        return True

    def _tick_return(self, now_s: float) -> None:
        cmd = mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
        if self.commands.failed(cmd):
            self._fail(now_s, "RTL refused")
        elif self.commands.accepted(cmd) and not self.vehicle.armed and self.vehicle.landed_state == LANDED_ON_GROUND:
            self._enter(Phase.COMPLETE, now_s)

    # -- helpers -------------------------------------------------------------
    def _ref(self) -> np.ndarray:
        return self.plan[min(self.current, len(self.plan) - 1)].ref_w

    def _target(self) -> np.ndarray:
        return self.estimator.target_rho(self._ref())

    def _waiting_point(self) -> np.ndarray:
        return self._target() - self.config.standoff_m * self.estimator.approach_direction_rho(self._ref())

    def _arrived(self, now_s: float, point: np.ndarray) -> bool:
        v, c = self.vehicle, self.config
        close = (np.linalg.norm(v.position_rho_m - point) < c.arrive_tolerance_m and v.speed_mps() < c.arrive_speed_mps
                 and yaw_error_rad(v.psi_rad, self.estimator.yaw_reference_rad(self._ref())) < c.arrive_yaw_tolerance_rad)
        if not close:
            self._settled_since = None
            return False
        if self._settled_since is None:
            self._settled_since = now_s
        return now_s - self._settled_since >= c.settle_time_s

    def _next_dot(self, now_s: float, first: bool = False) -> None:
        if not first:
            self.current += 1
        if self.current >= len(self.plan):
            self._enter(Phase.RETURN, now_s)
            self.commands.send(now_s, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)
            return
        if self.vehicle.battery_fraction < self.config.return_battery_fraction:
            self._enter(Phase.SORTIE_END, now_s)
            self.commands.send(now_s, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)
            return
        self._settled_since = None
        self._enter(Phase.GOTO, now_s)

    def _on_contact(self, time_s: float) -> None:
        dot = self.plan[self.current]
        contact = self.vehicle.position_at(time_s)
        state = self.states[self.current]
        state.painted = True
        state.contact_rho = contact.tolist()
        state.contact_time_s = time_s
        state.contact_psi_rad = float(self.vehicle.psi_rad)
        state.sortie = self.sortie
        if self.journal is not None:
            self.journal.write_dot(state)  # before this frame is answered
        # Back off along the line flown, keeping the yaw of the touch: turning with the pad on the
        # wall swings it back in (a second mark).
        self._retreat_psi_rad = self.estimator.yaw_reference_rad(dot.ref_w)
        back = self.estimator.approach_direction_rho(dot.ref_w)
        estimate = self.estimator.add_contact(dot.ref_w, contact, state.contact_psi_rad)
        self._refresh_targets(self.current + 1)
        self.publisher.dot(state)
        self._publish_estimate(estimate, time_s)
        self._publish_wall_model(time_s)
        if dot.item_seq is not None:
            self.reached.append(dot.item_seq)
        self._hold = contact - self.config.retreat_distance_m * back
        self._enter(Phase.RETREAT, time_s)

    def _refresh_targets(self, first: int) -> None:
        for s, d in zip(self.states[first:], self.plan[first:]):
            if not s.painted:
                s.target_rho = self.estimator.target_rho(d.ref_w).tolist()

    def _publish_estimate(self, e: RigidEstimate, time_s: float) -> None:
        self.publisher.wall_estimate(bus.WallEstimate(float(e.delta_w[0]), float(e.delta_w[1]),
                                                      math.degrees(e.gamma_rad), e.contacts_used, time_s))

    def _publish_wall_model(self, time_s: float) -> None:
        model = self.estimator.wall_model(time_s)
        if model is not None:
            self.publisher.wall(model)

    def _setpoint(self, now_s: float) -> Setpoint:
        psi = self.estimator.yaw_reference_rad(self._ref())
        if self.phase == Phase.GOTO:
            return Setpoint(psi, position_rho_m=self._waiting_point())
        if self.phase == Phase.APPROACH:
            # Along the approach direction at the approach speed; across it, back onto the line
            # through the waiting point (a P loop on the cross-track error).
            c, pos = self.config, self.vehicle.position_rho_m
            direction = self.estimator.approach_direction_rho(self._ref())
            offset = self._waiting_point() - pos
            cross = offset - (offset @ direction) * direction
            return Setpoint(psi, velocity_rho_mps=c.approach_speed_mps * direction + c.hold_gain_per_s * cross)
        if self.phase == Phase.RETREAT:
            return Setpoint(self._retreat_psi_rad, position_rho_m=self._hold)
        if self.phase == Phase.OFFBOARD:
            return Setpoint(self.vehicle.psi_rad, position_rho_m=self._hold)
        return Setpoint(self.vehicle.psi_rad, position_rho_m=self.vehicle.position_rho_m.copy())

    def _fail(self, now_s: float, why: str) -> None:
        self.message = why
        self._enter(Phase.FAILED, now_s)
        if self.vehicle.armed:
            self.commands.send(now_s, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)

    def _enter(self, phase: Phase, now_s: float) -> None:
        if phase == Phase.OFFBOARD:
            self.commands.pending = None  # an earlier mode switch's ACK says nothing about this one
        self.phase = phase
        self._since_s = now_s
        self.publish_status(now_s)

    def publish_status(self, now_s: float) -> None:
        painted = sum(1 for s in self.states if s.painted)
        current = self.current if self.phase in (Phase.GOTO, Phase.APPROACH, Phase.RETREAT) else None
        self.publisher.mission_status(bus.MissionStatus(self.phase.value, len(self.plan), painted, current, now_s,
                                                        self.message, self.sortie))
