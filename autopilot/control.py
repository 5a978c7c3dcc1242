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

GRAVITY_MPS2 = 9.80665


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

    def reset(self) -> None:
        self._vel_integral[:] = 0.0

    def velocity_command(self, sp: Setpoint, pose: PoseSample) -> np.ndarray:
        g = self.gains
        vel = np.zeros(3) if sp.velocity_ned_mps is None else np.array(sp.velocity_ned_mps, float)
        if sp.position_ned_m is not None:
            vel = vel + np.array(g.pos_p) * (sp.position_ned_m - pose.position_ned_m)
        xy = math.hypot(vel[0], vel[1])
        if xy > g.max_vel_xy_mps:
            vel[:2] *= g.max_vel_xy_mps / xy
        vel[2] = min(max(vel[2], -g.max_vel_up_mps), g.max_vel_down_mps)
        return vel

    def update(self, dt_s: float, sp: Setpoint, pose: PoseSample, gyro_frd: np.ndarray) -> ControlOutput:
        g, af = self.gains, self.airframe
        vel_sp = self.velocity_command(sp, pose)
        vel_err = vel_sp - pose.velocity_ned_mps
        self._vel_integral = np.clip(self._vel_integral + np.array(g.vel_i) * vel_err * dt_s,
                                     -g.vel_i_limit_mps2, g.vel_i_limit_mps2)
        acc_sp = np.array(g.vel_p) * vel_err + self._vel_integral
        max_xy = GRAVITY_MPS2 * math.tan(g.max_tilt_rad)
        xy = math.hypot(acc_sp[0], acc_sp[1])
        if xy > max_xy:
            acc_sp[:2] *= max_xy / xy
        acc_sp[2] = min(acc_sp[2], 0.8 * GRAVITY_MPS2)  # never command free fall
        force = af.mass_kg * (acc_sp - np.array([0.0, 0.0, GRAVITY_MPS2]))
        z_des = -force / np.linalg.norm(force)
        r = pose.r_ned_from_frd
        thrust = max(0.0, float(-force @ r[:, 2]))
        yaw = sp.yaw_rad if sp.yaw_rad is not None else math.atan2(r[1, 0], r[0, 0])
        x_c = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        y_des = np.cross(z_des, x_c)
        y_des /= np.linalg.norm(y_des)
        x_des = np.cross(y_des, z_des)
        r_des = np.column_stack([x_des, y_des, z_des])
        att_err = 0.5 * vee(r_des.T @ r - r.T @ r_des)
        rate_sp = -np.array(g.att_p) * att_err
        rate_sp[2] += sp.yaw_rate_radps
        torque = self._inertia * np.array(g.rate_p) * (rate_sp - gyro_frd)
        thrusts = self._mix @ np.array([thrust, *torque])
        motors = np.clip(thrusts / af.max_thrust_per_motor_n, 0.0, 1.0)
        return ControlOutput(motors=motors, thrust_n=thrust, acc_sp_ned=acc_sp)
