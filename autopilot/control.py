"""Cascaded multicopter control: position -> velocity -> attitude -> rate -> mixer.

All in NED / body FRD like PX4.  The structure (P position loop, PID
velocity loop producing an acceleration, thrust-vector attitude with a
geometric error, P rate loop, quad-X mixer) is PX4's mc_pos_control /
mc_att_control / mc_rate_control reduced to what a small quad needs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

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

    The cascade runs at 250 Hz on 3-vectors: it is written in plain float
    arithmetic, which costs a tenth of the same steps as small numpy arrays.
    """

    def __init__(self, airframe: AirframeParams, gains: ControlGains | None = None):
        self.airframe = airframe
        self.gains = gains or ControlGains()
        self._mix = np.linalg.inv(quad_x_allocation(airframe)).tolist()
        self._inertia = tuple(float(v) for v in airframe.inertia_kgm2)
        self._vel_integral = (0.0, 0.0, 0.0)
        self.set_gains(self.gains)

    def set_gains(self, gains: ControlGains) -> None:
        self.gains = gains
        self._rate_torque_p = tuple(i * p for i, p in zip(self._inertia, gains.rate_p))

    def reset(self) -> None:
        self._vel_integral = (0.0, 0.0, 0.0)

    def velocity_command(self, sp: Setpoint, pose: PoseSample) -> Vec3:
        g = self.gains
        vx, vy, vz = (0.0, 0.0, 0.0) if sp.velocity_ned_mps is None else map(float, sp.velocity_ned_mps)
        if sp.position_ned_m is not None:
            (kx, ky, kz), (x, y, z) = g.pos_p, pose.position_ned_m.tolist()
            px, py, pz = map(float, sp.position_ned_m)
            vx, vy, vz = vx + kx * (px - x), vy + ky * (py - y), vz + kz * (pz - z)
        xy = math.hypot(vx, vy)
        if xy > g.max_vel_xy_mps:
            scale = g.max_vel_xy_mps / xy
            vx, vy = vx * scale, vy * scale
        return vx, vy, min(max(vz, -g.max_vel_up_mps), g.max_vel_down_mps)

    def update(self, dt_s: float, sp: Setpoint, pose: PoseSample, gyro_frd: np.ndarray) -> ControlOutput:
        g, af = self.gains, self.airframe
        sx, sy, sz = self.velocity_command(sp, pose)
        vx, vy, vz = pose.velocity_ned_mps.tolist()
        ex, ey, ez = sx - vx, sy - vy, sz - vz
        lim = g.vel_i_limit_mps2
        (kix, kiy, kiz), (ix, iy, iz) = g.vel_i, self._vel_integral
        ix = min(max(ix + kix * ex * dt_s, -lim), lim)
        iy = min(max(iy + kiy * ey * dt_s, -lim), lim)
        iz = min(max(iz + kiz * ez * dt_s, -lim), lim)
        self._vel_integral = (ix, iy, iz)
        kpx, kpy, kpz = g.vel_p
        ax, ay, az = kpx * ex + ix, kpy * ey + iy, kpz * ez + iz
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
        yaw = sp.yaw_rad if sp.yaw_rad is not None else frames.yaw_of_rotmat(r)
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = r.tolist()
        thrust = max(0.0, -(fx * r02 + fy * r12 + fz * r22))
        xc = (math.cos(yaw), math.sin(yaw), 0.0)
        yd = _unit(_cross(zd, xc))
        xd = _cross(yd, zd)
        # att_err = vee(R_des^T R - R^T R_des) / 2, with e_ij = (column i of R_des) . (column j of R)
        e01 = xd[0] * r01 + xd[1] * r11 + xd[2] * r21
        e02 = xd[0] * r02 + xd[1] * r12 + xd[2] * r22
        e10 = yd[0] * r00 + yd[1] * r10 + yd[2] * r20
        e12 = yd[0] * r02 + yd[1] * r12 + yd[2] * r22
        e20 = zd[0] * r00 + zd[1] * r10 + zd[2] * r20
        e21 = zd[0] * r01 + zd[1] * r11 + zd[2] * r21
        kax, kay, kaz = g.att_p
        rate_x, rate_y = -kax * (0.5 * (e21 - e12)), -kay * (0.5 * (e02 - e20))
        rate_z = -kaz * (0.5 * (e10 - e01)) + sp.yaw_rate_radps
        wx, wy, wz = gyro_frd.tolist()
        kx, ky, kz = self._rate_torque_p
        tx, ty, tz = kx * (rate_x - wx), ky * (rate_y - wy), kz * (rate_z - wz)
        full = af.max_thrust_per_motor_n
        motors = tuple([min(max((a * thrust + b * tx + c * ty + d * tz) / full, 0.0), 1.0)
                        for a, b, c, d in self._mix])
        return ControlOutput(motors=motors, thrust_n=thrust, acc_sp_ned=(ax, ay, az))


def _cross(a: tuple[float, float, float], b: tuple[float, float, float]) -> tuple[float, float, float]:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _unit(v: tuple[float, float, float]) -> tuple[float, float, float]:
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    return (v[0] / n, v[1] / n, v[2] / n)
