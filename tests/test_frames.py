import math

import numpy as np
import pytest

from dotpaint import frames

RNG = np.random.default_rng(3)


@pytest.mark.parametrize("gamma_deg", [-15, -10, 0, 10, 15, 170])
def test_wall_rho_round_trip(gamma_deg):
    delta = np.array([0.2, -1.1, 0.04])
    pts = RNG.normal(size=(20, 3))
    g = math.radians(gamma_deg)
    assert np.allclose(frames.rho_to_wall(frames.wall_to_rho(pts, delta, g), delta, g), pts)


def test_rho_origin_is_delta_and_axes_rotate_ccw():
    delta = np.array([0.3, -1.1, 0.0])
    g = math.radians(10)
    assert np.allclose(frames.rho_to_wall(np.zeros(3), delta, g), delta)
    # x_rho seen from R_w is rotated counter-clockwise by gamma.
    assert np.allclose(frames.rho_to_wall(np.array([1.0, 0, 0]), delta, g) - delta, [math.cos(g), math.sin(g), 0])


def test_ned_and_frd_round_trips_and_axes():
    v = RNG.normal(size=3)
    assert np.allclose(frames.ned_to_rho(frames.rho_to_ned(v)), v)
    assert np.allclose(frames.frd_to_flu(frames.flu_to_frd(v)), v)
    # forward stays forward, left (y_rho, toward the wall) is West, up is -Down.
    assert np.allclose(frames.rho_to_ned([1, 2, 3]), [1, -2, -3])


@pytest.mark.parametrize("psi_deg", [-170, -10, 0, 25, 90])
def test_yaw_conventions(psi_deg):
    psi = math.radians(psi_deg)
    yaw = frames.psi_to_ned_yaw(psi)
    assert yaw == pytest.approx(-psi)
    assert frames.ned_yaw_to_psi(yaw) == pytest.approx(psi)
    # The FRD/NED attitude of a drone yawed by psi in R_rho has MAVLink yaw -psi.
    r_ned = frames.flu_attitude_to_frd_ned(frames.rot_z(psi))
    assert frames.yaw_of_rotmat(r_ned) == pytest.approx(yaw)
    assert np.allclose(frames.frd_ned_attitude_to_flu(r_ned), frames.rot_z(psi))


def test_quaternion_round_trip():
    for _ in range(20):
        q = RNG.normal(size=4)
        q /= np.linalg.norm(q)
        q = q if q[0] >= 0 else -q
        assert np.allclose(frames.rotmat_to_quat_wxyz(frames.quat_wxyz_to_rotmat(q)), q, atol=1e-9)


def test_yaw_of_a_quaternion_is_the_yaw_of_its_matrix_to_the_last_bit():
    for _ in range(2000):
        q = RNG.normal(size=4) * RNG.uniform(0.5, 2.0)  # not normalised, as a message's may not be
        assert frames.yaw_of_quat_wxyz(q) == frames.yaw_of_rotmat(frames.quat_wxyz_to_rotmat(q))
        assert frames.yaw_of_quat_wxyz(list(q)) == frames.yaw_of_rotmat(frames.quat_wxyz_to_rotmat(list(q)))


def test_euler_of_pure_yaw():
    roll, pitch, yaw = frames.euler_zyx_of_rotmat(frames.rot_z(0.4))
    assert (roll, pitch) == pytest.approx((0.0, 0.0))
    assert yaw == pytest.approx(0.4)


def test_roll_and_pitch_of_a_body_at_rest_from_its_accelerometer():
    for _ in range(20):
        roll, pitch, yaw = RNG.uniform(-3.0, 3.0), RNG.uniform(-1.5, 1.5), RNG.uniform(-3.0, 3.0)
        r_ned_from_frd = frames.rotmat_of_euler_zyx(roll, pitch, yaw)
        f_frd = r_ned_from_frd.T @ np.array([0.0, 0.0, -frames.STANDARD_GRAVITY_MPS2])  # at rest
        assert frames.roll_pitch_of_specific_force_frd(tuple(f_frd)) == pytest.approx((roll, pitch), abs=1e-9)
