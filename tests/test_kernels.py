"""Every compiled kernel held to a plain-numpy reference written here from its equations (matrix products,
scipy's matrix exponential, filterpy's predict), on seeded random inputs that reach each branch: the kernels
are written in scalar loops for speed, and those loops are where a sign or an index slips."""
from __future__ import annotations

import math

import numpy as np
import pytest
from filterpy.kalman import predict
from numpy.testing import assert_allclose
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from autopilot.control import CascadeGains, ControlGains, _cascade, quad_x_allocation
from autopilot.airframe import NOMINAL_AIRFRAME
from autopilot.vision_source import AttitudeFilterGains, _attitude_step
from dotpaint.frames import GRAVITY_NED_MPS2, STANDARD_GRAVITY_MPS2
from dotpaint.wall import WallGeometry
from mission.localizer import ProcessNoise, _propagate, _propagate_all
from sim_bridge.disturbances import (NO_GUSTS, ROTOR_RADIUS_M, DrydenScales, DrydenTurbulence, PeriodConstants,
                                     WallDistance, _dryden_step, _period_forces, _thrust_factors, _wall_distance, _wall_force,
                                     ground_effect_factor, wall_suction_n)
from sim_bridge.sensors import with_errors
from sim_bridge.vehicle import _imu_frd, _pose_ned

CASES = 200
TOLERANCE = dict(rtol=1e-11, atol=1e-12)
FLU_TO_FRD = np.array([1.0, -1.0, -1.0])


@pytest.fixture
def rng():
    return np.random.default_rng(20261222)


def rotations(rng, n):
    return Rotation.random(n, random_state=rng).as_matrix()


def skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def vee(m):
    return np.array([m[2, 1], m[0, 2], m[1, 0]])


# -- the autopilot's cascade and attitude filter ----------------------------------------------------------------

def cascade_reference(dt_s, sp_position, sp_velocity, yaw, yaw_rate, position, velocity, r, gyro, g: CascadeGains,
                      integral, mix, mass_kg, full_thrust_n):
    """P position, PID velocity, thrust vector, geometric attitude error vee(R_d^T R - R^T R_d) / 2, P rate, mix."""
    gains = np.array(g)
    pos_p, vel_p, vel_i, att_p, rate_p = (gains[3 * k:3 * k + 3] for k in range(5))
    v_sp = sp_velocity + (0.0 if np.isnan(sp_position[0]) else pos_p * (sp_position - position))
    if np.hypot(*v_sp[:2]) > g.max_vel_xy_mps:
        v_sp[:2] *= g.max_vel_xy_mps / np.hypot(*v_sp[:2])
    v_sp[2] = np.clip(v_sp[2], -g.max_vel_up_mps, g.max_vel_down_mps)
    error = v_sp - velocity
    integral[:] = np.clip(integral + vel_i * error * dt_s, -g.vel_i_limit_mps2, g.vel_i_limit_mps2)
    acc = vel_p * error + integral
    max_xy = STANDARD_GRAVITY_MPS2 * math.tan(g.max_tilt_rad)
    if np.hypot(*acc[:2]) > max_xy:
        acc[:2] *= max_xy / np.hypot(*acc[:2])
    acc[2] = min(acc[2], 0.8 * STANDARD_GRAVITY_MPS2)
    force = mass_kg * (acc - np.array([0.0, 0.0, STANDARD_GRAVITY_MPS2]))
    z_d = -force / np.linalg.norm(force)
    thrust = max(0.0, -force @ r[:, 2])
    y_d = np.cross(z_d, [math.cos(yaw), math.sin(yaw), 0.0])
    y_d /= np.linalg.norm(y_d)
    r_d = np.column_stack([np.cross(y_d, z_d), y_d, z_d])
    rate_sp = -att_p * vee(r_d.T @ r - r.T @ r_d) / 2.0 + np.array([0.0, 0.0, yaw_rate])
    torque = rate_p * (rate_sp - gyro)
    motors = np.clip(mix @ np.concatenate([[thrust], torque]) / full_thrust_n, 0.0, 1.0)
    return (*motors, thrust, *acc)


