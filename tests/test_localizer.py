"""The mission EKF on synthetic trajectories: accuracy, latency handling, consistency (NEES)."""
import math

import numpy as np
import pytest

from scipy.spatial.transform import Rotation

from mission.localizer import BEST_LOCALIZER, VioLocalizer

DT = 0.004
LATENCY_S = 0.1


def fly(seconds: float, seed: int, scale: float = 1.0, compensate_latency: bool = True, tilt_error_rad: float = 0.0,
        params=None):
    """Sinusoidal flight within +-2 m (as in front of the wall); IMU with noise and bias at
    250 Hz, tracker at 30 Hz, 0.1 s late; the attitude given to the localiser tilted by a wandering error of
    ``tilt_error_rad`` (as an attitude filter that takes accelerations for gravity is)."""
    rng = np.random.default_rng(seed)
    loc = VioLocalizer(params)
    amplitude, omega = np.array([1.5, 0.8, 0.5]), np.array([0.5, 0.7, 0.3])
    bias = np.array([0.05, -0.03, 0.02])
    loc.vision(0.0, np.zeros(3), 0.008, 0)
    loc.ekf.x[3:6] = amplitude * omega  # starts moving: v(0)
    queue, nees, errors = [], [], []
    for k in range(1, int(seconds / DT)):
        t = k * DT
        p = amplitude * np.sin(omega * t)
        a = -omega ** 2 * p
        tilt = tilt_error_rad * np.array([math.sin(0.4 * t), math.cos(0.3 * t), 0.0])
        given_attitude = Rotation.from_rotvec(-tilt).as_matrix()  # the truth is level: the given one is off by tilt
        loc.imu(t, a - np.array([0, 0, 9.80665]) + bias + rng.normal(0, 0.04, 3), given_attitude)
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


def test_the_tilt_states_take_the_attitudes_error_out_of_the_position():
    """A 1 deg tilt error wandering over seconds: 0.17 m/s^2 of false acceleration that the bias cannot follow.
    (Which of the two a slow error is, this level flight cannot tell: the position is the outcome.)"""
    _, plain, _ = fly(30.0, seed=5, tilt_error_rad=math.radians(1.0))
    _, with_tilt, _ = fly(30.0, seed=5, tilt_error_rad=math.radians(1.0), params=BEST_LOCALIZER)
    assert math.sqrt(np.mean(with_tilt ** 2)) < 0.2 * math.sqrt(np.mean(plain ** 2))  # 9 cm without


def test_without_a_tilt_error_the_tilt_states_keep_the_centimetre():
    _, with_tilt, _ = fly(30.0, seed=1, params=BEST_LOCALIZER)
    assert math.sqrt(np.mean(with_tilt ** 2)) < 0.01
