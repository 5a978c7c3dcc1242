"""Autopilot parameters: PX4 names, types, defaults; persisted per vehicle instance.

Index order is alphabetical, as PX4 serves its table.  INT32 parameters
travel bytewise in PARAM_VALUE.param_value (PX4's
MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE), REAL32 as plain floats.
"""
from __future__ import annotations

import json
import math
import os
import struct
from dataclasses import dataclass
from pathlib import Path

from autopilot.control import ControlGains
from dotpaint.records import say

REAL32 = 9  # MAV_PARAM_TYPE_REAL32
INT32 = 6  # MAV_PARAM_TYPE_INT32


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: float
    type: int = REAL32
    minimum: float = -math.inf
    maximum: float = math.inf


_GAINS = ControlGains()
SPECS = [
    ParamSpec("MIS_TAKEOFF_ALT", 2.0, minimum=0.3, maximum=20.0),  # m above home
    ParamSpec("RTL_RETURN_ALT", 2.8, minimum=0.5, maximum=100.0),  # PX4 default 60 m: far above an indoor wall
    ParamSpec("MPC_LAND_SPEED", 0.5, minimum=0.1, maximum=2.0),
    ParamSpec("COM_OF_LOSS_T", 1.0, minimum=0.1, maximum=60.0),  # s without offboard setpoints
    ParamSpec("COM_OBL_RC_ACT", 5, INT32, 0, 7),  # offboard loss: 3 Return, 4 Land, 5 Hold (others: Hold)
    ParamSpec("COM_DISARM_LAND", 2.0, minimum=-1.0, maximum=20.0),  # s on ground before auto-disarm; < 0 off
    ParamSpec("COM_POS_FS_DELAY", 1.0, minimum=0.0, maximum=100.0),  # s of invalid position before its failsafe
    ParamSpec("FD_FAIL_R", 60.0, minimum=0.0, maximum=180.0),  # deg of roll beyond which the attitude has failed
    ParamSpec("FD_FAIL_P", 60.0, minimum=0.0, maximum=180.0),  # deg of pitch, likewise
    ParamSpec("FD_FAIL_R_TTRI", 0.3, minimum=0.02, maximum=5.0),  # s beyond FD_FAIL_R before it counts
    ParamSpec("FD_FAIL_P_TTRI", 0.3, minimum=0.02, maximum=5.0),
    ParamSpec("SYS_FAILURE_EN", 0, INT32, 0, 1),  # 1: MAV_CMD_INJECT_FAILURE is obeyed (PX4's `failure` command)
    ParamSpec("SYS_FAIL_BAT_LVL", 2, INT32, 1, 3),  # a battery failed "wrong" reads just below: 1 low, 2 critical, 3 emergency
    ParamSpec("BAT_LOW_THR", 0.15, minimum=0.12, maximum=0.5),
    ParamSpec("BAT_CRIT_THR", 0.07, minimum=0.05, maximum=0.25),
    ParamSpec("BAT_EMERGEN_THR", 0.05, minimum=0.03, maximum=0.25),
    ParamSpec("COM_LOW_BAT_ACT", 3, INT32, 0, 3),  # 0 warn only, 2 Land at critical, 3 Return at critical + Land at emergency
    ParamSpec("MPC_XY_P", _GAINS.pos_p[0], minimum=0.0, maximum=5.0),
    ParamSpec("MPC_Z_P", _GAINS.pos_p[2], minimum=0.0, maximum=5.0),
    ParamSpec("MPC_XY_VEL_P_ACC", _GAINS.vel_p[0], minimum=0.0, maximum=15.0),
    ParamSpec("MPC_XY_VEL_I_ACC", _GAINS.vel_i[0], minimum=0.0, maximum=10.0),
    ParamSpec("MPC_Z_VEL_P_ACC", _GAINS.vel_p[2], minimum=0.0, maximum=15.0),
    ParamSpec("MPC_Z_VEL_I_ACC", _GAINS.vel_i[2], minimum=0.0, maximum=10.0),
    ParamSpec("MPC_XY_VEL_MAX", _GAINS.max_vel_xy_mps, minimum=0.1, maximum=10.0),
    ParamSpec("MPC_Z_VEL_MAX_UP", _GAINS.max_vel_up_mps, minimum=0.1, maximum=5.0),
    ParamSpec("MPC_Z_VEL_MAX_DN", _GAINS.max_vel_down_mps, minimum=0.1, maximum=5.0),
    ParamSpec("MPC_TILTMAX_AIR", math.degrees(_GAINS.max_tilt_rad), minimum=10.0, maximum=60.0),
    ParamSpec("MC_ROLL_P", _GAINS.att_p[0], minimum=0.0, maximum=15.0),
    ParamSpec("MC_PITCH_P", _GAINS.att_p[1], minimum=0.0, maximum=15.0),
    ParamSpec("MC_YAW_P", _GAINS.att_p[2], minimum=0.0, maximum=10.0),
    ParamSpec("MC_ROLLRATE_P", _GAINS.rate_p[0], minimum=0.0, maximum=60.0),
    ParamSpec("MC_PITCHRATE_P", _GAINS.rate_p[1], minimum=0.0, maximum=60.0),
    ParamSpec("MC_YAWRATE_P", _GAINS.rate_p[2], minimum=0.0, maximum=30.0),
]
SPECS.sort(key=lambda s: s.name)
BY_NAME = {s.name: s for s in SPECS}
GAIN_PARAMS = {s.name for s in SPECS if s.name.startswith(("MPC_XY", "MPC_Z", "MPC_TILT", "MC_"))}


