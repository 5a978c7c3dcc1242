"""The sortie's life around the painting: configure, take charge of the vehicle in whatever state a
(re)start finds it, arm, take off, take over in OFFBOARD, follow the autopilot's failsafes, go home
for a battery swap or at the end.  :class:`Sortie` is owned by the painter (:class:`mission.painter.PaintMission`),
which it reaches only through :class:`Painting`: what a sortie needs of the dots painted around it."""
from __future__ import annotations

import dataclasses
from typing import Protocol

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from dotpaint import bus
from dotpaint.bus import MissionPhase
from dotpaint.choices import ActionName
from dotpaint.px4 import Px4Mode
from mission.actions import Outcome, VehicleActions
from mission.contact import ContactDetector
from mission.estimators import WallEstimator
from mission.journal import Journal
from mission.painter_types import Hold, PainterConfig
from mission.vehicle_state import LANDED_IN_AIR, LANDED_ON_GROUND, VehicleState


class Painting(Protocol):
    """The painter as a sortie sees it: the vehicle and its services, the phase it is in, the dots."""

    vehicle: VehicleState
    actions: VehicleActions
    config: PainterConfig
    estimator: WallEstimator
    journal: Journal | None
    detector: ContactDetector
    odometry_resets: bool  # on-board odometry: R_rho restarts at every arming
    message: str
    current: int  # the dot being painted (or next)
    states: list[bus.DotState]
    since_s: float  # when the current phase began
    hold: Hold  # what OFFBOARD holds between approaches

    def enter(self, phase: MissionPhase, now_s: float) -> None: ...
    def fail(self, now_s: float, why: str) -> None: ...
    def dots_left(self) -> bool: ...
    def ref(self) -> np.ndarray: ...
    def travelled(self, position_rho_m: np.ndarray, ref_w: np.ndarray | None = None) -> float: ...
    def next_dot(self, now_s: float) -> None: ...
    def journal_failed(self, now_s: float, beside_ref_w: np.ndarray | None = None) -> None: ...
    def forget_dot_start(self) -> None: ...


