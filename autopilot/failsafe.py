"""The battery failsafe, as PX4's COM_LOW_BAT_ACT: warn at LOW, return (or land) at CRITICAL,
land at EMERGENCY; a STATUSTEXT at every change of charge state.  And the failure detector."""
from __future__ import annotations

import math
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink

from autopilot import telemetry
from autopilot.commander import Commander, LandedState
from dotpaint.px4 import Px4Mode

STATE_NAMES = {mavlink.MAV_BATTERY_CHARGE_STATE_LOW: "low", mavlink.MAV_BATTERY_CHARGE_STATE_CRITICAL: "critical",
               mavlink.MAV_BATTERY_CHARGE_STATE_EMERGENCY: "emergency", mavlink.MAV_BATTERY_CHARGE_STATE_OK: "ok"}


class BatteryFailsafe:
    def __init__(self, params, commander: Commander, status_text: Callable[[int, str], None]):
        self.params = params
        self.commander = commander
        self.status_text = status_text
        self.state = mavlink.MAV_BATTERY_CHARGE_STATE_OK

    def update(self, now_s: float, fraction: float) -> None:
        state = telemetry.charge_state(fraction, self.params)
        if state == self.state:
            return
        self.state = state
        self.status_text(4, f"Battery {STATE_NAMES[state]}: {fraction * 100:.0f}% remaining")
        c = self.commander
        action = int(self.params["COM_LOW_BAT_ACT"])  # PX4: 0 warn, 2 Land at critical, 3 Return, then Land
        if not c.armed or c.landed == LandedState.ON_GROUND or action == 0:
            return
        if state == mavlink.MAV_BATTERY_CHARGE_STATE_CRITICAL and c.mode not in (Px4Mode.RTL, Px4Mode.LAND):
            c.set_mode(now_s, Px4Mode.LAND if action == 2 else Px4Mode.RTL)
        elif state == mavlink.MAV_BATTERY_CHARGE_STATE_EMERGENCY and c.mode != Px4Mode.LAND:
            c.set_mode(now_s, Px4Mode.LAND)


FD_AXES = (("roll", "FD_FAIL_R", "FD_FAIL_R_TTRI"), ("pitch", "FD_FAIL_P", "FD_FAIL_P_TTRI"))  # name, limit, trigger


class FailureDetector:
    """PX4's failure detector (FD_FAIL_R / FD_FAIL_P): an estimated roll or pitch beyond its limit for its
    trigger time is a vehicle out of control (flipped, tumbling, lying on its side): the motors are cut.
    PX4 disarms in the first seconds after arming and terminates later only if CBRK_FLIGHTTERM allows it;
    for a multicopter both cut the motors, and here they always do."""

    def __init__(self, params, commander: Commander, status_text: Callable[[int, str], None]):
        self.params = params
        self.commander = commander
        self.status_text = status_text
        self._beyond_since_s: dict[str, float] = {}  # axis name -> since when beyond its limit

    def update(self, now_s: float, r_ned_from_frd) -> None:
        if not self.commander.armed:
            self._beyond_since_s.clear()
            return
        roll, pitch = math.atan2(r_ned_from_frd[2, 1], r_ned_from_frd[2, 2]), -math.asin(
            max(-1.0, min(1.0, r_ned_from_frd[2, 0])))
        for (axis, limit, trigger), angle in zip(FD_AXES, (roll, pitch)):
            if abs(math.degrees(angle)) <= self.params[limit]:
                self._beyond_since_s.pop(axis, None)
                continue
            since_s = self._beyond_since_s.setdefault(axis, now_s)
            if now_s - since_s >= self.params[trigger]:
                self.status_text(0, f"Critical failure: {axis} {math.degrees(angle):.0f} deg, motors cut")
                self.commander.disarm()
                self._beyond_since_s.clear()
                return
