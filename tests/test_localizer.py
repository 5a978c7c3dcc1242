"""The mission EKF on synthetic trajectories: accuracy, latency handling, consistency (NEES)."""
import math

import numpy as np
import pytest

from mission.localizer import VioLocalizer

DT = 0.004
LATENCY_S = 0.1


def fly(seconds: float, seed: int, scale: float = 1.0, compensate_latency: bool = True):
    """Sinusoidal flight within +-2 m (as in front of the wall); IMU with noise and bias at
    250 Hz, tracker at 30 Hz, 0.1 s late."""
    rng = np.random.default_rng(seed)
    loc = VioLocalizer()
    amplitude, omega = np.array([1.5, 0.8, 0.5]), np.array([0.5, 0.7, 0.3])
    bias = np.array([0.05, -0.03, 0.02])
    loc.vision(0.0, np.zeros(3), 0.008, 0)
    loc.ekf.x[3:6] = amplitude * omega  # starts moving: v(0)
    queue, nees, errors = [], [], []
    for k in range(1, int(seconds / DT)):
        t = k * DT
        p = amplitude * np.sin(omega * t)
        a = -omega ** 2 * p
        loc.imu(t, a - np.array([0, 0, 9.80665]) + bias + rng.normal(0, 0.04, 3), np.eye(3))
        if k % 8 == 0:
            queue.append((t + LATENCY_S, t if compensate_latency else t + LATENCY_S,
                          scale * p + rng.normal(0, 0.008, 3)))
        while queue and queue[0][0] <= t:
            _, stamp, z = queue.pop(0)
            loc.vision(stamp, z, 0.008, 0)
        if t > 5.0 and k % 25 == 0:
            e = loc.position_ned - p
            errors.append(np.linalg.norm(e))
            nees.append(float(e @ np.linalg.solve(loc.ekf.P[0:3, 0:3], e)))
    return loc, np.array(errors), np.array(nees)


def test_tracks_position_and_learns_the_accelerometer_bias():
    loc, errors, _ = fly(30.0, seed=1)
    assert math.sqrt(np.mean(errors ** 2)) < 0.01
    assert loc.ekf.x[6:9] == pytest.approx([0.05, -0.03, 0.02], abs=0.02)


def test_rewinding_to_the_image_time_beats_ignoring_the_latency():
    _, with_rewind, _ = fly(20.0, seed=2)
    _, without, _ = fly(20.0, seed=2, compensate_latency=False)
    assert np.mean(with_rewind) < 0.5 * np.mean(without)


def test_position_covariance_is_consistent():
    """Normalised estimation error squared, averaged: chi-square with 3 dof has mean 3."""
    _, _, nees = fly(40.0, seed=3)
    assert 0.5 < np.mean(nees) < 6.0


def test_scale_error_is_estimated_from_the_motion():
    loc, errors, _ = fly(40.0, seed=4, scale=1.015)
    assert loc.scale == pytest.approx(1.015, abs=0.006)


def test_a_tracker_reset_starts_a_new_frame():
    loc = VioLocalizer()
    loc.vision(0.0, np.zeros(3), 0.01, 0)
    for k in range(1, 100):
        loc.imu(k * DT, np.array([0.0, 0.0, -9.80665]), np.eye(3))
    loc.vision(0.4, np.array([0.3, 0.0, 0.0]), 0.01, 1)  # reset_counter changed
    assert loc.position_ned == pytest.approx([0.3, 0.0, 0.0]) and loc.reset_counter == 1


def test_the_compiled_step_is_filterpys_predict_of_the_model():
    """``_propagate`` (compiled: the replay after each tracker pose re-predicts ~12 steps) against filterpy's
    own predict with the model written as F, B u and Q: p += v dt + a dt^2/2, v += a dt, a = R (f - b) + g."""
    from filterpy.kalman import ExtendedKalmanFilter

    from dotpaint.frames import GRAVITY_NED_MPS2, rotmat_of_euler_zyx
    from mission.localizer import _propagate
    rng = np.random.default_rng(5)
    noise = np.array([0.15 ** 2 / 2, 2e-4 ** 2, 1e-3 ** 2])
    for _ in range(200):
        dt = rng.uniform(0.002, 0.02)
        r = np.array(rotmat_of_euler_zyx(*rng.uniform(-1, 1, 3)), float)
        x, accel = rng.normal(0, 1, 10), rng.normal(0, 5, 3)
        a = rng.normal(0, 1, (10, 10))
        p = a @ a.T
        f, b, q = np.eye(10), np.zeros((10, 4)), np.zeros((10, 10))
        f[0:3, 3:6] = np.eye(3) * dt
        f[0:3, 6:9], f[3:6, 6:9] = -0.5 * dt * dt * r, -dt * r
        b[0:3, 0:3], b[3:6, 0:3] = 0.5 * dt * dt * r, dt * r
        b[0:3, 3], b[3:6, 3] = 0.5 * dt * dt * GRAVITY_NED_MPS2, dt * GRAVITY_NED_MPS2
        for i in range(3):
            q[i, i], q[i + 3, i + 3] = noise[0] * dt ** 4 / 4, noise[0] * dt * dt
            q[i, i + 3] = q[i + 3, i] = noise[0] * dt ** 3 / 2
            q[i + 6, i + 6] = noise[1] * dt
        q[9, 9] = noise[2] * dt
        ekf = ExtendedKalmanFilter(dim_x=10, dim_z=3, dim_u=4)
        ekf.x, ekf.P, ekf.F, ekf.B, ekf.Q = x.copy(), p.copy(), f, b, q
        ekf.predict(u=np.append(accel, 1.0))
        x_before, p_before = x.copy(), p.copy()
        x_new, p_new = _propagate(x, p, dt, accel, r, noise)
        assert np.allclose(x_new, ekf.x, rtol=1e-12, atol=1e-12) and np.allclose(p_new, ekf.P, rtol=1e-12, atol=1e-12)
        assert np.array_equal(x, x_before) and np.array_equal(p, p_before)  # new arrays: the history keeps the old