def test_the_cascade_is_its_equations(rng):
    airframe = NOMINAL_AIRFRAME
    mix = np.ascontiguousarray(np.linalg.inv(quad_x_allocation(airframe)))
    gains = CascadeGains.of(ControlGains(), tuple(airframe.inertia_kgm2))
    for k, r in enumerate(rotations(rng, CASES)):
        scale = 10.0 ** rng.uniform(-2, 1)  # small errors and saturating ones
        sp_position = np.full(3, np.nan) if k % 4 == 0 else rng.normal(0, scale, 3)
        args = (0.004, sp_position, rng.normal(0, 0.5, 3), rng.uniform(-math.pi, math.pi), rng.normal(0, 0.3),
                rng.normal(0, 1, 3), rng.normal(0, scale, 3), r, rng.normal(0, 0.5, 3), gains)
        integral = rng.normal(0, 2.0, 3)
        expected_integral = integral.copy()
        got = _cascade(*args, integral, mix, airframe.mass_kg, airframe.max_thrust_per_motor_n)
        expected = cascade_reference(*args, expected_integral, mix, airframe.mass_kg, airframe.max_thrust_per_motor_n)
        assert_allclose(got, expected, **TOLERANCE)
        assert_allclose(integral, expected_integral, **TOLERANCE)


def attitude_reference(r, gyro_bias, gyro, accel, dt, yaw_rate, gains: AttitudeFilterGains):
    """Mahony's filter: the tilt error u x (R^T (0, 0, -1)) corrects the rate and the bias while |f| reads g; the
    yaw rate is about the world's down axis seen in the body; R exp([w dt]x) (scipy's expm)."""
    w = gyro - gyro_bias
    if abs(np.linalg.norm(accel) - STANDARD_GRAVITY_MPS2) < gains.gravity_gate_mps2:
        error = np.cross(accel / np.linalg.norm(accel), -r[2, :])
        w = w + gains.tilt_p_radps * error
        gyro_bias[:] = gyro_bias - gains.gyro_bias_i * error * dt
    w = w + yaw_rate * r[2, :]
    return r @ expm(skew(w * dt))


def test_the_attitude_filter_is_mahony_s(rng):
    gains = AttitudeFilterGains(0.3, 0.05, 0.1)
    for k, r in enumerate(rotations(rng, CASES)):
        up = -r[2, :]  # the specific force at rest, in the body: near g half the time (the gate), else not
        accel = (STANDARD_GRAVITY_MPS2 + rng.normal(0, 0.05 if k % 2 else 2.0)) * (up + rng.normal(0, 0.05, 3))
        gyro = rng.normal(0, 1.0, 3) * (1e-9 if k % 7 == 0 else 1.0)
        bias = rng.normal(0, 0.01, 3)
        yaw_rate = 0.0 if k % 3 == 0 else rng.normal(0, 0.5)
        expected_bias = bias.copy()
        expected = attitude_reference(r, expected_bias, gyro, accel, 0.004, yaw_rate, gains)
        assert_allclose(_attitude_step(r, bias, gyro, accel, 0.004, yaw_rate, gains), expected, **TOLERANCE)
        assert_allclose(bias, expected_bias, **TOLERANCE)


# -- the simulator's rough world, IMU and pose ------------------------------------------------------------------

def test_the_dryden_step_is_its_state_space_filters(rng):
    turbulence = DrydenTurbulence(DrydenScales.low_altitude(1.5, 0.8), 1.0, 0.004, rng)
    f, g, c = turbulence.matrices
    x = turbulence.state.copy()
    for n in rng.normal(size=(CASES, DrydenTurbulence.NOISE_WIDTH)):
        gust = _dryden_step(turbulence.state, turbulence.filters, n)
        x = f @ x + g @ n
        assert_allclose(turbulence.state, x, **TOLERANCE)
        assert_allclose(gust, c @ x, **TOLERANCE)


