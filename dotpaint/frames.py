"""The one owner of frame conventions.  Every conversion goes through here.

Frames (all right-handed):

* ``R_w`` wall frame: x along the wall, y the wall normal pointing *into* the
  wall, z up.  A flat wall's surface is the plane y = 0.  Paint dots are
  defined here.  The simulator's world frame is R_w.
* ``R_rho`` odometry frame: the drone's pose before take-off (x forward =
  camera axis, y left = painting side, z up).  R_w -> R_rho is the
  translation ``delta = O_w O_rho`` (expressed in R_w) and the rotation
  R(gamma) about z:  ``P_w = R(gamma) P_rho + delta``  (paper eq. 1).
* body frame FLU: x_b camera axis, y_b painting pad, z_b up.  Yaw psi is the
  counter-clockwise angle of x_b from x_rho about z.
* MAVLink LOCAL_NED: the autopilot's local frame.  North is x_rho, East is
  -y_rho, Down is -z_rho (NED is the FRD image of R_rho).  MAVLink yaw is
  clockwise about Down, so ``yaw_ned = -psi``.
* body FRD (MAVLink IMU and attitude): forward = x_b, right = -y_b,
  down = -z_b.
"""
from __future__ import annotations

import math

import numpy as np

STANDARD_GRAVITY_MPS2 = 9.80665  # g_n (ISO 80000-3); every module's gravity
GRAVITY_NED_MPS2 = np.array([0.0, 0.0, STANDARD_GRAVITY_MPS2])  # gravity's acceleration in NED (down)

# d: the operator is told to place the drone this far in front of O_w (the paper's delta = [0, -d, 0] with no error)
NOMINAL_DISTANCE_M = 1.1

# Diagonal flip between a z-up frame and its z-down image (FLU <-> FRD,
# R_rho <-> NED).  It is its own inverse.
FLIP_YZ = np.diag([1.0, -1.0, -1.0])
_FLIP_YZ_SIGNS = np.array([1.0, -1.0, -1.0])  # the same flip, elementwise (a vector op, not a matrix product)


def rot_z(angle_rad: float) -> np.ndarray:
    """3x3 rotation by ``angle_rad`` counter-clockwise about z."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def wrap_angle_rad(angle_rad: float) -> float:
    """Angle folded into [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def rho_to_wall(p_rho: np.ndarray, delta_w: np.ndarray, gamma_rad: float) -> np.ndarray:
    """P_w = R(gamma) P_rho + delta (points as rows or a single 3-vector)."""
    return np.asarray(p_rho, float) @ rot_z(gamma_rad).T + np.asarray(delta_w, float)


def wall_to_rho(p_w: np.ndarray, delta_w: np.ndarray, gamma_rad: float) -> np.ndarray:
    """P_rho = R(gamma)^T (P_w - delta)  (paper eqs. 1 and 2)."""
    return (np.asarray(p_w, float) - np.asarray(delta_w, float)) @ rot_z(gamma_rad)


def rho_to_ned(v_rho: np.ndarray) -> np.ndarray:
    """A position or velocity from R_rho to MAVLink LOCAL_NED."""
    return np.multiply(v_rho, _FLIP_YZ_SIGNS)


def ned_to_rho(v_ned: np.ndarray) -> np.ndarray:
    """A position or velocity from MAVLink LOCAL_NED to R_rho."""
    return np.multiply(v_ned, _FLIP_YZ_SIGNS)


def flu_to_frd(v_flu: np.ndarray) -> np.ndarray:
    """A body vector (accel, gyro, force) from FLU to FRD; also the inverse."""
    return np.multiply(v_flu, _FLIP_YZ_SIGNS)


frd_to_flu = flu_to_frd


def psi_to_ned_yaw(psi_rad: float) -> float:
    """Yaw in R_rho (ccw about up) to MAVLink yaw (cw about down)."""
    return wrap_angle_rad(-psi_rad)


ned_yaw_to_psi = psi_to_ned_yaw


def rotmat_to_quat_wxyz(r: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a proper rotation matrix."""
    m = np.asarray(r, float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2.0
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2.0
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2.0
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    quat = np.array(q)
    return quat if quat[0] >= 0.0 else -quat


def quat_wxyz_to_rotmat(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a quaternion (w, x, y, z); normalised first."""
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def yaw_of_quat_wxyz(q: np.ndarray) -> float:
    """:func:`yaw_of_rotmat` of :func:`quat_wxyz_to_rotmat` without the matrix: the same operations on the same
    normalised components, so the same float (it runs for every ODOMETRY, 50 times a simulated second)."""
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return math.atan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z))


