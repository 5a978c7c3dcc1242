"""The sortie's life around the painting: configure, take charge of the vehicle in whatever state a
(re)start finds it, arm, take off, take over in OFFBOARD, follow the autopilot's failsafes, go home
for a battery swap or at the end.  A mixin of :class:`mission.painter.PaintMission`, whose state it
shares; the painting of the dots themselves is in painter.py."""
from __future__ import annotations

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from dotpaint.bus import MissionPhase
from dotpaint.choices import ActionName
from dotpaint.px4 import Px4Mode
from mission.actions import Outcome
from mission.vehicle_state import LANDED_IN_AIR, LANDED_ON_GROUND


class SortieLifecycle:
    def _tick_configure(self, now_s: float) -> None:
        """Ask for the telemetry rates contact detection needs (refusal is tolerated), then take charge."""
        if self.actions.current is not None and self.actions.current.outcome == Outcome.PENDING:
            return
        requests = [(mavlink.MAVLINK_MSG_ID_HIGHRES_IMU, self.config.imu_interval_us),
                    (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, self.config.position_interval_us)]
        if self._config_step < len(requests):
            self.actions.set_interval(now_s, *requests[self._config_step])
            self._config_step += 1
        else:
            self._take_charge(now_s)

    def _take_charge(self, now_s: float) -> None:
        """Decide from the vehicle's observed state (a new mission, or a restart in any phase)."""
        v = self.vehicle
        if not v.heartbeat_seen or v.landed_state == 0 or not v.battery_seen or not v.autopilot_has_position(now_s):
            return  # armed? flying? charged? localised (a vision fix: our own odometry, in vo)? not known yet
        remaining = self._first_unpainted() < len(self.plan)
        if v.armed and v.mode == Px4Mode.TAKEOFF:
            self._enter(MissionPhase.TAKEOFF, now_s)  # climbing (or about to): this sortie is journaled already
            self.actions.takeoff(now_s)  # already so: done without a command
        elif v.armed and v.landed_state == LANDED_IN_AIR:
            if v.mode in (Px4Mode.RTL, Px4Mode.LAND):
                self._go_home(now_s, self._home())
            else:
                self._take_over(now_s)
        elif v.armed:
            if remaining and v.battery_fraction >= self.config.return_battery_fraction:
                self._take_off(now_s)
            else:
                self._go_home(now_s, self._home())
        elif not remaining:
            self._enter(MissionPhase.COMPLETE, now_s)
        elif v.battery_fraction < self.config.return_battery_fraction:
            self._enter(MissionPhase.SWAP, now_s)
        else:
            self._arm(now_s)

    def _arm(self, now_s: float) -> None:
        self._charged_since_s = None
        self._enter(MissionPhase.ARM, now_s)
        self.actions.arm(now_s)

    def _tick_arm(self, now_s: float) -> None:
        outcome = self.actions.outcome(ActionName.ARM)
        if outcome == Outcome.DONE:
            self._take_off(now_s)
        elif outcome is not None and outcome != Outcome.PENDING:
            self.fail(now_s, self.actions.current.describe())

    def _take_off(self, now_s: float) -> None:
        """A take-off from the pad: a new sortie (a new odometry frame), journaled before the
        command; unless the current sortie has no contact yet (a restart between the journal line
        and the take-off), which it then continues."""
        if self.sortie == 0 or any(s.painted and s.sortie == self.sortie for s in self.states):
            if self.odometry_resets and self.sortie > 0:
                self.estimator.new_frame()  # the tracker re-initialised at this arming: a new R_rho
            self.sortie += 1
            if self.journal is not None and not self.journal.write_sortie(self.sortie):
                self._journal_failed(now_s)
                return
        self._enter(MissionPhase.TAKEOFF, now_s)
        self.actions.takeoff(now_s)

    def _tick_takeoff(self, now_s: float) -> None:
        outcome = self.actions.outcome(ActionName.TAKEOFF)
        v = self.vehicle
        if outcome in (Outcome.REFUSED, Outcome.NO_ANSWER):
            self.fail(now_s, self.actions.current.describe())
        elif outcome == Outcome.DONE and v.landed_state == LANDED_IN_AIR and v.mode == Px4Mode.LOITER:
            self._take_over(now_s, back_off=False)

    def _take_over(self, now_s: float, back_off: bool = True) -> None:
        """Hold here and switch to OFFBOARD; after an interruption or a restart the hold point is
        backed off from the wall along the next dot's approach (the pad may be at the wall)."""
        back = self.estimator.approach_direction_rho(self._ref()) if back_off else np.zeros(3)
        self._hold = self.vehicle.position_rho_m - self.config.retreat_distance_m * back
        self._hold_psi_rad = self.vehicle.psi_rad
        self._backing_off = back_off
        self._dot_began_battery = None  # an interrupted dot says nothing about what a dot costs
        self.actions.clear()
        self._enter(MissionPhase.OFFBOARD, now_s)

    def _tick_offboard(self, now_s: float) -> None:
        outcome = self.actions.outcome(ActionName.OFFBOARD)
        if outcome is None:
            if now_s - self._since_s > 0.3:  # setpoints must stream before the switch
                self.actions.offboard(now_s)
        elif outcome == Outcome.DONE and self._backing_off:
            self._enter(MissionPhase.RETREAT, now_s)  # to the hold point, then the next dot
        elif outcome == Outcome.DONE:
            self._next_dot(now_s)
        elif outcome != Outcome.PENDING:
            self.fail(now_s, self.actions.current.describe())

    def _leave_wall(self, now_s: float, ref_w: np.ndarray, then: MissionPhase) -> None:
        """Go home (``then``), from the waiting points' distance to the wall: nearer than that, back off
        first, straight along the approach line of the dot ``ref_w`` last flown.  The autopilot's RTL climbs
        where it is before it flies home (as PX4's), and a climb beside the facade is drawn in by the air
        (seen: RTL asked 0.49 m from the wall at the end of a retreat, the pad (reach 0.30 m) touched it
        1.3 m higher, a stray mark)."""
        inside_m = self._travelled(self.vehicle.position_rho_m, ref_w)
        if inside_m <= self.config.arrive_tolerance_m:
            self._go_home(now_s, then)
            return
        # onto the waiting points' plane, keeping the yaw of the hold
        self._hold = self.vehicle.position_rho_m - inside_m * self.estimator.approach_direction_rho(ref_w)
        self._departure_ref_w = ref_w
        self._after_departure = then
        self._enter(MissionPhase.DEPART, now_s)

    def _tick_depart(self, now_s: float) -> None:
        """Far enough once no nearer the wall than the waiting plane: moving air holds no point to centimetres."""
        if self._interrupted(now_s):
            return
        if self._travelled(self.vehicle.position_rho_m, self._departure_ref_w) <= self.config.arrive_tolerance_m:
            self._go_home(now_s, self._after_departure)

    def _home(self) -> MissionPhase:
        """Going home for a fresh pack while dots remain, else for good."""
        return MissionPhase.SORTIE_END if self._first_unpainted() < len(self.plan) else MissionPhase.RETURN

    def _go_home(self, now_s: float, phase: MissionPhase) -> None:
        self._enter(phase, now_s)
        self.actions.return_home(now_s)

    def _tick_sortie_end(self, now_s: float) -> None:
        v = self.vehicle
        if self.actions.outcome(ActionName.RETURN) in (Outcome.REFUSED, Outcome.NO_ANSWER):
            self.fail(now_s, self.actions.current.describe())
        elif not v.armed and v.landed_state == LANDED_ON_GROUND and now_s - self._since_s > 1.0:
            self._enter(MissionPhase.SWAP, now_s)
        else:
            self._keep_returning(now_s)

    def _keep_returning(self, now_s: float) -> None:
        """In the air on the way home, the autopilot left its Return or Land by itself: ask for the return again.
        Seen with real PX4 in vo: the mission computer killed mid-approach took PX4's external vision with it,
        PX4 landed blind (a failsafe the restarted computer followed home), and when the vision came back PX4
        went back to the mode the operator had chosen, OFFBOARD, and stayed there on the ground, armed."""
        v = self.vehicle
        if (v.armed and v.landed_state == LANDED_IN_AIR and v.mode not in (Px4Mode.RTL, Px4Mode.LAND)
                and now_s - self._since_s > 1.0 and self.actions.outcome(ActionName.RETURN) == Outcome.DONE):
            if self._end_phase == MissionPhase.COMPLETE:  # a failure's message stays what failed
                self.message = f"autopilot left its return ({v.mode.name if v.mode else 'unknown mode'}): asking again"
            self.actions.return_home(now_s)

    def _tick_swap(self, now_s: float) -> None:
        """Arm once the pack is fresh and the autopilot has a position (it refuses to arm without one)."""
        v = self.vehicle
        if v.battery_fraction < self.config.full_battery_fraction:
            self._charged_since_s = None
            if now_s - self._since_s > self.config.swap_timeout_s:
                self.fail(now_s, f"no fresh battery after {self.config.swap_timeout_s:.0f} s on the ground")
        elif v.autopilot_has_position(now_s):
            self._arm(now_s)
        elif self._charged_since_s is None:
            self._charged_since_s = now_s
        elif now_s - self._charged_since_s > self.config.position_timeout_s:
            self.fail(now_s, f"no position from the autopilot {self.config.position_timeout_s:.0f} s after the "
                             "swap (its vision lost?)")

    def _interrupted(self, now_s: float) -> bool:
        """The autopilot left OFFBOARD by itself (battery failsafe, setpoint loss): follow it."""
        mode = self.vehicle.mode
        if mode == Px4Mode.OFFBOARD or now_s - self._since_s < 1.0:
            return False
        self.detector.disarm()
        if mode in (Px4Mode.RTL, Px4Mode.LAND):
            # seen: a LAND failsafe while leaving the wall after the last dot used to fly a second, empty sortie
            home = self._home()
            self.message = (f"autopilot {mode.name} with dot {self.current} to paint: resuming after a battery swap"
                            if home == MissionPhase.SORTIE_END
                            else f"autopilot {mode.name} after the last dot: following it home")
            self._go_home(now_s, home)
        else:
            self.message = f"autopilot {mode.name if mode else 'left OFFBOARD'} during dot {self.current}: taking over"
            self._take_over(now_s)
        return True

    def _tick_return(self, now_s: float) -> None:
        v = self.vehicle
        if self.actions.outcome(ActionName.RETURN) in (Outcome.REFUSED, Outcome.NO_ANSWER):
            self.fail(now_s, self.actions.current.describe())
        elif not v.armed and v.landed_state == LANDED_ON_GROUND:
            self._enter(self._end_phase, now_s)
        else:
            self._keep_returning(now_s)