def test_ground_effect_and_wall_suction_are_their_formulas(rng):
    for z, d, thrust in zip(rng.uniform(0.0, 2.0, CASES), rng.uniform(0.0, 1.0, CASES), rng.uniform(0, 5, CASES)):
        z_used = max(z, 0.5 * ROTOR_RADIUS_M)
        assert ground_effect_factor(z) == pytest.approx(1.0 / (1.0 - (ROTOR_RADIUS_M / (4.0 * z_used)) ** 2),
                                                        rel=1e-12)
        assert wall_suction_n(d, thrust, 0.3) == pytest.approx(0.3 * thrust * (ROTOR_RADIUS_M / max(d, ROTOR_RADIUS_M))
                                                               ** 2, rel=1e-12)


def wall_distance_reference(wall: WallGeometry, x_m, y_m):
    """The segment whose x-range holds x (the first below its left end, the last beyond its right), and the
    distance to its line along its normal."""
    vertices = wall.vertices_xy()
    k = min(int(np.searchsorted(vertices[1:-1, 0], x_m, side="left")), len(wall.segments) - 1)
    normal = wall.segments[k].normal[:2]
    return float((vertices[k] - [x_m, y_m]) @ normal), *normal


def test_the_wall_distance_is_the_segment_s_normal_distance(rng):
    wall = WallGeometry.from_lists([1.5, 2.0, 1.0], [-10.0, 5.0, 12.0])
    segments = WallDistance(wall).segments
    for x, y in zip(rng.uniform(-3, 3, CASES), rng.uniform(0, 2, CASES)):
        assert_allclose(_wall_distance(segments, x, y), wall_distance_reference(wall, x, y), **TOLERANCE)


def suction_reference(wall: WallGeometry, position_w, thrust_n, constants: PeriodConstants):
    """Each rotor pair (half the thrust), ``arm`` nearer and farther than the centre, drawn toward the wall in
    front of it by c (R / d)^2 of its thrust (d no less than R); nothing behind the wall."""
    d, *normal = wall_distance_reference(wall, *position_w[:2])
    if d <= 0:
        return np.zeros(2)
    pairs = sum(constants.wall_suction_coefficient * thrust_n / 2 * (ROTOR_RADIUS_M / max(e, ROTOR_RADIUS_M)) ** 2
                for e in (d - constants.arm_length_m, d + constants.arm_length_m))
    return pairs * np.array(normal)


def thrust_factors_reference(motor_coefficients, ripple, height_m, constants: PeriodConstants):
    ground = ground_effect_factor(height_m) if constants.ground_effect else 1.0
    return motor_coefficients * ground * (1.0 + constants.ripple_sigma * ripple)


@pytest.mark.parametrize("gusty", [True, False])
def test_the_period_s_forces_are_their_models(rng, gusty):
    """The body force in R_w: the wall's suction and the rotor drag on the air-relative velocity (the gust
    advanced one period); each motor's gain: full thrust times its factor."""
    wall = WallGeometry.from_lists([2.0, 2.0], [-8.0, 8.0])
    segments = WallDistance(wall).segments
    coefficients = 1.0 + 0.02 * rng.normal(size=4)
    for k in range(CASES):
        turbulence = DrydenTurbulence(DrydenScales.low_altitude(1.5, 0.8), 1.0, 0.004, rng) if gusty else None
        constants = PeriodConstants(bool(k % 2), 0.01, 0.3 * rng.uniform(0, 2), 0.1)
        row = rng.normal(size=(DrydenTurbulence.NOISE_WIDTH if gusty else 0) + 4)
        position, velocity = rng.uniform([-2, -1.2, 0.0], [2, 0.0, 2.5]), rng.normal(0, 1, 3)
        motor_forces = rng.uniform(0, 2, 4)
        wind = np.zeros(3)
        if turbulence is not None:
            f, g, c = turbulence.matrices
            wind = c @ (f @ turbulence.state + g @ row[:DrydenTurbulence.NOISE_WIDTH])
        suction = suction_reference(wall, position, motor_forces.sum(), constants)
        factors = thrust_factors_reference(coefficients, row[-4:], position[2], constants)
        force, gain = np.empty(3), np.empty(4)
        state, filters = (turbulence.state, turbulence.filters) if turbulence is not None else (np.zeros(0), NO_GUSTS)
        _period_forces(row, gusty, state, filters, position, velocity, motor_forces, segments, constants,
                       coefficients, 0.25, 3.0, force, gain)
        assert_allclose(force, np.append(suction, 0.0) - 0.25 * (velocity - wind), **TOLERANCE)
        assert_allclose(gain, 3.0 * factors, **TOLERANCE)
        assert_allclose(_wall_force(segments, position[0], position[1], motor_forces.sum(), constants), suction,
                        **TOLERANCE)
        alone = np.empty(4)
        _thrust_factors(coefficients, row[-4:], position[2], constants, 1.0, alone)
        assert_allclose(alone, factors, **TOLERANCE)