class ParamStore:
    """Current values; written to ``path`` (JSON) on every change when given."""

    def __init__(self, path: Path | None = None, overrides: dict[str, float] | None = None):
        self.path = path
        self.values = {s.name: float(s.default) for s in SPECS}
        if path is not None and path.exists():
            stored = json.loads(path.read_text())
            self.values.update({k: float(v) for k, v in stored.items() if k in BY_NAME})
        for name, value in (overrides or {}).items():
            self.set(name, value)

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def __len__(self) -> int:
        return len(SPECS)

    def index(self, name: str) -> int:
        return next(i for i, s in enumerate(SPECS) if s.name == name)

    def set(self, name: str, value: float) -> bool:
        """Set within the spec's range; False if unknown or not finite."""
        spec = BY_NAME.get(name)
        if spec is None or not math.isfinite(value):
            return False
        value = min(max(value, spec.minimum), spec.maximum)
        self.values[name] = float(round(value)) if spec.type == INT32 else float(value)
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            tmp = self.path.with_suffix(".tmp")
            try:
                tmp.write_text(json.dumps(self.values, indent=1, sort_keys=True))
                os.replace(tmp, self.path)  # never a half-written file
            except OSError as exc:  # a full disk: the value holds until the vehicle restarts
                say(f"{self.path}: {exc.strerror or exc}: {name} not saved")
        return True

    def gains(self) -> ControlGains:
        v = self.values
        return ControlGains(
            pos_p=(v["MPC_XY_P"], v["MPC_XY_P"], v["MPC_Z_P"]),
            vel_p=(v["MPC_XY_VEL_P_ACC"], v["MPC_XY_VEL_P_ACC"], v["MPC_Z_VEL_P_ACC"]),
            vel_i=(v["MPC_XY_VEL_I_ACC"], v["MPC_XY_VEL_I_ACC"], v["MPC_Z_VEL_I_ACC"]),
            att_p=(v["MC_ROLL_P"], v["MC_PITCH_P"], v["MC_YAW_P"]),
            rate_p=(v["MC_ROLLRATE_P"], v["MC_PITCHRATE_P"], v["MC_YAWRATE_P"]),
            max_vel_xy_mps=v["MPC_XY_VEL_MAX"], max_vel_up_mps=v["MPC_Z_VEL_MAX_UP"],
            max_vel_down_mps=v["MPC_Z_VEL_MAX_DN"], max_tilt_rad=math.radians(v["MPC_TILTMAX_AIR"]),
        )


def wire_value(spec: ParamSpec, value: float) -> float:
    """The float that carries ``value`` in PARAM_VALUE / PARAM_SET."""
    if spec.type == INT32:
        return struct.unpack("<f", struct.pack("<i", int(value)))[0]
    return float(value)


def from_wire(spec: ParamSpec, param_value: float) -> float:
    if spec.type == INT32:
        return float(struct.unpack("<i", struct.pack("<f", param_value))[0])
    return float(param_value)