def flu_attitude_to_frd_ned(r_rho_from_flu: np.ndarray) -> np.ndarray:
    """Body-FLU-to-R_rho rotation -> body-FRD-to-NED rotation (MAVLink attitude)."""
    return FLIP_YZ @ np.asarray(r_rho_from_flu, float) @ FLIP_YZ


frd_ned_attitude_to_flu = flu_attitude_to_frd_ned


def ned_from_wall(gamma_rad: float) -> np.ndarray:
    """The rotation of R_w vectors into LOCAL_NED (R_rho turned by gamma): ``v_ned = A @ v_w``.

    With it a pose in R_w becomes LOCAL_NED in one product each (the
    simulator does this at 250 Hz): position ``A @ (p_w - O_rho)``, velocity
    ``A @ v_w``, attitude ``A @ r_w_from_flu`` with its y and z columns flipped (body FLU to FRD).
    """
    return FLIP_YZ @ rot_z(gamma_rad).T


def quat_wxyz_of_yaw(yaw_rad: float) -> list[float]:
    """The attitude quaternion of a pure heading (level)."""
    return [math.cos(yaw_rad / 2.0), 0.0, 0.0, math.sin(yaw_rad / 2.0)]


def yaw_of_rotmat(r: np.ndarray) -> float:
    """Heading of a rotation matrix (an array or rows of floats): angle of its x axis about the frame's z."""
    return math.atan2(r[1][0], r[0][0])


def euler_zyx_of_rotmat(r: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in radians, aerospace ZYX order (an array or rows of floats)."""
    pitch = -math.asin(max(-1.0, min(1.0, r[2][0])))
    roll = math.atan2(r[2][1], r[2][2])
    yaw = yaw_of_rotmat(r)
    return roll, pitch, yaw


def roll_pitch_of_specific_force_frd(f_frd: tuple[float, float, float]) -> tuple[float, float]:
    """(roll, pitch) in radians of a body at rest, from its accelerometer (FRD): at rest the specific
    force is R^T (0, 0, -g), i.e. (g sin(pitch), -g sin(roll) cos(pitch), -g cos(roll) cos(pitch))."""
    fx, fy, fz = f_frd
    return math.atan2(-fy, -fz), math.atan2(fx, math.hypot(fy, fz))


def rotmat_of_euler_zyx(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """The rotation of (roll, pitch, yaw), aerospace ZYX order: the inverse of :func:`euler_zyx_of_rotmat`."""
    cr, sr, cp, sp, cy, sy = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


# A flat-earth geodetic reference for missions in global frames: the vehicle
# has no GNSS, so, as PX4 SITL does, latitude/longitude are the local NED
# position seen from a fixed home (PX4 SITL's default, Zurich).
EARTH_RADIUS_M = 6371000.0
DEFAULT_HOME_LAT_DEG = 47.397742
DEFAULT_HOME_LON_DEG = 8.545594
DEFAULT_HOME_ALT_M = 488.0


def ned_to_global(ned_m, lat0_deg: float = DEFAULT_HOME_LAT_DEG, lon0_deg: float = DEFAULT_HOME_LON_DEG,
                  alt0_m: float = DEFAULT_HOME_ALT_M) -> tuple[float, float, float]:
    """(lat_deg, lon_deg, alt_m AMSL) of a local NED position (equirectangular)."""
    north, east, down = (float(v) for v in ned_m)
    lat = lat0_deg + math.degrees(north / EARTH_RADIUS_M)
    lon = lon0_deg + math.degrees(east / (EARTH_RADIUS_M * math.cos(math.radians(lat0_deg))))
    return lat, lon, alt0_m - down


def global_to_ned(lat_deg: float, lon_deg: float, alt_m: float, lat0_deg: float = DEFAULT_HOME_LAT_DEG,
                  lon0_deg: float = DEFAULT_HOME_LON_DEG, alt0_m: float = DEFAULT_HOME_ALT_M) -> np.ndarray:
    """Inverse of :func:`ned_to_global`."""
    north = math.radians(lat_deg - lat0_deg) * EARTH_RADIUS_M
    east = math.radians(lon_deg - lon0_deg) * EARTH_RADIUS_M * math.cos(math.radians(lat0_deg))
    return np.array([north, east, alt0_m - alt_m])
