"""Autopilot parameters with PX4 names and defaults (those this autopilot uses)."""
from __future__ import annotations

DEFAULT_PARAMS: dict[str, float] = {
    "MIS_TAKEOFF_ALT": 2.0,  # m above home
    "RTL_RETURN_ALT": 2.8,  # m above home (PX4 default 60 m: far above any indoor wall)
    "RTL_DESCEND_ALT": 1.0,
    "MPC_LAND_SPEED": 0.5,  # m/s
    "MPC_TKO_SPEED": 1.0,  # m/s
    "COM_OF_LOSS_T": 1.0,  # s without offboard setpoints before the failsafe
    "COM_OBL_RC_ACT": 5.0,  # offboard loss action: 5 = Hold (PX4 enum: 0 pos, 1 alt, 2 manual, 3 RTL, 4 land, 5 hold)
    "COM_DISARM_LAND": 2.0,  # s on the ground before auto-disarm
    "BAT_LOW_THR": 0.15,
    "BAT_CRIT_THR": 0.07,
    "BAT_EMERGEN_THR": 0.05,
    "COM_LOW_BAT_ACT": 3.0,  # 3 = return at critical, land at emergency
}
