"""Cascaded multicopter control: position -> velocity -> attitude -> rate -> mixer.

All in NED / body FRD like PX4.  The structure (P position loop, PID
velocity loop producing an acceleration, thrust-vector attitude with a
geometric error, P rate loop, quad-X mixer) is PX4's mc_pos_control /
mc_att_control / mc_rate_control reduced to what a small quad needs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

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


@dataclass
class ControlOutput:
    motors: np.ndarray
    thrust_n: float
    acc_sp_ned: np.ndarray = field(default_factory=lambda: np.zeros(3))


def vee(m: np.ndarray) -> np.ndarray:
    return np.array([m[2, 1], m[0, 2], m[1, 0]])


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
    """Turns a :class:`Setpoint` and the current state into motor commands."""

    def __init__(self, airframe: AirframeParams, gains: ControlGains | None = None):
        self.airframe = airframe
        self.gains = gains or ControlGains()
        self._mix = np.linalg.inv(quad_x_allocation(airframe))
        self._inertia = np.array(airframe.inertia_kgm2)
        self._vel_integral = np.zeros(3)
        self.set_gains(self.gains)

    def set_gains(self, gains: ControlGains) -> None:
        self.gains = gains
        self._vel_p, self._vel_i = np.array(gains.vel_p), np.array(gains.vel_i)
        self._att_p, self._rate_p = np.array(gains.att_p), np.array(gains.rate_p)
        self._pos_p = np.array(gains.pos_p)

    def reset(self) -> None:
        self._vel_integral[:] = 0.0

    def velocity_command(self, sp: Setpoint, pose: PoseSample) -> np.ndarray:
        g = self.gains
        vel = np.zeros(3) if sp.velocity_ned_mps is None else np.array(sp.velocity_ned_mps, float)
        if sp.position_ned_m is not None:
            vel = vel + self._pos_p * (sp.position_ned_m - pose.position_ned_m)
        xy = math.hypot(vel[0], vel[1])
        if xy > g.max_vel_xy_mps:
            vel[:2] *= g.max_vel_xy_mps / xy
        vel[2] = min(max(vel[2], -g.max_vel_up_mps), g.max_vel_down_mps)
        return vel

    def update(self, dt_s: float, sp: Setpoint, pose: PoseSample, gyro_frd: np.ndarray) -> ControlOutput:
        g, af = self.gains, self.airframe
        vel_sp = self.velocity_command(sp, pose)
        vel_err = vel_sp - pose.velocity_ned_mps
        self._vel_integral = np.clip(self._vel_integral + self._vel_i * vel_err * dt_s,
                                     -g.vel_i_limit_mps2, g.vel_i_limit_mps2)
        ax, ay, az = (self._vel_p * vel_err + self._vel_integral).tolist()
        max_xy = STANDARD_GRAVITY_MPS2 * math.tan(g.max_tilt_rad)
        xy = math.hypot(ax, ay)
        if xy > max_xy:
            ax, ay = ax * max_xy / xy, ay * max_xy / xy
        az = min(az, 0.8 * STANDARD_GRAVITY_MPS2)  # never command free fall
        m = af.mass_kg
        fx, fy, fz = m * ax, m * ay, m * (az - STANDARD_GRAVITY_MPS2)
        fn = math.sqrt(fx * fx + fy * fy + fz * fz)
        zd = (-fx / fn, -fy / fn, -fz / fn)  # desired body z (down) axis
        r = pose.r_ned_from_frd
        thrust = max(0.0, -(fx * r[0, 2] + fy * r[1, 2] + fz * r[2, 2]))
        yaw = sp.yaw_rad if sp.yaw_rad is not None else frames.yaw_of_rotmat(r)
        xc = (math.cos(yaw), math.sin(yaw), 0.0)
        yd = _unit(_cross(zd, xc))
        xd = _cross(yd, zd)
        r_des = np.array([xd, yd, zd]).T
        att_err = 0.5 * vee(r_des.T @ r - r.T @ r_des)
        rate_sp = -self._att_p * att_err
        rate_sp[2] += sp.yaw_rate_radps
        torque = self._inertia * self._rate_p * (rate_sp - gyro_frd)
        thrusts = self._mix @ np.array([thrust, torque[0], torque[1], torque[2]])
        motors = np.clip(thrusts / af.max_thrust_per_motor_n, 0.0, 1.0)
        return ControlOutput(motors=motors, thrust_n=thrust, acc_sp_ned=np.array([ax, ay, az]))


def _cross(a: tuple[float, float, float], b: tuple[float, float, float]) -> tuple[float, float, float]:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _unit(v: tuple[float, float, float]) -> tuple[float, float, float]:
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    return (v[0] / n, v[1] / n, v[2] / n)
