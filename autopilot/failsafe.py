"""The battery failsafe, as PX4's COM_LOW_BAT_ACT: warn at LOW, return (or land) at CRITICAL,
land at EMERGENCY; a STATUSTEXT at every change of charge state."""
from __future__ import annotations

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
