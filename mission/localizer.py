"""The mission computer's EKF localiser (filterpy): IMU prediction, tracker updates.

State (tracker frame of the current sortie, LOCAL_FRD = the NED image of
R_rho): position p, velocity v, accelerometer bias b (body FRD), map scale s,
and (``tilt_walk_rad_per_sqrt_s`` > 0, used by ``best``) the tilt error d of the
autopilot's attitude, about north and east.

* predict at the IMU rate with the autopilot's attitude R:
  p += v dt + a dt^2/2, v += a dt, a = (I + [d]x) R (f - b) + g;
* update with each tracker pose z = s p + noise, *at the time its image was
  taken*: the filter rewinds to that instant in its history, updates, and
  re-predicts the IMU samples since (the tracker's ~0.1 s latency would
  otherwise lag every contact point by ~3 cm at the approach speed);
* a tracker re-initialisation (ODOMETRY.reset_counter) restarts p, v and s
  in the new frame; b and d are kept (they belong to the IMU and the autopilot).

Why the tilt states: an attitude filter that takes the accelerometer for gravity
(our autopilot's complementary filter, or any AHRS without the tracker) tilts by
a / g while the vehicle accelerates; in the EKF that tilt is a horizontal
acceleration error g d (0.17 m/s^2 per degree), which the tracker's positions see
within a second.  Without these states that error lands in the position
(``python -m mission.localizer_replay``: 1-2 cm).
"""
from __future__ import annotations

import collections
import math
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from dotpaint.choices import Estimator
from dotpaint.frames import GRAVITY_NED_MPS2

HISTORY_S = 0.6
IMU_PER_STEP = 2  # predict on pairs of IMU samples (averaged): half the cost, 8 ms steps at 250 Hz


@dataclass(frozen=True)
class LocalizerParams:
    accel_noise_mps2: float = 0.15  # IMU noise + unmodelled forces, per sample
    bias_walk_mps2: float = 2e-4
    scale_walk: float = 0.0  # one map per sortie: its scale is a constant
    initial_scale_sigma: float = 0.01
    initial_bias_sigma_mps2: float = 0.1
    tilt_walk_rad_per_sqrt_s: float = 0.0  # 0: no tilt states (the paper's localiser: the autopilot's attitude as is)
    initial_tilt_sigma_rad: float = 0.01

    @property
    def dim_x(self) -> int:
        return 12 if self.tilt_walk_rad_per_sqrt_s > 0 else 10


# ``best``'s.  The walk: the autopilot's 0.3-0.6 deg tilt error renewed by its filter's 0.3 /s gain every ~3 s is
# sqrt(2 x 0.005..0.01^2 / 3.3) = 0.004-0.008 rad per sqrt(s); replayed offline on a random s7 wall (best+vo, seed 1,
# ``python -m mission.localizer_replay``) the position error (x / y / z of R_rho) is 1.25 / 1.43 / 1.15 cm without
# the states and 0.60 / 0.55 / 0.62, 0.51 / 0.50 / 0.50 and 0.53 / 0.51 / 0.53 at 0.001, 0.002 and 0.004, the
# estimate's step-to-step jitter growing with the walk (x: 1.09 mm a 20 ms step without, 1.28, 1.51, 1.89).  Flown on the four
# random s7 walls (not the tables'), mean RMSE: 3.87 cm without, 3.82 / 3.80 / 3.81 at 0.001 / 0.002 / 0.004.
BEST_LOCALIZER = LocalizerParams(tilt_walk_rad_per_sqrt_s=0.002)


def localizer_params(estimator: Estimator) -> LocalizerParams:
    """``best`` estimates the autopilot's tilt error; the paper's localiser takes the attitude as it comes (its
    tum_ardrone took the AR.Drone's own)."""
    return BEST_LOCALIZER if estimator == Estimator.BEST else LocalizerParams()


class ProcessNoise(NamedTuple):
    """What :func:`_propagate` adds to the covariance, by name (a record numba passes by value)."""

    accel_var_per_step: float  # (m/s^2)^2: white acceleration noise of one (averaged) prediction step
    bias_walk_var_per_s: float  # (m/s^2)^2 per s: the accelerometer bias's random walk
    scale_walk_var_per_s: float  # per s: the map scale's random walk
    tilt_walk_var_per_s: float  # rad^2 per s: the attitude's tilt error's random walk (with the tilt states)

    @classmethod
    def of(cls, p: LocalizerParams) -> "ProcessNoise":
        return cls(p.accel_noise_mps2 ** 2 / IMU_PER_STEP, p.bias_walk_mps2 ** 2, p.scale_walk ** 2,
                   p.tilt_walk_rad_per_sqrt_s ** 2)