class Sortie:
    """One battery's flight and the turns between them: the sortie count (a new odometry frame each), and what the
    mission ends as once it lands after its last return."""

    def __init__(self, painting: Painting):
        self.p = painting
        self.number = 0  # sorties flown (journaled at each take-off)
        self.end_phase = MissionPhase.COMPLETE  # what landing after the last return makes of the mission
        self._config_step = 0
        self._charged_since_s: float | None = None  # on the pad with a fresh pack, waiting for the autopilot's position
        self.after_departure = MissionPhase.RETURN  # where a departure from the wall leads
        self._departure_ref_w = np.zeros(3)  # the dot whose approach line it backs off along

    def tick_configure(self, now_s: float) -> None:
        """Ask for the telemetry rates contact detection needs (refusal is tolerated), then take charge."""
        if self.p.actions.current is not None and self.p.actions.current.outcome == Outcome.PENDING:
            return
        requests = [(mavlink.MAVLINK_MSG_ID_HIGHRES_IMU, self.p.config.imu_interval_us),
                    (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, self.p.config.position_interval_us)]
        if self._config_step < len(requests):
            self.p.actions.set_interval(now_s, *requests[self._config_step])
            self._config_step += 1
        else:
            self.take_charge(now_s)

    def take_charge(self, now_s: float) -> None:
        """Decide from the vehicle's observed state (a new mission, or a restart in any phase)."""
        v = self.p.vehicle
        if not v.heartbeat_seen or v.landed_state == 0 or not v.battery_seen or not v.autopilot_has_position(now_s):
            return  # armed? flying? charged? localised (a vision fix: our own odometry, in vo)? not known yet
        remaining = self.p.dots_left()
        if v.armed and v.mode == Px4Mode.TAKEOFF:
            self.p.enter(MissionPhase.TAKEOFF, now_s)  # climbing (or about to): this sortie is journaled already
            self.p.actions.takeoff(now_s)  # already so: done without a command
        elif v.armed and v.landed_state == LANDED_IN_AIR:
            if v.mode in (Px4Mode.RTL, Px4Mode.LAND):
                self.go_home(now_s, self._home())
            else:
                self.take_over(now_s)
        elif v.armed:
            if remaining and v.battery_fraction >= self.p.config.return_battery_fraction:
                self._take_off(now_s)
            else:
                self.go_home(now_s, self._home())
        elif not remaining:
            self.p.enter(MissionPhase.COMPLETE, now_s)
        elif v.battery_fraction < self.p.config.return_battery_fraction:
            self.p.enter(MissionPhase.SWAP, now_s)
        else:
            self._arm(now_s)

    def _arm(self, now_s: float) -> None:
        self._charged_since_s = None
        self.p.enter(MissionPhase.ARM, now_s)
        self.p.actions.arm(now_s)

    def tick_arm(self, now_s: float) -> None:
        outcome = self.p.actions.outcome(ActionName.ARM)
        if outcome == Outcome.DONE:
            self._take_off(now_s)
        elif outcome is not None and outcome != Outcome.PENDING:
            self.p.fail(now_s, self.p.actions.current.describe())

    def _take_off(self, now_s: float) -> None:
        """A take-off from the pad: a new sortie (a new odometry frame), journaled before the
        command; unless the current sortie has no contact yet (a restart between the journal line
        and the take-off), which it then continues."""
        if self.number == 0 or any(s.painted and s.sortie == self.number for s in self.p.states):
            if self.p.odometry_resets and self.number > 0:
                self.p.estimator.new_frame()  # the tracker re-initialised at this arming: a new R_rho
            self.number += 1
            if self.p.journal is not None and not self.p.journal.write_sortie(self.number):
                self.p.journal_failed(now_s)
                return
        self.p.enter(MissionPhase.TAKEOFF, now_s)
        self.p.actions.takeoff(now_s)

    def tick_takeoff(self, now_s: float) -> None:
        outcome = self.p.actions.outcome(ActionName.TAKEOFF)
        v = self.p.vehicle
        if outcome in (Outcome.REFUSED, Outcome.NO_ANSWER):
            self.p.fail(now_s, self.p.actions.current.describe())
        elif outcome == Outcome.DONE and v.landed_state == LANDED_IN_AIR and v.mode == Px4Mode.LOITER:
            self.take_over(now_s, back_off=False)

    def take_over(self, now_s: float, back_off: bool = True) -> None:
        """Hold here and switch to OFFBOARD; after an interruption or a restart the hold point is
        backed off from the wall along the next dot's approach (the pad may be at the wall)."""
        back = self.p.estimator.approach_direction_rho(self.p.ref()) if back_off else np.zeros(3)
        self.p.hold = Hold(self.p.vehicle.position_rho_m - self.p.config.retreat_distance_m * back,
                           self.p.vehicle.psi_rad, back_off)
        self.p.forget_dot_start()  # an interrupted dot says nothing about what a dot costs
        self.p.actions.clear()
        self.p.enter(MissionPhase.OFFBOARD, now_s)

    def tick_offboard(self, now_s: float) -> None:
        outcome = self.p.actions.outcome(ActionName.OFFBOARD)
        if outcome is None:
            if now_s - self.p.since_s > 0.3:  # setpoints must stream before the switch
                self.p.actions.offboard(now_s)
        elif outcome == Outcome.DONE and self.p.hold.backing_off:
            self.p.enter(MissionPhase.RETREAT, now_s)  # to the hold point, then the next dot
        elif outcome == Outcome.DONE:
            self.p.next_dot(now_s)
        elif outcome != Outcome.PENDING:
            self.p.fail(now_s, self.p.actions.current.describe())

    def leave_wall(self, now_s: float, ref_w: np.ndarray, then: MissionPhase) -> None:
        """Go home (``then``), from the waiting points' distance to the wall: nearer than that, back off
        first, straight along the approach line of the dot ``ref_w`` last flown.  The autopilot's RTL climbs
        where it is before it flies home (as PX4's), and a climb beside the facade is drawn in by the air
        (seen: RTL asked 0.49 m from the wall at the end of a retreat, the pad (reach 0.30 m) touched it
        1.3 m higher, a stray mark)."""
        inside_m = self.p.travelled(self.p.vehicle.position_rho_m, ref_w)
        if inside_m <= self.p.config.arrive_tolerance_m:
            self.go_home(now_s, then)
            return
        # onto the waiting points' plane, keeping the yaw of the hold
        self.p.hold = dataclasses.replace(self.p.hold, position_rho_m=self.p.vehicle.position_rho_m
                                          - inside_m * self.p.estimator.approach_direction_rho(ref_w))
        self._departure_ref_w = ref_w
        self.after_departure = then
        self.p.enter(MissionPhase.DEPART, now_s)

    def tick_depart(self, now_s: float) -> None:
        """Far enough once no nearer the wall than the waiting plane: moving air holds no point to centimetres."""
        if self.interrupted(now_s):
            return
        if self.p.travelled(self.p.vehicle.position_rho_m, self._departure_ref_w) <= self.p.config.arrive_tolerance_m:
            self.go_home(now_s, self.after_departure)

    def _home(self) -> MissionPhase:
        """Going home for a fresh pack while dots remain, else for good."""
        return MissionPhase.SORTIE_END if self.p.dots_left() else MissionPhase.RETURN

    def go_home(self, now_s: float, phase: MissionPhase) -> None:
        self.p.enter(phase, now_s)
        self.p.actions.return_home(now_s)

    def tick_sortie_end(self, now_s: float) -> None:
        v = self.p.vehicle
        if self.p.actions.outcome(ActionName.RETURN) in (Outcome.REFUSED, Outcome.NO_ANSWER):
            self.p.fail(now_s, self.p.actions.current.describe())
        elif not v.armed and v.landed_state == LANDED_ON_GROUND and now_s - self.p.since_s > 1.0:
            self.p.enter(MissionPhase.SWAP, now_s)
        else:
            self._keep_returning(now_s)

    def _keep_returning(self, now_s: float) -> None:
        """In the air on the way home, the autopilot left its Return or Land by itself: ask for the return again.
        Seen with real PX4 in vo: the mission computer killed mid-approach took PX4's external vision with it,
        PX4 landed blind (a failsafe the restarted computer followed home), and when the vision came back PX4
        went back to the mode the operator had chosen, OFFBOARD, and stayed there on the ground, armed."""
        v = self.p.vehicle
        if (v.armed and v.landed_state == LANDED_IN_AIR and v.mode not in (Px4Mode.RTL, Px4Mode.LAND)
                and now_s - self.p.since_s > 1.0 and self.p.actions.outcome(ActionName.RETURN) == Outcome.DONE):
            if self.end_phase == MissionPhase.COMPLETE:  # a failure's message stays what failed
                self.p.message = f"autopilot left its return ({v.mode.name if v.mode else 'unknown mode'}): asking again"
            self.p.actions.return_home(now_s)

    def tick_swap(self, now_s: float) -> None:
        """Arm once the pack is fresh and the autopilot has a position (it refuses to arm without one)."""
        v = self.p.vehicle
        if v.battery_fraction < self.p.config.full_battery_fraction:
            self._charged_since_s = None
            if now_s - self.p.since_s > self.p.config.swap_timeout_s:
                self.p.fail(now_s, f"no fresh battery after {self.p.config.swap_timeout_s:.0f} s on the ground")
        elif v.autopilot_has_position(now_s):
            self._arm(now_s)
        elif self._charged_since_s is None:
            self._charged_since_s = now_s
        elif now_s - self._charged_since_s > self.p.config.position_timeout_s:
            self.p.fail(now_s, f"no position from the autopilot {self.p.config.position_timeout_s:.0f} s after the "
                             "swap (its vision lost?)")

    def interrupted(self, now_s: float) -> bool:
        """The autopilot left OFFBOARD by itself (battery failsafe, setpoint loss): follow it."""
        mode = self.p.vehicle.mode
        if mode == Px4Mode.OFFBOARD or now_s - self.p.since_s < 1.0:
            return False
        self.p.detector.disarm()
        if mode in (Px4Mode.RTL, Px4Mode.LAND):
            # seen: a LAND failsafe while leaving the wall after the last dot used to fly a second, empty sortie
            home = self._home()
            self.p.message = (f"autopilot {mode.name} with dot {self.p.current} to paint: resuming after a battery swap"
                            if home == MissionPhase.SORTIE_END
                            else f"autopilot {mode.name} after the last dot: following it home")
            self.go_home(now_s, home)
        else:
            self.p.message = f"autopilot {mode.name if mode else 'left OFFBOARD'} during dot {self.p.current}: taking over"
            self.take_over(now_s)
        return True

    def tick_return(self, now_s: float) -> None:
        v = self.p.vehicle
        if self.p.actions.outcome(ActionName.RETURN) in (Outcome.REFUSED, Outcome.NO_ANSWER):
            self.p.fail(now_s, self.p.actions.current.describe())
        elif not v.armed and v.landed_state == LANDED_ON_GROUND:
            self.p.enter(self.end_phase, now_s)
        else:
            self._keep_returning(now_s)
