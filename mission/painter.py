"""The dot-painting mission as a state machine ticked in vehicle time.

For each planned dot i (paper section 3.2): hold the waiting point
Q_i = P_i* - Delta d_i (R_rho; d_i the estimator's approach direction, +y_rho
in the paper) with the yaw reference, approach along d_i under velocity
control until the IMU contact detector fires, record
the contact point (the localisation's position of the drone then), update
the wall estimate, go back to Q_i, continue.  Everything reaches the vehicle
as standard MAVLink (arm, NAV_TAKEOFF, DO_SET_MODE offboard, setpoints, RTL); the sortie around the
dots (take-off, take-over, failsafes, battery returns) is the :class:`mission.sortie.Sortie` it owns.
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

from dotpaint import bus
from dotpaint.bus import MissionPhase
from dotpaint.airframe import PAD_REACH_M
from dotpaint.frames import STANDARD_GRAVITY_MPS2
from mission.actions import VehicleActions
from mission.contact import ContactDetector
from mission.estimators import RigidEstimate, WallEstimator
from mission.approach import approach_velocity, replay_journal, waiting_point
from mission.journal import Journal, JournalState
from mission.pad_lever import PadLever
from mission.painter_types import Hold, PainterConfig, Setpoint
from mission.plan import PlannedDot
from mission.publisher import Publishing
from mission.sortie import Sortie
from mission.vehicle_state import VehicleState, yaw_error_rad

# phases in which the mission flies an armed vehicle: a disarm there is the vehicle lost
AIRBORNE_PHASES = (MissionPhase.TAKEOFF, MissionPhase.OFFBOARD, MissionPhase.GOTO, MissionPhase.APPROACH,
                   MissionPhase.RETREAT, MissionPhase.DEPART)


class PaintMission:
    """Decides, each tick, what the vehicle does next; every path back into painting starts at the
    first unpainted dot (a dot's painted state is journaled at its contact), so no dot is painted twice."""

    def __init__(self, config: PainterConfig, estimator: WallEstimator, actions: VehicleActions,
                 publisher: Publishing, vehicle: VehicleState, journal: Journal | None = None, odometry_resets: bool = False,
                 send_now: Callable[[float, "Setpoint"], None] = lambda time_s, setpoint: None,
                 pad_reach_m: float = PAD_REACH_M):
        """``send_now``: sends a setpoint at once, outside the tick (the retreat after a contact)."""
        self.config = config
        self.send_now = send_now
        self.journal = journal
        self.odometry_resets = odometry_resets  # on-board odometry: R_rho restarts at every arming
        self.sortie = Sortie(self)  # the flight around the dots: take-off, failsafes, battery returns
        self.estimator = estimator
        self.actions = actions
        self.publisher = publisher
        self.vehicle = vehicle
        self.detector = ContactDetector()
        self.lever = PadLever(pad_reach_m, config.pad_lever_filter_s) if config.aim_pad else None
        self.phase = MissionPhase.WAIT_DRAWING
        self.plan: list[PlannedDot] = []
        self.states: list[bus.DotState] = []
        self.current = 0
        self.message = ""
        self.since_s = 0.0  # when the current phase began
        self._settled_since: float | None = None
        self._short_offboard_loss: bool | None = None  # COM_OF_LOSS_T as last set (None: not yet, by this process)
        self._aborts_this_dot = 0
        self._abort_checked = False
        self._start_m = 0.0  # where on the approach line the next approach starts (> 0 after a broken-off one)
        self.hold = Hold(np.zeros(3), 0.0)  # what OFFBOARD holds between approaches
        self._configure_hold: Setpoint | None = None
        self._dot_began_battery: float | None = None  # the pack when the current dot's flight began
        self._dot_cost_battery = 0.0  # what the last dot flown to its end drew from the pack (a fraction)
        self.reached: list[int] = []  # item seqs painted since the last tick (MISSION_ITEM_REACHED)
        phase, sortie = MissionPhase, self.sortie
        self._handlers = {
            phase.CONFIGURE: sortie.tick_configure, phase.ARM: sortie.tick_arm, phase.TAKEOFF: sortie.tick_takeoff,
            phase.OFFBOARD: sortie.tick_offboard, phase.GOTO: self._tick_goto, phase.APPROACH: self._tick_approach,
            phase.RETREAT: self._tick_retreat, phase.DEPART: sortie.tick_depart, phase.SORTIE_END: sortie.tick_sortie_end,
            phase.SWAP: sortie.tick_swap, phase.RETURN: sortie.tick_return,
        }

    # -- inputs --------------------------------------------------------------
    def load(self, plan: list[PlannedDot]) -> None:
        self.plan = plan
        self.states = [bus.DotState(d.index, d.kind, d.ref_w.tolist(), self.estimator.target_rho(d.ref_w).tolist())
                       for d in plan]
        for s in self.states:
            self.publisher.dot(s)
        self._publish_estimate(self.estimator.estimate(), 0.0)
        self.enter(MissionPhase.READY, 0.0)

    def resume(self, saved: JournalState, now_s: float) -> None:
        """Continue a journaled mission: estimator re-fed in painting order; what to do next is
        decided from the vehicle's state once it is known (:meth:`mission.sortie.Sortie.take_charge`)."""
        self.plan = replay_journal(saved, self.estimator, self.odometry_resets)
        self.states = saved.dots
        self.sortie.number = saved.sortie
        self._refresh_targets()
        for s in self.states:
            self.publisher.dot(s)
        self._publish_estimate(self.estimator.estimate(), now_s)
        self._publish_wall_model(now_s)
        self.current = self.first_unpainted()
        painted = sum(s.painted for s in self.states)
        self.message = f"resumed from journal: {painted}/{len(self.states)} dots painted"
        self.enter(MissionPhase.CONFIGURE, now_s)

    def start(self, now_s: float) -> bool:
        """MAV_CMD_MISSION_START: True if the mission is (now or already) started."""
        if self.phase in (MissionPhase.WAIT_DRAWING, MissionPhase.FAILED):
            return False
        if self.phase != MissionPhase.READY:
            return True  # a repeated start (its first ACK was lost) is the same start
        # the plan is durable before anyone hears of the start (a kill at "configure" used to find no plan)
        journaled = self.journal is None or self.journal.write_plan(self.states, [d.item_seq for d in self.plan])
        self.enter(MissionPhase.CONFIGURE, now_s)
        if not journaled:
            self.journal_failed(now_s)
        return True

    def imu(self, time_s: float, accel_y_frd_mps2: float) -> None:
        if not self.detector.armed:
            return  # 250 Hz: nothing to detect between approaches
        # the specific force of a drone at rest, on FRD y: R^T (0, 0, -g), from the autopilot's attitude
        gravity_y = -STANDARD_GRAVITY_MPS2 * float(self.vehicle.r_ned_from_frd[2, 1])
        event = self.detector.feed(time_s, accel_y_frd_mps2, gravity_y)
        if event is not None and (self.phase == MissionPhase.APPROACH or self._breaking_off):
            self._on_contact(event.time_s)

    @property
    def _breaking_off(self) -> bool:
        """Backing off from a broken-off approach: a touch now (the wall nearer than the estimate said, and
        0.3 m/s take ~8 cm to stop) is this dot's contact, not a stray mark."""
        return self.phase == MissionPhase.RETREAT and self._start_m > 0.0

    @property
    def running(self) -> bool:
        return self.phase not in (MissionPhase.WAIT_DRAWING, MissionPhase.READY)

    @property
    def done(self) -> bool:
        return self.phase in bus.FINAL_PHASES

    # -- tick ----------------------------------------------------------------
    def tick(self, now_s: float) -> Setpoint:
        self.actions.poll(now_s)
        if self.lever is not None:
            self.lever.update(now_s, self.vehicle.r_ned_from_frd, self.vehicle.psi_rad)
        if self.phase in AIRBORNE_PHASES and self._vehicle_lost(now_s):
            return self._setpoint()
        handler = self._handlers.get(self.phase)
        if handler is not None:
            handler(now_s)
        return self._setpoint()

    def _vehicle_lost(self, now_s: float) -> bool:
        """Disarmed while flown (a heartbeat's time after the phase began): the autopilot cut the motors (its
        failure detector, a kill) or something disarmed it; nothing this mission computer can do brings it back."""
        v = self.vehicle
        if v.armed or not v.heartbeat_seen or now_s - self.since_s < 1.5:
            return False
        self.detector.disarm()
        self.message = (f"vehicle disarmed in flight ({self.phase.value}, dot {self.current})"
                        + (f": {v.last_warning}" if v.last_warning else ""))
        self.enter(MissionPhase.VEHICLE_LOST, now_s)
        return True

    def _tick_goto(self, now_s: float) -> None:
        if self.sortie.interrupted(now_s):
            return
        if self._arrived(now_s, self._start_point(), self._aimed_position()):
            self.detector.arm()
            self._abort_checked = False
            self.enter(MissionPhase.APPROACH, now_s)

    def _tick_approach(self, now_s: float) -> None:
        if self.sortie.interrupted(now_s):
            return
        direction = self.estimator.approach_direction_rho(self.ref())
        travelled = self.travelled(self.vehicle.position_rho_m)
        if travelled > self.config.standoff_m + self.config.approach_overshoot_m:
            self.detector.disarm()
            self.fail(now_s, f"no contact for dot {self.current}")
        elif not self.vehicle.autopilot_has_position(now_s):
            # the autopilot stopped streaming its position (lost its vision): never fly at the wall on its dead
            # reckoning; its position-loss failsafe follows within a second, and the mission follows that
            self.message = f"the autopilot lost its position during dot {self.current}: backing off"
            self._break_off(now_s)
        elif self._spoiled(travelled, direction):
            self._aborts_this_dot += 1
            self._break_off(now_s)

    def _break_off(self, now_s: float) -> None:
        """Back off hard (the waiting point is the hold: the position loop saturates), and fly the last stretch
        again from ``retreat_distance_m`` before the touch once past it; the detector stays armed while backing
        off (:attr:`_breaking_off`)."""
        self._start_m = self.config.standoff_m - self.config.retreat_distance_m
        self.hold = Hold(self._waiting_point(), self.estimator.yaw_reference_rad(self.ref()))
        self.enter(MissionPhase.RETREAT, now_s)

    def _spoiled(self, travelled_m: float, direction: np.ndarray) -> bool:
        """``abort_cross_track_m``: where the pad will cross the wall, the cross-track error and its rate now
        carried on for the time left to the touch, is that far off the line (a gust took it), with
        ``abort_decision_m`` still to go.  Checked once an approach, never for a registration dot (seen: the
        first dot of the wall -10/0/-10 was 9 cm nearer than the placement put it, and a break-off touched)."""
        c = self.config
        if (c.abort_cross_track_m is None or self._abort_checked or self._aborts_this_dot >= c.max_aborts_per_dot
                or travelled_m < c.standoff_m - c.abort_decision_m):
            return False
        if self.plan[self.current].kind == "registration":
            return False  # where the wall is, only the operator's placement says yet: 10 cm may be past it
        self._abort_checked = True
        time_to_touch_s = max(c.standoff_m - travelled_m, 0.0) / c.approach_speed_mps
        predicted = self._aimed_position() + self.vehicle.velocity_rho_mps * time_to_touch_s
        offset = self._waiting_point() - predicted
        return float(np.linalg.norm(offset - (offset @ direction) * direction)) > c.abort_cross_track_m

    def _tick_retreat(self, now_s: float) -> None:
        if self.sortie.interrupted(now_s):
            return
        if self._start_m > 0.0:  # an approach broken off: back past the start of the last stretch
            if self.travelled(self._aimed_position()) <= self._start_m:
                self.detector.disarm()
                if self._left_for_a_fresh_pack(now_s, self.ref()):  # the stretch flown again is part of the dot
                    return
                self._settled_since = None
                self.enter(MissionPhase.GOTO, now_s)
            return
        if np.linalg.norm(self.vehicle.position_rho_m - self.hold.position_rho_m) < 0.1:
            self.next_dot(now_s)

    # -- helpers -------------------------------------------------------------
    def ref(self) -> np.ndarray:
        return self.plan[min(self.current, len(self.plan) - 1)].ref_w

    def _waiting_point(self) -> np.ndarray:
        return waiting_point(self.estimator, self.ref(), self.config.standoff_m)

    def travelled(self, position_rho_m: np.ndarray, ref_w: np.ndarray | None = None) -> float:
        """How far ``position_rho_m`` is along the approach line from the waiting point (of the current dot, or
        of the dot ``ref_w``): > 0 nearer the wall."""
        ref = self.ref() if ref_w is None else ref_w
        return float((position_rho_m - waiting_point(self.estimator, ref, self.config.standoff_m))
                     @ self.estimator.approach_direction_rho(ref))

    def _start_point(self) -> np.ndarray:
        """Where the approach starts: the waiting point, or on its line nearer the wall after an abort."""
        return self._waiting_point() + self._start_m * self.estimator.approach_direction_rho(self.ref())

    def _lever_offset(self) -> np.ndarray:
        """``aim_pad``: how far the lean moved the pad from where a level drone holds it (else zero)."""
        return np.zeros(3) if self.lever is None else self.lever.offset_rho_m

    def _aimed_position(self) -> np.ndarray:
        """What the painter steers: the centre of gravity, or (``aim_pad``) where a level drone's pad would be."""
        return self.vehicle.position_rho_m + self._lever_offset()

    def _arrived(self, now_s: float, point: np.ndarray, position: np.ndarray) -> bool:
        v, c = self.vehicle, self.config
        close = (np.linalg.norm(position - point) < c.arrive_tolerance_m and v.speed_mps() < c.arrive_speed_mps
                 and yaw_error_rad(v.psi_rad, self.estimator.yaw_reference_rad(self.ref())) < c.arrive_yaw_tolerance_rad)
        if not close:
            self._settled_since = None
            return False
        if self._settled_since is None:
            self._settled_since = now_s
        # a last stretch flown again needs no settling: its own check at the end judges it
        return now_s - self._settled_since >= (c.settle_time_s if self._start_m == 0.0 else 0.0)

    def first_unpainted(self) -> int:
        return next((s.index for s in self.states if not s.painted), len(self.states))

    def dots_left(self) -> bool:
        return self.first_unpainted() < len(self.plan)

    def forget_dot_start(self) -> None:
        """A dot interrupted (a take-over) says nothing of what a dot costs the pack."""
        self._dot_began_battery = None

    def next_dot(self, now_s: float) -> None:
        """The first unpainted dot in painting order, whatever happened since the last one.

        A dot is begun only if the pack is expected to keep the return reserve after it, the next dot
        costing what the last one did: with a pack small beside a dot (seen: 40 mAh, a dot 28-60 %) a dot begun
        just above the reserve ran into the autopilot's battery failsafe, whose RTL climbs where it is,
        beside the wall (stray marks)."""
        last_ref = self.ref()
        battery = self.vehicle.battery_fraction
        if self._dot_began_battery is not None:  # a dot flown to its end (a take-over forgets its start)
            self._dot_cost_battery = max(self._dot_began_battery - battery, 0.0)
        self._dot_began_battery = None
        self.current = self.first_unpainted()
        self._start_m = 0.0  # from its waiting point
        if self.current >= len(self.plan):
            self.sortie.leave_wall(now_s, last_ref, MissionPhase.RETURN)
        elif not self._left_for_a_fresh_pack(now_s, last_ref):
            self._dot_began_battery = battery
            self._settled_since = None
            self.enter(MissionPhase.GOTO, now_s)

    def _left_for_a_fresh_pack(self, now_s: float, ref_w: np.ndarray) -> bool:
        """The one place a sortie ends for the reserve: when one more dot costing what the last did would take
        the pack below the return reserve, leave the wall (``ref_w``: the dot beside which it is) and say so."""
        if self.vehicle.battery_fraction - self._dot_cost_battery >= self.config.return_battery_fraction:
            return False
        self.sortie.leave_wall(now_s, ref_w, MissionPhase.SORTIE_END)
        return True

    def _on_contact(self, time_s: float) -> None:
        dot = self.plan[self.current]
        self._aborts_this_dot, self._start_m = 0, 0.0
        contact = self.vehicle.position_at(time_s)
        state = self.states[self.current]
        state.painted = True
        state.contact_rho = contact.tolist()
        state.contact_time_s = time_s
        state.contact_psi_rad = float(self.vehicle.psi_rad)
        state.sortie = self.sortie.number
        journaled = self.journal is None or self.journal.write_dot(state)  # before this frame is answered
        # Back off along the line flown, keeping the yaw of the touch: turning with the pad on the
        # wall swings it back in (a second mark).  Commanded at once, before anything else is done
        # with the contact: a mission computer that stalls now must not leave the vehicle pushing.
        back = self.estimator.approach_direction_rho(dot.ref_w)
        self.hold = Hold(contact - self._back_off_m() * back, self.estimator.yaw_reference_rad(dot.ref_w))
        self.phase = MissionPhase.RETREAT
        self.send_now(time_s, self._setpoint())
        estimate = self.estimator.add_contact(dot.ref_w, contact, state.contact_psi_rad)
        self._refresh_targets()
        self.publisher.dot(state)
        self._publish_estimate(estimate, time_s)
        self._publish_wall_model(time_s)
        if dot.item_seq is not None:
            self.reached.append(dot.item_seq)
        self.enter(MissionPhase.RETREAT, time_s)
        if not journaled:
            self.journal_failed(time_s, dot.ref_w)  # a dot not journaled could be painted twice: stop

    def _back_off_m(self) -> float:
        """How far to back off from a touch before heading for the next dot: ``retreat_distance_m`` once two
        contacts have measured the wall's angle, the standoff before.  The first transit (the registration dot's,
        across the whole drawing by design) is flown on a wall whose angle only the placement says: at +15 deg
        its 4 m closed the 0.3 m retreat to 11 cm between pad and wall (gt) and to a touch (vo: three stray
        marks on the way), so it starts from the waiting line instead."""
        contacts = sum(1 for s in self.states if s.painted)
        return self.config.retreat_distance_m if contacts >= 2 else self.config.standoff_m

    def _refresh_targets(self) -> None:
        for s, d in zip(self.states, self.plan):
            if not s.painted:
                s.target_rho = self.estimator.target_rho(d.ref_w).tolist()

    def _publish_estimate(self, e: RigidEstimate, time_s: float) -> None:
        self.publisher.wall_estimate(bus.WallEstimate(float(e.delta_w[0]), float(e.delta_w[1]),
                                                      math.degrees(e.gamma_rad), e.contacts_used, time_s))

    def _publish_wall_model(self, time_s: float) -> None:
        model = self.estimator.wall_model(time_s)
        if model is not None:
            self.publisher.wall(model)

    def _setpoint(self) -> Setpoint:
        psi = self.estimator.yaw_reference_rad(self.ref())
        if self.phase == MissionPhase.GOTO:
            return Setpoint(psi, position_rho_m=self._start_point() - self._lever_offset())
        if self.phase == MissionPhase.APPROACH:
            return Setpoint(psi, velocity_rho_mps=approach_velocity(self.estimator, self.ref(),
                                                                    self._aimed_position(), self.config))
        if self.phase in (MissionPhase.RETREAT, MissionPhase.OFFBOARD, MissionPhase.DEPART):
            return Setpoint(self.hold.psi_rad, position_rho_m=self.hold.position_rho_m)
        if self.vehicle.position_time_s < 0:
            return Setpoint(math.nan)  # nothing known yet: hold wherever it is
        if self.phase == MissionPhase.CONFIGURE:
            if self._configure_hold is None:
                # A restart may find the pad at the wall: until it takes charge (heartbeat, landed state,
                # battery: up to a second), hold backed off along the next dot's approach, at the yaw
                # of the moment.  Only OFFBOARD follows setpoints: on the pad or in RTL this is moot.
                back = self.estimator.approach_direction_rho(self.ref())
                self._configure_hold = Setpoint(self.vehicle.psi_rad, position_rho_m=self.vehicle.position_rho_m
                                                - self.config.retreat_distance_m * back)
            return self._configure_hold
        return Setpoint(self.vehicle.psi_rad, position_rho_m=self.vehicle.position_rho_m.copy())

    def journal_failed(self, now_s: float, beside_ref_w: np.ndarray | None = None) -> None:
        """No durable record of what is painted: stop painting, bring the vehicle home (away from the wall first
        when it is beside the dot ``beside_ref_w``), end STORAGE_FAILED once it is down (:meth:`_tick_return`)."""
        exc = self.journal.failure
        self.message = f"journal {self.journal.path}: {exc.strerror or exc}: painting stopped"
        self.sortie.end_phase = MissionPhase.STORAGE_FAILED
        self.detector.disarm()
        if beside_ref_w is not None:
            self.sortie.leave_wall(now_s, beside_ref_w, MissionPhase.RETURN)
        else:
            self.sortie.go_home(now_s, MissionPhase.RETURN)

    def fail(self, now_s: float, why: str) -> None:
        """The mission cannot go on: home first if it flies (FAILED once it is down, :meth:`_tick_return`), so that
        no run ends with the vehicle in the air; a failure on the way home (the return refused) is final at once."""
        self.message = why if self.sortie.end_phase == MissionPhase.COMPLETE else f"{self.message}; then {why}"
        self.detector.disarm()
        if self.vehicle.armed and self.sortie.end_phase == MissionPhase.COMPLETE:
            self.sortie.end_phase = MissionPhase.FAILED
            self.sortie.go_home(now_s, MissionPhase.RETURN)
        else:
            self.enter(MissionPhase.FAILED, now_s)

    def enter(self, phase: MissionPhase, now_s: float) -> None:
        self.phase = phase
        self.since_s = now_s
        short = phase == MissionPhase.APPROACH  # the pad's last metre to the wall
        if short != self._short_offboard_loss and phase not in (MissionPhase.WAIT_DRAWING, MissionPhase.READY):
            self._short_offboard_loss = short
            self.actions.set_param("COM_OF_LOSS_T", self.config.contact_offboard_loss_s if short
                                   else self.config.offboard_loss_s)
        self.publish_status(now_s)

    def publish_status(self, now_s: float) -> None:
        painted = sum(1 for s in self.states if s.painted)
        current = self.current if self.phase in (MissionPhase.GOTO, MissionPhase.APPROACH, MissionPhase.RETREAT) else None
        battery = self.vehicle.battery_fraction if self.vehicle.battery_seen else None
        self.publisher.mission_status(bus.MissionStatus(self.phase, len(self.plan), painted, current, now_s,
                                                        self.message, self.sortie.number, battery))
