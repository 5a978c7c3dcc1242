"""Vehicle actions as PX4 clients do them: a command whose outcome is the vehicle's observed state.

An acknowledgement is advice; the truth is what HEARTBEAT (armed flag, mode) and
EXTENDED_SYS_STATE (landed state) say.  So an action whose goal state is already
seen is done without sending anything (arm, take-off and mission start are not
safe to repeat blindly); a missing COMMAND_ACK is *unknown*: the command is sent
again (confirmation + 1, as MAVSDK) until the goal state is seen or the deadline
passes, in vehicle time; a refusal counts only if the first HEARTBEAT after it
still shows the goal unmet (a take-off refused because the vehicle is already
climbing is a take-off done).  TEMPORARILY_REJECTED means "not now" (an arming
refused while the attitude estimate settles): the command is asked again at
each resend until the deadline, and reported as refused only then.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink

from dotpaint.choices import ActionName
from dotpaint.px4 import AUTOPILOT_COMPID, AUTOPILOT_SYSID, Px4Mode
from mission.vehicle_state import LANDED_IN_AIR, LANDED_ON_GROUND, VehicleState

RESEND_S = 0.5  # MAVSDK's command timeout
DEADLINE_S = 6.0  # give up on an action not seen done by then

Goal = Callable[[VehicleState], bool]


class Outcome(enum.Enum):
    PENDING = "pending"
    DONE = "done"
    REFUSED = "refused"
    NO_ANSWER = "no answer"


@dataclass
class Action:
    name: str  # an ActionName, or a description (stream rates)
    command: int
    params: tuple[float, ...]
    goal: Goal | None  # None: done on any acknowledgement (best effort, e.g. stream rates)
    started_s: float
    sent_s: float
    attempts: int = 1
    refusal: int | None = None  # MAV_RESULT of a refusal, resolved at the next heartbeat
    refusal_heartbeats: int = 0  # heartbeats seen when the refusal arrived
    rejected_for_now: bool = False  # TEMPORARILY_REJECTED: asked again until the deadline
    outcome: Outcome = Outcome.PENDING

    def describe(self) -> str:
        if self.outcome == Outcome.REFUSED and self.refusal is not None:
            return f"{self.name} refused ({mavlink.enums['MAV_RESULT'][self.refusal].name})"
        return f"{self.name}: {self.outcome.value} after {self.attempts} attempt(s)"


def armed(v: VehicleState) -> bool:
    return v.armed


def taking_off(v: VehicleState) -> bool:
    return v.armed and (v.mode == Px4Mode.TAKEOFF or v.landed_state == LANDED_IN_AIR)


def in_offboard(v: VehicleState) -> bool:
    return v.mode == Px4Mode.OFFBOARD


def returning(v: VehicleState) -> bool:
    return v.mode in (Px4Mode.RTL, Px4Mode.LAND) or (not v.armed and v.landed_state == LANDED_ON_GROUND)


class VehicleActions:
    """One action at a time; :attr:`current` shows its fate."""

    def __init__(self, send: Callable[[mavlink.MAVLink_message], None], mav: mavlink.MAVLink, vehicle: VehicleState):
        self._send = send
        self._mav = mav
        self.vehicle = vehicle
        self.current: Action | None = None
        self._polled_s: float | None = None
        # set by the main loop while it reads the backlog of a stall (this process stopped, the vehicle not):
        # the vehicle time that backlog spans does not count against an action (seen with real PX4 at --speed 2:
        # a 3 s freeze at the switch to OFFBOARD used up all 6 s of it, and the thawed mission failed)
        self.catching_up = False

    # -- the actions the painter uses ------------------------------------------
    def arm(self, now_s: float) -> None:
        self._start(now_s, ActionName.ARM, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), armed)

    def takeoff(self, now_s: float) -> None:
        self._start(now_s, ActionName.TAKEOFF, mavlink.MAV_CMD_NAV_TAKEOFF, (math.nan,) * 7, taking_off)

    def offboard(self, now_s: float) -> None:
        main, sub = Px4Mode.OFFBOARD.value
        self._start(now_s, ActionName.OFFBOARD, mavlink.MAV_CMD_DO_SET_MODE, (1 | 128, main, sub), in_offboard)

    def return_home(self, now_s: float) -> None:
        self._start(now_s, ActionName.RETURN, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, (), returning)

    def set_interval(self, now_s: float, msg_id: int, interval_us: int) -> None:
        self._start(now_s, f"message interval {msg_id}", mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                    (msg_id, interval_us), None)

    def set_param(self, name: str, value: float) -> None:
        """PARAM_SET of a REAL32 parameter, best effort: not an action (nothing waits for it)."""
        self._send(self._mav.param_set_encode(AUTOPILOT_SYSID, AUTOPILOT_COMPID, name.encode(), value,
                                              mavlink.MAV_PARAM_TYPE_REAL32))

    # -- state -----------------------------------------------------------------
    def outcome(self, name: ActionName) -> Outcome | None:
        """The fate of the current action if it is ``name``, else None."""
        return self.current.outcome if self.current is not None and self.current.name == name else None

    def handle_ack(self, msg: mavlink.MAVLink_message) -> None:
        a = self.current
        if a is None or a.outcome != Outcome.PENDING or msg.command != a.command:
            return
        if msg.result == mavlink.MAV_RESULT_IN_PROGRESS:
            return
        if a.goal is None:
            a.outcome = Outcome.DONE
        elif msg.result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED:
            a.rejected_for_now = True
        elif msg.result != mavlink.MAV_RESULT_ACCEPTED and a.refusal is None:
            a.refusal = msg.result
            a.refusal_heartbeats = self.vehicle.heartbeats

    def poll(self, now_s: float) -> None:
        a = self.current
        previous_s, self._polled_s = self._polled_s, now_s
        if a is None or a.outcome != Outcome.PENDING:
            return
        if self.catching_up and previous_s is not None:
            a.started_s += now_s - max(previous_s, a.started_s)
        if a.goal is not None and a.goal(self.vehicle):
            a.outcome = Outcome.DONE
        elif a.refusal is not None:
            if self.vehicle.heartbeats > a.refusal_heartbeats:
                a.outcome = Outcome.REFUSED  # a fresh heartbeat still shows the goal unmet
        elif now_s - a.started_s > DEADLINE_S:
            if a.goal is None:
                a.outcome = Outcome.DONE
            elif a.rejected_for_now:
                a.outcome, a.refusal = Outcome.REFUSED, mavlink.MAV_RESULT_TEMPORARILY_REJECTED
            else:
                a.outcome = Outcome.NO_ANSWER
        elif now_s - a.sent_s >= RESEND_S:
            a.attempts += 1
            a.sent_s = now_s
            self._transmit(a)

    def clear(self) -> None:
        self.current = None

    def _start(self, now_s: float, name: str, command: int, params: tuple[float, ...], goal: Goal | None) -> None:
        action = Action(name, command, tuple((list(params) + [0.0] * 7)[:7]), goal, now_s, now_s)
        self.current = action
        if goal is not None and goal(self.vehicle):
            action.outcome = Outcome.DONE  # already so: nothing to send
            return
        self._transmit(action)

    def _transmit(self, a: Action) -> None:
        self._send(self._mav.command_long_encode(AUTOPILOT_SYSID, AUTOPILOT_COMPID, a.command, a.attempts - 1,
                                                 *a.params))
