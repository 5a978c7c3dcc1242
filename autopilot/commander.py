"""Flight modes and arming, PX4 semantics: the mode logic behind commands.

Produces the :class:`Setpoint` the controller follows each tick.  Times are
vehicle (simulated) seconds so that every timeout scales with lockstep.

Position loss, as PX4's mode fallback: a mode that needs a local position
(take-off, offboard, hold, mission, return) whose position has been invalid
for COM_POS_FS_DELAY falls back to Land, which without a position is PX4's
Descend (heading held, down at the landing speed; on the wire AUTO.LAND, as PX4
reports Descend), except that it brakes on the dead-reckoned velocity where
PX4's Descend only levels: PX4 dead-reckons its position for EKF2_NOAID_TOUT
(5 s) before it calls it invalid, ours after 0.4 s, and a level descent keeps
the approach's speed (seen: into the wall, 16 stray marks).  When the position
is valid again, the mode the vehicle was in comes back (PX4's fallback clears
with its condition); a mode asked for meanwhile becomes that mode.
"""
from __future__ import annotations

import enum

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from autopilot.control import Setpoint
from autopilot.hal import PoseSample
from autopilot.mission_exec import Leg
from autopilot.offboard import OffboardTarget, parse_target, to_setpoint
from dotpaint import frames
from dotpaint.px4 import Px4Mode

ACCEPTED, DENIED = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_DENIED
NOT_NOW = mavlink.MAV_RESULT_TEMPORARILY_REJECTED  # a refusal that clears by itself: ask again

OFFBOARD_STREAM_MIN_AGE_S = 0.5  # PX4 wants > 2 Hz before switching
LANDED_ALT_M = 0.3
IN_AIR_ALT_M = 0.15
LAND_STILL_TIME_S = 0.5
BLIND_STILL_MPS = 0.25  # |dead-reckoned vertical speed| of a vehicle that has touched down (its drift is ~0.05/s)
POSITION_MODES = (Px4Mode.TAKEOFF, Px4Mode.OFFBOARD, Px4Mode.LOITER, Px4Mode.MISSION, Px4Mode.RTL)


class LandedState(enum.IntEnum):
    """MAV_LANDED_STATE."""

    ON_GROUND = mavlink.MAV_LANDED_STATE_ON_GROUND
    IN_AIR = mavlink.MAV_LANDED_STATE_IN_AIR
    TAKEOFF = mavlink.MAV_LANDED_STATE_TAKEOFF
    LANDING = mavlink.MAV_LANDED_STATE_LANDING


