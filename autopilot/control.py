"""Cascaded multicopter control: position -> velocity -> attitude -> rate -> mixer.

All in NED / body FRD like PX4.  The structure (P position loop, PID
velocity loop producing an acceleration, thrust-vector attitude with a
geometric error, P rate loop, quad-X mixer) is PX4's mc_pos_control /
mc_att_control / mc_rate_control reduced to what a small quad needs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np

from autopilot.hal import AirframeParams, PoseSample
from dotpaint import frames
from dotpaint.frames import STANDARD_GRAVITY_MPS2


@dataclass
class Setpoint:
    """What the mode logic wants; ``None`` fields are not controlled."""

    position_ned_m: np.ndarray | None = None
    velocity_ned_mps: np.ndarray | None = None
    yaw_rad: float | None = None
    yaw_rate_radps: float = 0.0


@dataclass
class ControlGains:
    pos_p: tuple[float, float, float] = (1.8, 1.8, 2.0)
    vel_p: tuple[float, float, float] = (4.0, 4.0, 6.0)
    vel_i: tuple[float, float, float] = (1.5, 1.5, 3.0)
    att_p: tuple[float, float, float] = (8.0, 8.0, 4.0)
    rate_p: tuple[float, float, float] = (22.0, 22.0, 8.0)
    max_vel_xy_mps: float = 1.0
    max_vel_up_mps: float = 1.0
    max_vel_down_mps: float = 0.7
    max_tilt_rad: float = math.radians(30.0)
    vel_i_limit_mps2: float = 3.0


Vec3 = tuple[float, float, float]


class CascadeGains(NamedTuple):
    """What :func:`_cascade` reads, by name: :class:`ControlGains` with the rate gains as torque per rad/s
    (times the airframe's inertia), in plain floats (a record numba passes by value)."""

    pos_p_n: float
    pos_p_e: float
    pos_p_d: float
    vel_p_n: float
    vel_p_e: float
    vel_p_d: float
    vel_i_n: float
    vel_i_e: float
    vel_i_d: float
    att_p_x: float
    att_p_y: float
    att_p_z: float
    rate_torque_p_x: float  # N m per rad/s
    rate_torque_p_y: float
    rate_torque_p_z: float
    max_vel_xy_mps: float
    max_vel_up_mps: float
    max_vel_down_mps: float
    max_tilt_rad: float
    vel_i_limit_mps2: float

    @classmethod
    def of(cls, gains: ControlGains, inertia_kgm2: Vec3) -> "CascadeGains":
        rate_torque_p = (i * p for i, p in zip(inertia_kgm2, gains.rate_p))
        return cls(*(float(v) for v in (*gains.pos_p, *gains.vel_p, *gains.vel_i, *gains.att_p, *rate_torque_p,
                                        gains.max_vel_xy_mps, gains.max_vel_up_mps, gains.max_vel_down_mps,
                                        gains.max_tilt_rad, gains.vel_i_limit_mps2)))


@dataclass
class ControlOutput:
    motors: tuple[float, float, float, float]  # thrust fractions in [0, 1], PX4 quad-X order
    thrust_n: float
    acc_sp_ned: Vec3


def quad_x_allocation(airframe: AirframeParams) -> np.ndarray:
    """[T, tau_x, tau_y, tau_z] = A @ motor thrusts, PX4 quad-X order, FRD.

    Motor positions (forward, right): 1 (+a,+a), 2 (-a,-a), 3 (+a,-a),
    4 (-a,+a); motors 1 and 2 spin counter-clockwise seen from above.
    Thrust acts along -z, so tau = r x F gives tau_x = -y T, tau_y = x T.
    """
    a, km = airframe.arm_length_m, airframe.yaw_torque_per_thrust_m
    pos = np.array([[a, a], [-a, -a], [a, -a], [-a, a]])
    spin = np.array([1.0, 1.0, -1.0, -1.0])
    return np.vstack([np.ones(4), -pos[:, 1], pos[:, 0], km * spin])


class MulticopterController:
    """Turns a :class:`Setpoint` and the current state into motor commands.

    The cascade runs at 250 Hz on 3-vectors: it is one compiled call
    (:func:`_cascade`) on plain floats, in the order of the steps below.
    """

    def __init__(self, airframe: AirframeParams, gains: ControlGains | None = None):
        self.airframe = airframe
        self.gains = gains or ControlGains()
        self._mix = np.ascontiguousarray(np.linalg.inv(quad_x_allocation(airframe)))
        self._inertia = tuple(float(v) for v in airframe.inertia_kgm2)
        self._vel_integral = np.zeros(3)
        self.set_gains(self.gains)

    def set_gains(self, gains: ControlGains) -> None:
        self.gains = gains
        self._gains = CascadeGains.of(gains, self._inertia)

    def reset(self) -> None:
        self._vel_integral[:] = 0.0

    def update(self, dt_s: float, sp: Setpoint, pose: PoseSample, gyro_frd: np.ndarray) -> ControlOutput:
        r = pose.r_ned_from_frd
        yaw = sp.yaw_rad if sp.yaw_rad is not None else frames.yaw_of_rotmat(r)
        out = _cascade(dt_s, _NO_VECTOR if sp.position_ned_m is None else sp.position_ned_m,
                       _ZERO_VECTOR if sp.velocity_ned_mps is None else sp.velocity_ned_mps,
                       float(yaw), float(sp.yaw_rate_radps), pose.position_ned_m, pose.velocity_ned_mps, r, gyro_frd,
                       self._gains, self._vel_integral, self._mix, self.airframe.mass_kg,
                       self.airframe.max_thrust_per_motor_n)
        return ControlOutput(motors=out[:4], thrust_n=out[4], acc_sp_ned=out[5:])


_NO_VECTOR = np.full(3, np.nan)  # a setpoint without a position
_ZERO_VECTOR = np.zeros(3)  # ... without a velocity feed-forward


@numba.njit(cache=True)
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@numba.njit(cache=True)
def _unit(v):
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    return (v[0] / n, v[1] / n, v[2] / n)


# typed: compiled (or loaded from the cache) at import, not at its first call in flight (README, "Speed")
@numba.njit((numba.float64, numba.float64[:], numba.float64[:], numba.float64, numba.float64, numba.float64[:],
             numba.float64[:], numba.float64[:, :], numba.float64[:], numba.typeof(CascadeGains(*[0.0] * 20)),
             numba.float64[:], numba.float64[:, :], numba.float64, numba.float64), cache=True)
def _cascade(dt_s, sp_position, sp_velocity, yaw, yaw_rate, position, velocity, r, gyro, g, integral, mix,
             mass_kg, full_thrust_n):
    """P position, PID velocity, geometric attitude, P rate, quad-X mix: (4 motors, thrust, 3 acceleration).

    ``integral`` is updated in place.  NaN ``sp_position``: no position.
    """
    vx, vy, vz = sp_velocity[0], sp_velocity[1], sp_velocity[2]
    if not math.isnan(sp_position[0]):
        vx = vx + g.pos_p_n * (sp_position[0] - position[0])
        vy = vy + g.pos_p_e * (sp_position[1] - position[1])
        vz = vz + g.pos_p_d * (sp_position[2] - position[2])
    max_xy_mps = g.max_vel_xy_mps
    xy = math.hypot(vx, vy)
    if xy > max_xy_mps:
        scale = max_xy_mps / xy
        vx, vy = vx * scale, vy * scale
    sx, sy, sz = vx, vy, min(max(vz, -g.max_vel_up_mps), g.max_vel_down_mps)
    ex, ey, ez = sx - velocity[0], sy - velocity[1], sz - velocity[2]
    lim = g.vel_i_limit_mps2
    ix = min(max(integral[0] + g.vel_i_n * ex * dt_s, -lim), lim)
    iy = min(max(integral[1] + g.vel_i_e * ey * dt_s, -lim), lim)
    iz = min(max(integral[2] + g.vel_i_d * ez * dt_s, -lim), lim)
    integral[0], integral[1], integral[2] = ix, iy, iz
    ax, ay, az = g.vel_p_n * ex + ix, g.vel_p_e * ey + iy, g.vel_p_d * ez + iz
    max_acc_xy = STANDARD_GRAVITY_MPS2 * math.tan(g.max_tilt_rad)
    xy = math.hypot(ax, ay)
    if xy > max_acc_xy:
        ax, ay = ax * max_acc_xy / xy, ay * max_acc_xy / xy
    az = min(az, 0.8 * STANDARD_GRAVITY_MPS2)  # never command free fall
    fx, fy, fz = mass_kg * ax, mass_kg * ay, mass_kg * (az - STANDARD_GRAVITY_MPS2)
    fn = math.sqrt(fx * fx + fy * fy + fz * fz)
    zd = (-fx / fn, -fy / fn, -fz / fn)  # desired body z (down) axis
    thrust = max(0.0, -(fx * r[0, 2] + fy * r[1, 2] + fz * r[2, 2]))
    yd = _unit(_cross(zd, (math.cos(yaw), math.sin(yaw), 0.0)))
    xd = _cross(yd, zd)
    # att_err = vee(R_des^T R - R^T R_des) / 2, with e_ij = (column i of R_des) . (column j of R)
    e01 = xd[0] * r[0, 1] + xd[1] * r[1, 1] + xd[2] * r[2, 1]
    e02 = xd[0] * r[0, 2] + xd[1] * r[1, 2] + xd[2] * r[2, 2]
    e10 = yd[0] * r[0, 0] + yd[1] * r[1, 0] + yd[2] * r[2, 0]
    e12 = yd[0] * r[0, 2] + yd[1] * r[1, 2] + yd[2] * r[2, 2]
    e20 = zd[0] * r[0, 0] + zd[1] * r[1, 0] + zd[2] * r[2, 0]
    e21 = zd[0] * r[0, 1] + zd[1] * r[1, 1] + zd[2] * r[2, 1]
    rate_x, rate_y = -g.att_p_x * (0.5 * (e21 - e12)), -g.att_p_y * (0.5 * (e02 - e20))
    rate_z = -g.att_p_z * (0.5 * (e10 - e01)) + yaw_rate
    tx = g.rate_torque_p_x * (rate_x - gyro[0])
    ty = g.rate_torque_p_y * (rate_y - gyro[1])
    tz = g.rate_torque_p_z * (rate_z - gyro[2])
    m = [min(max((mix[k, 0] * thrust + mix[k, 1] * tx + mix[k, 2] * ty + mix[k, 3] * tz) / full_thrust_n, 0.0), 1.0)
         for k in range(4)]
    return m[0], m[1], m[2], m[3], thrust, ax, ay, az