class VioLocalizer:
    def __init__(self, params: LocalizerParams | None = None):
        self.params = params or LocalizerParams()
        self.ekf = ExtendedKalmanFilter(dim_x=self.params.dim_x, dim_z=3, dim_u=4)
        self.reset_counter: int | None = None
        self.time_s: float | None = None
        self._history: collections.deque = collections.deque()
        self._pending: list[np.ndarray] = []
        self._noise = ProcessNoise.of(self.params)
        self._restart(keep_bias=False)

    # -- state ------------------------------------------------------------------
    @property
    def position_ned(self) -> np.ndarray:
        return self.ekf.x[0:3].copy()

    @property
    def velocity_ned(self) -> np.ndarray:
        return self.ekf.x[3:6].copy()

    @property
    def scale(self) -> float:
        return float(self.ekf.x[9])

    def position_sigma_m(self) -> float:
        return float(math.sqrt(np.trace(self.ekf.P[0:3, 0:3]) / 3.0))

    def _restart(self, keep_bias: bool) -> None:
        p = self.params
        kept = self.ekf.x[6:].copy() if keep_bias else np.zeros(p.dim_x - 6)  # the bias (and the tilt)
        kept[3] = 1.0  # the scale: a new map
        self.ekf.x = np.concatenate([np.zeros(6), kept])
        self.ekf.P = np.diag([1e-4] * 3 + [1e-4] * 3 + [p.initial_bias_sigma_mps2 ** 2] * 3 + [p.initial_scale_sigma ** 2]
                             + [p.initial_tilt_sigma_rad ** 2] * (p.dim_x - 10))
        self._history.clear()

    # -- inputs -----------------------------------------------------------------
    def imu(self, time_s: float, accel_frd: np.ndarray, r_ned_from_frd: np.ndarray) -> None:
        if self.time_s is None:
            self.time_s = time_s
            return
        if time_s <= self.time_s:
            return
        self._pending.append(np.asarray(accel_frd, float))
        if len(self._pending) < IMU_PER_STEP:
            return
        # IMU times are whole microseconds: dt is taken as such
        dt = round((time_s - self.time_s) * 1e6) * 1e-6
        self.time_s = time_s
        accel = sum(self._pending[1:], self._pending[0]) / len(self._pending)  # the mean, cheaply
        self._pending = []
        r = np.asarray(r_ned_from_frd, float)
        self.ekf.x, self.ekf.P = _propagate(self.ekf.x, self.ekf.P, dt, accel, r, self._noise)
        self._history.append((time_s, self.ekf.x, self.ekf.P, dt, accel, r))
        while self._history and self._history[0][0] < time_s - HISTORY_S:
            self._history.popleft()

    def vision(self, image_time_s: float, position_ned: np.ndarray, sigma_m: float, reset_counter: int) -> None:
        if reset_counter != self.reset_counter:
            first = self.reset_counter is None
            self.reset_counter = reset_counter
            self._restart(keep_bias=not first)
            self.ekf.x[0:3] = position_ned  # in place only in the array _restart just made: readers see a new state
            # by a new array (mission.onboard_localization converts the pose once per state array)
            return
        replay = []  # the steps after the image's instant: the newest few of the history
        while self._history and self._history[-1][0] > image_time_s:
            replay.append(self._history.pop())
        replay.reverse()
        if self._history:  # rewind to the image's instant
            self.ekf.x, self.ekf.P = self._history[-1][1].copy(), self._history[-1][2].copy()
        self.ekf.R = np.eye(3) * sigma_m ** 2
        self.ekf.update(np.asarray(position_ned, float), HJacobian=_h_jacobian, Hx=_hx)
        if replay:  # and predict forward again, in one compiled call
            xs, ps = _propagate_all(self.ekf.x, self.ekf.P, np.array([h[3] for h in replay]),
                                    np.array([h[4] for h in replay]), np.array([h[5] for h in replay]), self._noise)
            self._history.extend((h[0], xs[k], ps[k], *h[3:]) for k, h in enumerate(replay))
            self.ekf.x, self.ekf.P = xs[-1].copy(), ps[-1].copy()


# typed: compiled (or loaded from the cache) at import, not at the first tracker pose (README, "Speed")
_NOISE_TYPE = numba.typeof(ProcessNoise(0.0, 0.0, 0.0, 0.0))


