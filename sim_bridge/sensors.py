"""Seeded IMU error model (MJCF sensor noise is ignored by MuJoCo 4)."""
from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from dotpaint import frames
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


class NormalBlocks:
    """Standard normal draws of ``width`` numbers per call, drawn ``rows`` calls ahead: a block's rows
    are the very numbers one draw per call would give (a generator fills an array in order), and one
    numpy call per control period costs as much as the model it feeds."""

    def __init__(self, rng: np.random.Generator, width: int, rows: int = 1024):
        self._rng, self._width, self._rows = rng, width, rows
        self._block = np.zeros((0, width))
        self._next = 0

    def next(self) -> np.ndarray:
        """The next row (a view: read it before the next call)."""
        if self._next == len(self._block):
            self._block, self._next = self._rng.normal(size=(self._rows, self._width)), 0
        row = self._block[self._next]
        self._next += 1
        return row


class ImuModel:
    """Adds a fixed turn-on bias and white noise to true specific force and rates.

    Works on the 6-vector (accel, gyro) in one go: it runs at 250 Hz, on
    noise drawn in blocks (:class:`NormalBlocks`).
    """

    def __init__(self, noise: ImuNoise, rng: np.random.Generator):
        self.noise = noise
        self.accel_bias = rng.normal(0.0, noise.accel_bias_mps2, 3)
        self.gyro_bias = rng.normal(0.0, noise.gyro_bias_radps, 3)
        self.bias6 = np.concatenate([self.accel_bias, self.gyro_bias])
        self.sigma6 = np.array([noise.accel_noise_mps2] * 3 + [noise.gyro_noise_radps] * 3)
        self._noise = NormalBlocks(rng, 6)

    def next_noise(self) -> np.ndarray:
        """The next sample's standard normal draws (6), for :func:`with_errors`."""
        return self._noise.next()


@numba.njit(cache=True)
def with_errors(accel_gyro_sum, samples, bias6, sigma6, noise6, out):
    """The measurement of the mean of ``samples`` true (accel, gyro) readings summed in ``accel_gyro_sum``:
    plus the bias, plus sigma times the noise."""
    for k in range(6):
        out[k] = accel_gyro_sum[k] / samples + bias6[k] + sigma6[k] * noise6[k]


# a consumer MEMS barometer (e.g. MS5611: ~0.012 hPa rms at its highest resolution, ~10 cm of height)
BARO_NOISE_HPA = 0.012
SEA_LEVEL_HPA = 1013.25


class Barometer:
    """ISA pressure at the vehicle's height plus seeded white noise: for PX4's estimator (real PX4 only)."""

    def __init__(self, rng: np.random.Generator, noise_hpa: float = BARO_NOISE_HPA):
        self._rng = rng
        self.noise_hpa = noise_hpa

    def pressure_hpa(self, height_m: float) -> float:
        altitude_m = frames.DEFAULT_HOME_ALT_M + height_m
        return SEA_LEVEL_HPA * (1.0 - altitude_m / 44330.0) ** 5.255 + self.noise_hpa * float(self._rng.normal())