def test_the_imu_reading_is_the_mean_plus_its_errors_in_frd(rng):
    for _ in range(CASES):
        total, samples = rng.normal(0, 10, 6), float(rng.integers(1, 5))
        bias, sigma, noise = rng.normal(0, 0.1, 6), rng.uniform(0, 0.1, 6), rng.normal(size=6)
        expected = (total / samples + bias + sigma * noise)
        measured = np.empty(6)
        with_errors(total, samples, bias, sigma, noise, measured)
        assert_allclose(measured, expected, **TOLERANCE)
        _imu_frd(total, samples, bias, sigma, noise, FLU_TO_FRD, measured)
        assert_allclose(measured, expected * np.tile(FLU_TO_FRD, 2), **TOLERANCE)


def test_the_true_pose_is_the_wall_frame_s_image_in_ned(rng):
    for a, r_w_flu in zip(rotations(rng, CASES), rotations(rng, CASES)):
        position_w, origin_w, velocity_w = rng.normal(0, 2, 3), rng.normal(0, 2, 3), rng.normal(0, 1, 3)
        position, velocity, r = np.empty(3), np.empty(3), np.empty((3, 3))
        _pose_ned(a, position_w, origin_w, velocity_w, r_w_flu, FLU_TO_FRD, position, velocity, r)
        assert_allclose(position, a @ (position_w - origin_w), **TOLERANCE)
        assert_allclose(velocity, a @ velocity_w, **TOLERANCE)
        assert_allclose(r, a @ r_w_flu @ np.diag(FLU_TO_FRD), **TOLERANCE)


# -- the mission computer's EKF prediction ----------------------------------------------------------------------

def propagate_reference(x, p, dt, accel, r, noise: ProcessNoise):
    """filterpy's predict: x' = F x + B u with u = R f + g (the bias enters through F), P' = F P F^T + Q."""
    f, b = np.eye(10), np.zeros((10, 3))
    f[0:3, 3:6] = dt * np.eye(3)
    f[0:3, 6:9], f[3:6, 6:9] = -dt * dt / 2 * r, -dt * r
    b[0:3], b[3:6] = dt * dt / 2 * np.eye(3), dt * np.eye(3)
    q = np.zeros((10, 10))
    q[0:3, 0:3] = noise.accel_var_per_step * dt ** 4 / 4 * np.eye(3)
    q[0:3, 3:6] = q[3:6, 0:3] = noise.accel_var_per_step * dt ** 3 / 2 * np.eye(3)
    q[3:6, 3:6] = noise.accel_var_per_step * dt ** 2 * np.eye(3)
    q[6:9, 6:9] = noise.bias_walk_var_per_s * dt * np.eye(3)
    q[9, 9] = noise.scale_walk_var_per_s * dt
    return predict(x, p, F=f, Q=q, u=r @ accel + GRAVITY_NED_MPS2, B=b)