@numba.njit(numba.types.Tuple((numba.float64[:], numba.float64[:, :]))(
    numba.float64[:], numba.float64[:, :], numba.float64, numba.float64[:], numba.float64[:, :], _NOISE_TYPE),
    cache=True)
def _propagate(x, p, dt, accel, r, noise):
    """One prediction step (new arrays): p += v dt + a dt^2/2, v += a dt with a = (I + [d]x) R (f - b) + g
    (d = 0 without the tilt states, ``x`` of 10), the bias, scale and tilt kept; P = F P F^T + Q (F's bias columns
    -R: first order in d), Q of white
    acceleration noise and random-walk bias, scale and tilt (``noise``: the acceleration's variance per step, the
    walks' per second).  filterpy's predict with this F, B u and Q, compiled: the replay after each tracker pose
    re-predicts ~12 steps."""
    n = x.shape[0]
    half_dt2 = 0.5 * dt * dt
    f = np.eye(n)
    for i in range(3):
        f[i, 3 + i] = dt
        for j in range(3):
            f[i, 6 + j] = -half_dt2 * r[i, j]
            f[3 + i, 6 + j] = -dt * r[i, j]
    x_new = x.copy()
    a = GRAVITY_NED_MPS2.copy()  # (I + [d]x) R (f - b) + g
    for i in range(3):
        for j in range(3):
            a[i] += r[i, j] * (accel[j] - x[6 + j])
    if n > 10:  # [d]x u with u = R (f - b) and d = (dN, dE, 0), and its derivative in d
        u = a - GRAVITY_NED_MPS2
        d_n, d_e = x[10], x[11]
        a[0], a[1], a[2] = a[0] + d_e * u[2], a[1] - d_n * u[2], a[2] + d_n * u[1] - d_e * u[0]
        da_ddn, da_dde = (0.0, -u[2], u[1]), (u[2], 0.0, -u[0])
        for i in range(3):
            f[i, 10], f[i, 11] = half_dt2 * da_ddn[i], half_dt2 * da_dde[i]
            f[3 + i, 10], f[3 + i, 11] = dt * da_ddn[i], dt * da_dde[i]
    for i in range(3):
        x_new[i] = x[i] + dt * x[3 + i] + half_dt2 * a[i]
        x_new[3 + i] = x[3 + i] + dt * a[i]
    fp = np.zeros((n, n))
    for i in range(n):
        for k in range(n):
            if f[i, k] != 0.0:
                for j in range(n):
                    fp[i, j] += f[i, k] * p[k, j]
    p_new = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(n):
                acc += fp[i, k] * f[j, k]
            p_new[i, j] = acc
    qa, bias_walk2, scale_walk2 = noise.accel_var_per_step, noise.bias_walk_var_per_s, noise.scale_walk_var_per_s
    for i in range(3):
        p_new[i, i] += qa * dt ** 4 / 4
        p_new[i, 3 + i] += qa * dt ** 3 / 2
        p_new[3 + i, i] += qa * dt ** 3 / 2
        p_new[3 + i, 3 + i] += qa * dt * dt
        p_new[6 + i, 6 + i] += bias_walk2 * dt
    p_new[9, 9] += scale_walk2 * dt
    for i in range(10, n):
        p_new[i, i] += noise.tilt_walk_var_per_s * dt
    return x_new, p_new


@numba.njit(numba.types.Tuple((numba.float64[:, :], numba.float64[:, :, :]))(
    numba.float64[:], numba.float64[:, :], numba.float64[:], numba.float64[:, :], numba.float64[:, :, :], _NOISE_TYPE),
    cache=True)
def _propagate_all(x, p, dts, accels, rs, noise):
    """:func:`_propagate` over the steps since a tracker image: the state and covariance after each."""
    n, dim = dts.shape[0], x.shape[0]
    xs, ps = np.empty((n, dim)), np.empty((n, dim, dim))
    for k in range(n):
        x, p = _propagate(x, p, dts[k], accels[k], rs[k], noise)
        xs[k], ps[k] = x, p
    return xs, ps


def _hx(x: np.ndarray) -> np.ndarray:
    return x[9] * x[0:3]


def _h_jacobian(x: np.ndarray) -> np.ndarray:
    h = np.zeros((3, x.shape[0]))
    h[:, 0:3] = np.eye(3) * x[9]
    h[:, 9] = x[0:3]
    return h
