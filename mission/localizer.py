"""The mission computer's EKF localiser (filterpy): IMU prediction, tracker updates.

State (tracker frame of the current sortie, LOCAL_FRD = the NED image of
R_rho): position p, velocity v, accelerometer bias b (body FRD), map scale s.

* predict at the IMU rate with the autopilot's attitude:
  p += v dt + a dt^2/2, v += a dt, a = R (f - b) + g;
* update with each tracker pose z = s p + noise, *at the time its image was
  taken*: the filter rewinds to that instant in its history, updates, and
  re-predicts the IMU samples since (the tracker's ~0.1 s latency would
  otherwise lag every contact point by ~3 cm at the approach speed);
* a tracker re-initialisation (ODOMETRY.reset_counter) restarts p, v and s
  in the new frame; b is kept (it belongs to the IMU).
"""
from __future__ import annotations

import collections
import math
from dataclasses import dataclass

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from dotpaint.frames import GRAVITY_NED_MPS2

HISTORY_S = 0.6
IMU_PER_STEP = 2  # predict on pairs of IMU samples (averaged): half the cost, 8 ms steps at 250 Hz
EYE3 = np.eye(3)


@dataclass(frozen=True)
class LocalizerParams:
    accel_noise_mps2: float = 0.15  # IMU noise + unmodelled forces, per sample
    bias_walk_mps2: float = 2e-4
    scale_walk: float = 0.0  # one map per sortie: its scale is a constant
    initial_scale_sigma: float = 0.01
    initial_bias_sigma_mps2: float = 0.1


class VioLocalizer:
    def __init__(self, params: LocalizerParams | None = None):
        self.params = params or LocalizerParams()
        self.ekf = ExtendedKalmanFilter(dim_x=10, dim_z=3, dim_u=4)
        self.reset_counter: int | None = None
        self.time_s: float | None = None
        self._history: collections.deque = collections.deque()
        self._pending: list[np.ndarray] = []
        self._dt_terms: tuple[int, np.ndarray, np.ndarray, np.ndarray] | None = None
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
        bias = self.ekf.x[6:9].copy() if keep_bias else np.zeros(3)
        self.ekf.x = np.concatenate([np.zeros(6), bias, [1.0]])
        self.ekf.P = np.diag([1e-4] * 3 + [1e-4] * 3 + [p.initial_bias_sigma_mps2 ** 2] * 3 + [p.initial_scale_sigma ** 2])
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
        dt = time_s - self.time_s
        self.time_s = time_s
        accel = sum(self._pending[1:], self._pending[0]) / len(self._pending)  # the mean, cheaply
        self._pending = []
        step = self._model(dt, accel, np.asarray(r_ned_from_frd, float))
        self._predict(*step)
        self._history.append((time_s, self.ekf.x.copy(), self.ekf.P.copy(), step))
        while self._history and self._history[0][0] < time_s - HISTORY_S:
            self._history.popleft()

    def vision(self, image_time_s: float, position_ned: np.ndarray, sigma_m: float, reset_counter: int) -> None:
        if reset_counter != self.reset_counter:
            first = self.reset_counter is None
            self.reset_counter = reset_counter
            self._restart(keep_bias=not first)
            self.ekf.x[0:3] = position_ned
            return
        replay = [h for h in self._history if h[0] > image_time_s]
        older = [h for h in self._history if h[0] <= image_time_s]
        if older:  # rewind to the image's instant
            self.ekf.x, self.ekf.P = older[-1][1].copy(), older[-1][2].copy()
        self.ekf.R = np.eye(3) * sigma_m ** 2
        self.ekf.update(np.asarray(position_ned, float), HJacobian=_h_jacobian, Hx=_hx)
        kept = list(older)
        for t, _, _, step in replay:  # and predict forward again
            self._predict(*step)
            kept.append((t, self.ekf.x.copy(), self.ekf.P.copy(), step))
        self._history = collections.deque(kept)

    # -- model ------------------------------------------------------------------
    def _model(self, dt: float, accel_frd: np.ndarray, r: np.ndarray):
        """F, B, u and Q of one step; the parts that depend only on dt are built once per dt
        (IMU times are whole microseconds: dt is taken as such, and it is the same 8 ms nearly always)."""
        dt_us = round(dt * 1e6)
        if self._dt_terms is None or self._dt_terms[0] != dt_us:
            self._dt_terms = (dt_us, *self._terms_of_dt(dt_us * 1e-6))
        _, f_dt, b_dt, q = self._dt_terms
        dt = dt_us * 1e-6
        half_dt2 = 0.5 * dt * dt
        f = f_dt.copy()
        f[0:3, 6:9] = -half_dt2 * r
        f[3:6, 6:9] = -dt * r
        b = b_dt.copy()
        b[0:3, 0:3] = half_dt2 * r
        b[3:6, 0:3] = dt * r
        u = np.empty(4)
        u[0:3], u[3] = accel_frd, 1.0
        return f, b, u, q

    def _terms_of_dt(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p = self.params
        half_dt2 = 0.5 * dt * dt
        f = np.eye(10)
        f[0:3, 3:6] = EYE3 * dt
        b = np.zeros((10, 4))
        b[0:3, 3] = half_dt2 * GRAVITY_NED_MPS2
        b[3:6, 3] = dt * GRAVITY_NED_MPS2
        q = np.zeros((10, 10))
        qa = p.accel_noise_mps2 ** 2 / IMU_PER_STEP  # averaged samples
        idx = np.arange(3)
        q[idx, idx] = qa * dt ** 4 / 4
        q[idx, idx + 3] = q[idx + 3, idx] = qa * dt ** 3 / 2
        q[idx + 3, idx + 3] = qa * dt * dt
        q[idx + 6, idx + 6] = p.bias_walk_mps2 ** 2 * dt
        q[9, 9] = p.scale_walk ** 2 * dt
        return f, b, q

    def _predict(self, f, b, u, q) -> None:
        self.ekf.F, self.ekf.B, self.ekf.Q = f, b, q
        self.ekf.predict(u=u)


def _hx(x: np.ndarray) -> np.ndarray:
    return x[9] * x[0:3]


def _h_jacobian(x: np.ndarray) -> np.ndarray:
    h = np.zeros((3, 10))
    h[:, 0:3] = np.eye(3) * x[9]
    h[:, 9] = x[0:3]
    return h