def test_the_ekf_prediction_is_filterpy_s(rng):
    noise = ProcessNoise(0.01, 4e-8, 1e-6, 0.0)
    for r in rotations(rng, CASES):
        x = np.concatenate([rng.normal(0, 2, 6), rng.normal(0, 0.1, 3), [1.0 + rng.normal(0, 0.01)]])
        root = rng.normal(size=(10, 10))
        p = root @ root.T
        dt, accel = rng.uniform(0.002, 0.02), rng.normal([0, 0, -STANDARD_GRAVITY_MPS2], 2.0)
        expected_x, expected_p = propagate_reference(x, p, dt, accel, r, noise)
        x_before, p_before = x.copy(), p.copy()
        got_x, got_p = _propagate(x, p, dt, accel, r, noise)
        assert_allclose(got_x, expected_x, **TOLERANCE)
        assert_allclose(got_p, expected_p, **TOLERANCE)
        assert np.array_equal(x, x_before) and np.array_equal(p, p_before)  # new arrays: the history keeps the old


def propagate_with_tilt_reference(x, p, dt, accel, r, noise: ProcessNoise):
    """The twelve states (``best``'s): a = (I + [d]x) R (f - b) + g with d = (dN, dE, 0); F its Jacobian (the
    bias's to first order in d, -R), Q the ten states' and the tilt's random walk."""
    u = r @ (accel - x[6:9])
    a = u + np.cross([x[10], x[11], 0.0], u) + GRAVITY_NED_MPS2
    x_new = x.copy()
    x_new[0:3] += dt * x[3:6] + dt * dt / 2 * a
    x_new[3:6] += dt * a
    f = np.eye(12)
    f[0:3, 3:6] = dt * np.eye(3)
    f[0:3, 6:9], f[3:6, 6:9] = -dt * dt / 2 * r, -dt * r
    cross_u = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    f[0:3, 10:12], f[3:6, 10:12] = -dt * dt / 2 * cross_u[:, 0:2], -dt * cross_u[:, 0:2]  # d x u = -[u]x d
    q = np.zeros((12, 12))
    q[0:10, 0:10] = propagate_reference(x[0:10], np.zeros((10, 10)), dt, accel, r, noise)[1]
    q[10, 10] = q[11, 11] = noise.tilt_walk_var_per_s * dt
    return x_new, f @ p @ f.T + q


def test_the_ekf_prediction_with_the_tilt_states_is_its_model(rng):
    noise = ProcessNoise(0.01, 4e-8, 1e-6, 4e-6)
    for r in rotations(rng, CASES):
        x = np.concatenate([rng.normal(0, 2, 6), rng.normal(0, 0.1, 3), [1.0 + rng.normal(0, 0.01)],
                            rng.normal(0, 0.02, 2)])
        root = rng.normal(size=(12, 12))
        p = root @ root.T
        dt, accel = rng.uniform(0.002, 0.02), rng.normal([0, 0, -STANDARD_GRAVITY_MPS2], 2.0)
        expected_x, expected_p = propagate_with_tilt_reference(x, p, dt, accel, r, noise)
        got_x, got_p = _propagate(x, p, dt, accel, r, noise)
        assert_allclose(got_x, expected_x, **TOLERANCE)
        assert_allclose(got_p, expected_p, **TOLERANCE)


def test_the_replay_is_one_prediction_after_another(rng):
    noise = ProcessNoise(0.01, 4e-8, 0.0, 0.0)
    n = 12
    x, p = np.concatenate([rng.normal(0, 1, 9), [1.0]]), np.eye(10) * 0.01
    dts, accels, rs = rng.uniform(0.004, 0.01, n), rng.normal(0, 3, (n, 3)), rotations(rng, n)
    xs, ps = _propagate_all(x, p, dts, accels, rs, noise)
    for k in range(n):
        x, p = propagate_reference(x, p, dts[k], accels[k], rs[k], noise)
        assert_allclose(xs[k], x, **TOLERANCE)
        assert_allclose(ps[k], p, **TOLERANCE)
