"""Seeded IMU error model (MJCF sensor noise is ignored by MuJoCo 4)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dotpaint.scenario import ImuSection


@dataclass(frozen=True)
class ImuNoise:
    """Per-sample white noise and turn-on bias (1 sigma): section [imu] of the scenario file."""

    accel_noise_mps2: float
    accel_bias_mps2: float
    gyro_noise_radps: float
    gyro_bias_radps: float

    @classmethod
    def from_section(cls, imu: ImuSection) -> "ImuNoise":
        return cls(imu.accel_noise_mps2, imu.accel_bias_mps2, imu.gyro_noise_radps, imu.gyro_bias_radps)


NOISE_BLOCK_SAMPLES = 1024  # noise drawn this many samples at a time: one draw per sample costs as much as the rest


class ImuModel:
    """Adds a fixed turn-on bias and white noise to true specific force and rates.

    Works on the 6-vector (accel, gyro) in one go: it runs at 250 Hz.  The
    noise comes from blocks drawn ahead; a block's rows are the very numbers
    one draw per sample would give (a generator fills an array in order).
    """

    def __init__(self, noise: ImuNoise, rng: np.random.Generator):
        self.noise = noise
        self._rng = rng
        self.accel_bias = rng.normal(0.0, noise.accel_bias_mps2, 3)
        self.gyro_bias = rng.normal(0.0, noise.gyro_bias_radps, 3)
        self._bias6 = np.concatenate([self.accel_bias, self.gyro_bias])
        self._sigma6 = np.array([noise.accel_noise_mps2] * 3 + [noise.gyro_noise_radps] * 3)
        self._noise = np.empty((0, 6))
        self._next = 0

    def measure(self, accel_gyro_true: np.ndarray) -> np.ndarray:
        """(accel, gyro) measured from their true values, as one 6-vector."""
        if self._next == len(self._noise):
            self._noise, self._next = self._rng.normal(0.0, 1.0, (NOISE_BLOCK_SAMPLES, 6)), 0
        unit = self._noise[self._next]
        self._next += 1
        return accel_gyro_true + self._bias6 + self._sigma6 * unit
