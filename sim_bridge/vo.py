"""What the on-board monocular tracker (PTAM on the x_b camera, paper 3.3) reports.

A model of its output, not of images: the pose in the tracker's own frame,
which is the drone's pose when the tracker (re)initialised on the pad at
take-off (R_rho of that sortie), with

* a map scale error (monocular: scale is only estimated), per sortie;
* white noise on position and yaw;
* a slowly wandering bias on position and yaw (random walk: the drift);
* latency (the pose is stamped with the time its image was taken);
* tracking loss now and then (no output for a while).

Every parameter lives in the scenario file's [vo] section
(``dotpaint/data/scenarios/flat.toml``: defaults and where they come from).  Reaches the mission computer as
MAVLink ODOMETRY from compid 197 (MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY) on
the API link, frame LOCAL_FRD, ``reset_counter`` counting re-initialisations.
"""
from __future__ import annotations

import collections
import math
from dataclasses import dataclass

import numpy as np

from dotpaint import frames
from dotpaint.scenario import VoSection


@dataclass(frozen=True)
class VoParams:
    """The tracker model's parameters: section [vo] of the scenario file (defaults and sources there)."""

    rate_hz: float
    latency_s: float
    noise_m: float
    noise_yaw_rad: float
    drift_m_per_sqrt_s: float
    drift_yaw_rad_per_sqrt_s: float
    scale_sigma: float
    loss_rate_per_s: float
    loss_duration_s: tuple[float, float]

    @classmethod
    def from_section(cls, vo: VoSection) -> "VoParams":
        return cls(vo.rate_hz, vo.latency_s, vo.noise_m, math.radians(vo.noise_yaw_deg), vo.drift_m_per_sqrt_s,
                   math.radians(vo.drift_yaw_deg_per_sqrt_s), vo.scale_sigma, vo.loss_rate_per_s,
                   (vo.loss_min_s, vo.loss_max_s))


@dataclass
class VoSample:
    time_us: int  # when the image was taken
    position_frd_m: np.ndarray  # in the tracker frame, LOCAL_FRD
    r_frd_from_body_frd: np.ndarray
    reset_counter: int


class VisualOdometry:
    def __init__(self, params: VoParams, rng: np.random.Generator):
        self.params = params
        self.rng = rng
        self.reset_counter = -1
        self._origin_w = np.zeros(3)
        self._origin_yaw = 0.0
        self._scale = 1.0
        self._bias = np.zeros(3)
        self._yaw_bias = 0.0
        self._next_sample_s = 0.0
        self._lost_until_s = -1.0
        self._queue: collections.deque = collections.deque()

    def reset(self, time_s: float, position_w: np.ndarray, r_w_flu: np.ndarray) -> None:
        """Re-initialise on the pad: the current pose becomes the origin."""
        p = self.params
        self.reset_counter += 1
        self._origin_w = np.array(position_w, float)
        self._origin_yaw = frames.yaw_of_rotmat(r_w_flu)
        self._scale = 1.0 + self.rng.normal(0.0, p.scale_sigma)
        self._bias[:] = 0.0
        self._yaw_bias = 0.0
        self._queue.clear()
        self._next_sample_s = time_s

    def true_in_frame(self, position_w: np.ndarray) -> np.ndarray:
        """Ground truth (metric) in this sortie's frame R_rho: for scoring the localiser."""
        return frames.rot_z(self._origin_yaw).T @ (np.asarray(position_w) - self._origin_w)

    def has_work(self, time_s: float) -> bool:
        """Whether :meth:`step` at ``time_s`` would take an image or deliver a sample."""
        return (self.reset_counter < 0 or time_s >= self._next_sample_s
                or bool(self._queue) and self._queue[0][0] <= time_s)

    def step(self, time_s: float, position_w: np.ndarray, r_w_flu: np.ndarray) -> list[VoSample]:
        """Advance to ``time_s``; returns the samples whose latency has elapsed."""
        p = self.params
        if self.reset_counter < 0:
            self.reset(time_s, position_w, r_w_flu)
        while time_s >= self._next_sample_s:
            dt = 1.0 / p.rate_hz
            self._next_sample_s += dt
            self._bias += self.rng.normal(0.0, p.drift_m_per_sqrt_s * math.sqrt(dt), 3)
            self._yaw_bias += self.rng.normal(0.0, p.drift_yaw_rad_per_sqrt_s * math.sqrt(dt))
            if self._lost_until_s < time_s and self.rng.random() < p.loss_rate_per_s * dt:
                self._lost_until_s = time_s + self.rng.uniform(*p.loss_duration_s)
            if time_s < self._lost_until_s:
                continue
            self._queue.append((time_s + p.latency_s, self._measure(time_s, position_w, r_w_flu)))
        out = []
        while self._queue and self._queue[0][0] <= time_s:
            out.append(self._queue.popleft()[1])
        return out

    def _measure(self, time_s: float, position_w: np.ndarray, r_w_flu: np.ndarray) -> VoSample:
        p = self.params
        r_origin = frames.rot_z(self._origin_yaw)
        p_rho = r_origin.T @ (np.asarray(position_w) - self._origin_w)
        p_vo = self._scale * p_rho + self._bias + self.rng.normal(0.0, p.noise_m, 3)
        yaw_error = self._yaw_bias + self.rng.normal(0.0, p.noise_yaw_rad)
        r_vo_flu = frames.rot_z(yaw_error) @ r_origin.T @ r_w_flu
        return VoSample(int(round(time_s * 1e6)), frames.rho_to_ned(p_vo), frames.flu_attitude_to_frd_ned(r_vo_flu),
                        self.reset_counter)