class Commander:
    def __init__(self, params: dict[str, float], status_text=lambda severity, text: None):
        self.params = params
        self.status_text = status_text
        self.armed = False
        self.mode = Px4Mode.LOITER
        self.landed = LandedState.ON_GROUND
        self.home_ned = np.zeros(3)
        self.home_yaw_rad = 0.0
        self.hold_ned = np.zeros(3)
        self.hold_yaw_rad = 0.0
        self.offboard: OffboardTarget | None = None
        self._rtl_phase = ""
        self._still_since_s: float | None = None
        self._landed_since_s: float | None = None
        self._pose: PoseSample | None = None
        self.mission_legs: list[Leg] = []
        self.mission_seq = 0
        self.mission_events: list[tuple[str, int]] = []  # ("reached" | "current", seq)
        self._leg_arrived_s: float | None = None
        self._position_lost_since_s: float | None = None
        self.fallback_from: Px4Mode | None = None  # the mode a position loss made the vehicle leave
        self.low_thrust = True  # the last control tick's thrust was low (set by the node): touched down, when blind

    # -- commands ----------------------------------------------------------
    def load_mission(self, legs: list[Leg]) -> None:
        """A new mission (an accepted upload): flown from its first item."""
        self.mission_legs = legs
        self.mission_seq = 0

    def set_home(self, position_ned_m: np.ndarray) -> None:
        self.home_ned = np.array(position_ned_m, float)

    def position_reset(self, jump_ned_m: np.ndarray) -> None:
        """The estimate jumped (vision back after dead reckoning): the hold point moves with it."""
        self.hold_ned = self.hold_ned + jump_ned_m

    def take_mission_events(self) -> list[tuple[str, int]]:
        """("reached" | "current", seq) since the last call, for MISSION_ITEM_REACHED / MISSION_CURRENT."""
        events, self.mission_events = self.mission_events, []
        return events

    def arm(self, now_s: float, arm: bool, force: bool, battery_fraction: float, tilt_aligned: bool) -> int:
        """``tilt_aligned``: the attitude estimate agrees with the accelerometer (always, on a pose
        source that is the truth); until it does, arming is refused for now, as PX4's preflight
        check of its estimator."""
        if arm:
            if self.armed:
                return ACCEPTED
            if self.landed != LandedState.ON_GROUND and not force:
                self.status_text(4, "Arming denied: not landed")
                return DENIED
            if battery_fraction < self.params["BAT_LOW_THR"] and not force:
                self.status_text(4, "Arming denied: battery low")
                return DENIED
            if self._pose is None or not self._pose.valid:
                self.status_text(4, "Arming denied: no valid position")
                return DENIED
            if not tilt_aligned and not force:
                self.status_text(4, "Arming denied: attitude not aligned")
                return NOT_NOW
            self.armed = True
            self.home_ned = self._pose.position_ned_m.copy()
            self.home_yaw_rad = self._yaw(self._pose)
            self._capture_hold()
            self._landed_since_s = now_s
            self.status_text(6, "Armed")
            return ACCEPTED
        if self.landed != LandedState.ON_GROUND and not force:
            self.status_text(4, "Disarming denied: not landed")
            return DENIED
        self.disarm()
        return ACCEPTED

    def disarm(self) -> None:
        if self.armed:
            self.status_text(6, "Disarmed")
        self.armed = False
        self._landed_since_s = None
        self.fallback_from = None

    def set_mode(self, now_s: float, mode: Px4Mode) -> int:
        if self.fallback_from is not None and mode in POSITION_MODES + (Px4Mode.LAND,):
            self.fallback_from = None if mode == Px4Mode.LAND else mode  # what comes back with the position
            return ACCEPTED
        if mode == self.mode:
            return ACCEPTED
        if mode == Px4Mode.OFFBOARD and not self._offboard_fresh(now_s, OFFBOARD_STREAM_MIN_AGE_S):
            self.status_text(4, "Switching to Offboard denied: no setpoint stream")
            return DENIED
        if mode == Px4Mode.TAKEOFF:
            return self.takeoff(now_s)
        if mode in (Px4Mode.MANUAL, Px4Mode.ALTCTL, Px4Mode.POSCTL) and self.landed != LandedState.ON_GROUND:
            self.status_text(4, "No RC: manual modes unavailable in the air")
            return DENIED
        if mode == Px4Mode.MISSION:
            return self.start_mission(now_s, self.mission_seq if self.mission_seq < len(self.mission_legs) else 0)
        self._enter(mode)
        return ACCEPTED

    def start_mission(self, now_s: float, first_seq: int) -> int:
        if not self.mission_legs or not 0 <= first_seq < len(self.mission_legs):
            self.status_text(4, "Mission start denied: no mission")
            return DENIED
        if not self.armed:
            self.status_text(4, "Mission start denied: disarmed")
            return DENIED
        self.mission_seq = first_seq
        self._leg_arrived_s = None
        self._enter(Px4Mode.MISSION)
        self.mission_events.append(("current", first_seq))
        return ACCEPTED

    def takeoff(self, now_s: float) -> int:
        if not self.armed:
            self.status_text(4, "Takeoff denied: disarmed")
            return DENIED
        if self.landed != LandedState.ON_GROUND:
            return DENIED
        self._enter(Px4Mode.TAKEOFF)
        return ACCEPTED

    def offboard_setpoint(self, now_s: float, frame: int, type_mask: int, pos, vel, yaw: float,
                          yaw_rate: float) -> None:
        here = self._pose.position_ned_m if self._pose is not None else np.zeros(3)
        target = parse_target(now_s, frame, type_mask, pos, vel, yaw, yaw_rate, here, self._yaw(self._pose))
        if target is not None:  # only LOCAL_NED and BODY_NED are accepted, as PX4
            self.offboard = target

    # -- per tick ----------------------------------------------------------
    def step(self, now_s: float, pose: PoseSample) -> Setpoint | None:
        """Mode logic for one control tick; None means no flight control
        (motors off when disarmed, idling when armed on the ground)."""
        self._pose = pose
        self._update_landed(now_s, pose)
        if not self.armed:
            return None
        self._position_failsafe(now_s, pose)
        if self.mode == Px4Mode.OFFBOARD and not self._offboard_fresh(now_s, self.params["COM_OF_LOSS_T"]):
            self._offboard_lost()
        if self.landed == LandedState.ON_GROUND and self.mode not in (Px4Mode.TAKEOFF, Px4Mode.OFFBOARD,
                                                                      Px4Mode.MISSION):
            self._auto_disarm(now_s)
            return None
        if self.mode == Px4Mode.TAKEOFF:
            return self._takeoff_step(pose)
        if self.mode == Px4Mode.OFFBOARD:
            return to_setpoint(self.offboard)
        if self.mode == Px4Mode.LAND:
            return self._land_step(pose)
        if self.mode == Px4Mode.RTL:
            return self._rtl_step(pose)
        if self.mode == Px4Mode.MISSION:
            return self._mission_step(now_s, pose)
        return Setpoint(position_ned_m=self.hold_ned, yaw_rad=self.hold_yaw_rad)

    # -- internals ---------------------------------------------------------
    @staticmethod
    def _yaw(pose: PoseSample | None) -> float:
        if pose is None:
            return 0.0
        return frames.yaw_of_rotmat(pose.r_ned_from_frd)

    def _capture_hold(self) -> None:
        if self._pose is not None:
            self.hold_ned = self._pose.position_ned_m.copy()
            self.hold_yaw_rad = self._yaw(self._pose)

    def _enter(self, mode: Px4Mode) -> None:
        self.mode = mode
        self._capture_hold()
        self._still_since_s = None
        if mode == Px4Mode.RTL:
            self._rtl_phase = "climb"
            self.hold_ned[2] = min(self.hold_ned[2], self.home_ned[2] - self.params["RTL_RETURN_ALT"])
        if mode == Px4Mode.TAKEOFF:
            self.hold_ned[2] = self.home_ned[2] - self.params["MIS_TAKEOFF_ALT"]

    def _position_failsafe(self, now_s: float, pose: PoseSample) -> None:
        if pose.valid:
            self._position_lost_since_s = None
            if self.fallback_from is not None:
                mode, self.fallback_from = self.fallback_from, None
                self.status_text(5, f"Local position regained: back to {mode.name}")
                self._enter(mode)
            return
        if self._position_lost_since_s is None:
            self._position_lost_since_s = now_s
        if self.mode in POSITION_MODES and now_s - self._position_lost_since_s >= self.params["COM_POS_FS_DELAY"]:
            self.fallback_from = self.mode
            self.status_text(2, "Failsafe: no local position, descending")
            self._enter(Px4Mode.LAND)

    def _offboard_fresh(self, now_s: float, max_age_s: float) -> bool:
        return self.offboard is not None and now_s - self.offboard.time_s <= max_age_s

    def _offboard_lost(self) -> None:
        action = int(self.params["COM_OBL_RC_ACT"])
        mode = {3: Px4Mode.RTL, 4: Px4Mode.LAND}.get(action, Px4Mode.LOITER)
        self.status_text(4, f"Offboard setpoints lost: switching to {mode.name}")
        self._enter(mode)

    def _update_landed(self, now_s: float, pose: PoseSample) -> None:
        alt = self.home_ned[2] - pose.position_ned_m[2]
        if self.landed == LandedState.ON_GROUND and alt > IN_AIR_ALT_M and pose.valid:
            self.landed = LandedState.IN_AIR
            self._landed_since_s = None
        elif self.landed != LandedState.ON_GROUND and self._touching_down(alt, pose) \
                and (self.mode in (Px4Mode.LAND, Px4Mode.RTL) or not self.armed):
            if self._still_since_s is None:
                self._still_since_s = now_s
            elif now_s - self._still_since_s > LAND_STILL_TIME_S:
                self.landed = LandedState.ON_GROUND
                self._landed_since_s = now_s
                self.status_text(6, "Landing detected")
        elif self.landed != LandedState.ON_GROUND:
            self._still_since_s = None

    def _touching_down(self, alt_m: float, pose: PoseSample) -> bool:
        """Low and still; without a position (its height dead-reckoned, drifting) PX4's land detector's
        test instead: low thrust and no vertical movement."""
        if not pose.valid:
            return self.low_thrust and abs(pose.velocity_ned_mps[2]) < BLIND_STILL_MPS
        return alt_m < LANDED_ALT_M and abs(pose.velocity_ned_mps[2]) < 0.1

    def _auto_disarm(self, now_s: float) -> None:
        if self._landed_since_s is not None and self.mode in (Px4Mode.LAND, Px4Mode.RTL) \
                and now_s - self._landed_since_s > self.params["COM_DISARM_LAND"]:
            self.disarm()
            self.mode = Px4Mode.LOITER

    def _takeoff_step(self, pose: PoseSample) -> Setpoint:
        if abs(pose.position_ned_m[2] - self.hold_ned[2]) < 0.1:
            self.mode = Px4Mode.LOITER
        return Setpoint(position_ned_m=self.hold_ned, yaw_rad=self.hold_yaw_rad)

    def _land_step(self, pose: PoseSample) -> Setpoint:
        alt = self.home_ned[2] - pose.position_ned_m[2]
        speed = self.params["MPC_LAND_SPEED"] if alt > 0.6 else 0.3
        if not pose.valid:  # Descend: no position to hold; brake (dead-reckoned velocity), down at the landing speed
            return Setpoint(velocity_ned_mps=np.array([0.0, 0.0, speed]), yaw_rad=self.hold_yaw_rad)
        # Hold x, y; descend at the landing speed (the z position term is zero).
        target = np.array([self.hold_ned[0], self.hold_ned[1], pose.position_ned_m[2]])
        return Setpoint(position_ned_m=target, velocity_ned_mps=np.array([0.0, 0.0, speed]), yaw_rad=self.hold_yaw_rad)

    def _rtl_step(self, pose: PoseSample) -> Setpoint:
        if self._rtl_phase == "climb" and pose.position_ned_m[2] <= self.hold_ned[2] + 0.15:
            self._rtl_phase = "return"
            self.hold_ned[:2] = self.home_ned[:2]
        if self._rtl_phase == "return" and np.linalg.norm(pose.position_ned_m[:2] - self.home_ned[:2]) < 0.15 \
                and np.linalg.norm(pose.velocity_ned_mps) < 0.2:
            self._rtl_phase = "descend"
        if self._rtl_phase == "descend":
            return self._land_step(pose)
        return Setpoint(position_ned_m=self.hold_ned, yaw_rad=self.hold_yaw_rad)

    def _mission_step(self, now_s: float, pose: PoseSample) -> Setpoint:
        leg = self.mission_legs[self.mission_seq]
        if leg.command in (mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH):
            land = leg.command == mavlink.MAV_CMD_NAV_LAND
            self._enter(Px4Mode.LAND if land else Px4Mode.RTL)
            if land and leg.target_xy is not None:
                self.hold_ned[:2] = leg.target_xy
            self._leg_reached(now_s)
            return self._land_step(pose) if land else self._rtl_step(pose)
        target = self.hold_ned.copy()
        if leg.target_xy is not None:
            target[:2] = leg.target_xy
        if leg.target_down_m is not None and (leg.command != mavlink.MAV_CMD_NAV_TAKEOFF or leg.target_down_m < 0):
            target[2] = leg.target_down_m
        elif leg.command == mavlink.MAV_CMD_NAV_TAKEOFF:
            target[2] = self.home_ned[2] - self.params["MIS_TAKEOFF_ALT"]
        if np.linalg.norm(pose.position_ned_m - target) < leg.accept_m:
            if self._leg_arrived_s is None:
                self._leg_arrived_s = now_s
            if now_s - self._leg_arrived_s >= leg.hold_s:
                self.hold_ned = target.copy()
                self._leg_reached(now_s)
        else:
            self._leg_arrived_s = None
        return Setpoint(position_ned_m=target, yaw_rad=self.hold_yaw_rad)

    def _leg_reached(self, now_s: float) -> None:
        self.mission_events.append(("reached", self.mission_seq))
        self._leg_arrived_s = None
        if self.mission_seq + 1 < len(self.mission_legs):
            self.mission_seq += 1
            self.mission_events.append(("current", self.mission_seq))
        elif self.mode == Px4Mode.MISSION:
            self.mission_seq = len(self.mission_legs)
            self._enter(Px4Mode.LOITER)  # PX4 holds after the last item
