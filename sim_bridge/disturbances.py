"""The rough world: what pushes a real painting drone off its dot, as physics.

Each model takes its parameters from the scenario's ``[disturbances]`` section
(``dotpaint/data/scenarios/flat.toml`` says where each default comes from);
``enabled = false`` is the ideal world.  Only one number, the turbulence
intensity, is calibrated (on one cell of Table 1, results/calibration.md);
every other cell is a prediction.

- Turbulence: the Dryden spectra of MIL-F-8785C (low altitude), frozen
  turbulence carried past the hovering vehicle at a convection speed, as
  RotorPy does; it acts through the rotor drag on the air-relative velocity.
- Ground effect: Cheeseman & Bennett (1955), on the rotors' height.
- Wall effect: a suction of each rotor toward a wall it is close to, falling
  with (R/d)^2 (a model form; its coefficient is an order of magnitude).
- Motors: a per-motor thrust-coefficient scatter drawn once, and white
  thrust ripple at the control rate.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import linalg

from dotpaint.scenario import DisturbancesSection
from dotpaint.wall import WallGeometry
from sim_bridge.sensors import NormalBlocks

FT_PER_M = 3.2808399
ROTOR_RADIUS_M = 0.07  # the airframe's propellers (sim_bridge/world.py draws them)
GROUND_EFFECT_MIN_HEIGHT_RADII = 0.5  # Cheeseman-Bennett diverges at z = R/4; the fit holds down to about z = R/2


@dataclass(frozen=True)
class DrydenScales:
    """Length scales and intensities of MIL-F-8785C's low-altitude Dryden model (below 1000 ft)."""

    length_u_m: float
    length_v_m: float
    length_w_m: float
    sigma_u_mps: float
    sigma_v_mps: float
    sigma_w_mps: float

    @classmethod
    def low_altitude(cls, height_m: float, sigma_w_mps: float) -> "DrydenScales":
        """L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2 and sigma_u / sigma_w = 1 / (0.177 + 0.000823 h)^0.4,
        h in feet (the standard's form)."""
        h_ft = max(height_m, 0.1) * FT_PER_M
        k = 0.177 + 0.000823 * h_ft
        length_uv_m = h_ft / k ** 1.2 / FT_PER_M
        sigma_uv = sigma_w_mps / k ** 0.4
        return cls(length_uv_m, length_uv_m, h_ft / FT_PER_M, sigma_uv, sigma_uv, sigma_w_mps)


def dryden_psd(omega_radps: np.ndarray, sigma_mps: float, length_m: float, speed_mps: float,
               longitudinal: bool) -> np.ndarray:
    """One-sided PSD over omega (rad/s) of a Dryden component, (m/s)^2 per rad/s: its integral is sigma^2."""
    t = length_m / speed_mps
    x = (t * omega_radps) ** 2
    if longitudinal:
        return sigma_mps ** 2 * 2.0 * t / math.pi / (1.0 + x)
    return sigma_mps ** 2 * t / math.pi * (1.0 + 3.0 * x) / (1.0 + x) ** 2


def _shaping_filter(length_m: float, speed_mps: float, longitudinal: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C) of a unit-variance Dryden component driven by unit white noise.

    Longitudinal: 1 / (1 + T s); lateral and vertical: (1 + sqrt(3) T s) / (1 + T s)^2, T = L / V.
    The output is scaled to unit stationary variance (Lyapunov), so sigma scales it exactly.
    """
    t = length_m / speed_mps
    if longitudinal:
        a, b, c = np.array([[-1.0 / t]]), np.array([[1.0]]), np.array([[1.0]])
    else:  # controllable canonical form of (1 + sqrt(3) T s) / (T^2 s^2 + 2 T s + 1)
        a = np.array([[0.0, 1.0], [-1.0 / t ** 2, -2.0 / t]])
        b = np.array([[0.0], [1.0]])
        c = np.array([[1.0 / t ** 2, math.sqrt(3.0) / t]])
    p = linalg.solve_continuous_lyapunov(a, -b @ b.T)
    return a, b, c / math.sqrt(float((c @ p @ c.T)[0, 0]))


def _discretised(a: np.ndarray, b: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation (Van Loan): x_{k+1} = F x_k + G n_k, n_k ~ N(0, I)."""
    n = a.shape[0]
    m = np.zeros((2 * n, 2 * n))
    m[:n, :n], m[:n, n:], m[n:, n:] = -a, b @ b.T, a.T
    e = linalg.expm(m * dt_s)
    f = e[n:, n:].T
    q = f @ e[:n, n:]
    return f, np.linalg.cholesky((q + q.T) / 2.0)


class DrydenTurbulence:
    """Gust velocity in R_w: u along x_w (along the wall), v along y_w, w up.

    Exact discrete-time Dryden filters at the step it is advanced with, so the
    variance and spectrum do not depend on that step.  It advances every control
    period: the filters (one first-order, two second-order blocks) run in plain
    floats, in the order the matrix products would add them, on the caller's noise.
    """

    NOISE_WIDTH = 5  # white-noise inputs per step: one for u, two each for v and w

    def __init__(self, scales: DrydenScales, speed_mps: float, dt_s: float, rng: np.random.Generator):
        self.scales = scales
        blocks = [_shaping_filter(length, speed_mps, longitudinal)
                  for length, longitudinal in ((scales.length_u_m, True), (scales.length_v_m, False),
                                               (scales.length_w_m, False))]
        discrete = [_discretised(a, b, dt_s) for a, b, _ in blocks]
        f = linalg.block_diag(*(f for f, _ in discrete))
        g = linalg.block_diag(*(g for _, g in discrete))
        sigmas = (scales.sigma_u_mps, scales.sigma_v_mps, scales.sigma_w_mps)
        c = linalg.block_diag(*(s * c for s, (_, _, c) in zip(sigmas, blocks)))
        # start in the stationary distribution: no settling transient at take-off
        p = linalg.solve_discrete_lyapunov(f, g @ g.T)
        x = np.linalg.cholesky(p + 1e-15 * np.eye(len(p))) @ rng.normal(size=len(p))
        self._x = x.tolist()
        self._f, self._g, self._c = float(f[0, 0]), float(g[0, 0]), float(c[0, 0])  # u: first order
        self._f2 = (f[1:3, 1:3].tolist(), f[3:5, 3:5].tolist())  # v, w: second order
        self._g2 = (g[1:3, 1:3].tolist(), g[3:5, 3:5].tolist())
        self._c2 = (c[1, 1:3].tolist(), c[2, 3:5].tolist())
        self.wind_w_mps = self._output()

    def _output(self) -> tuple[float, float, float]:
        x = self._x
        (cv0, cv1), (cw0, cw1) = self._c2
        return self._c * x[0], cv0 * x[1] + cv1 * x[2], cw0 * x[3] + cw1 * x[4]

    def step(self, n: list[float]) -> tuple[float, float, float]:
        """Advance one period driven by ``n``: NOISE_WIDTH standard normal numbers."""
        x = self._x
        x0 = self._f * x[0] + self._g * n[0]
        out = [x0]
        for k, ((f00, f01), (f10, f11)), ((g00, g01), (g10, g11)) in zip((1, 3), self._f2, self._g2):
            a, b, na, nb = x[k], x[k + 1], n[k], n[k + 1]
            out += [(f00 * a + f01 * b) + (g00 * na + g01 * nb), (f10 * a + f11 * b) + (g10 * na + g11 * nb)]
        self._x = out
        self.wind_w_mps = self._output()
        return self.wind_w_mps


def ground_effect_factor(rotor_height_m: float, radius_m: float = ROTOR_RADIUS_M) -> float:
    """Thrust in ground effect over thrust out of it, Cheeseman & Bennett: 1 / (1 - (R / 4z)^2)."""
    z = max(rotor_height_m, GROUND_EFFECT_MIN_HEIGHT_RADII * radius_m)
    return 1.0 / (1.0 - (radius_m / (4.0 * z)) ** 2)


def wall_suction_n(distance_m: float, thrust_n: float, coefficient: float, radius_m: float = ROTOR_RADIUS_M) -> float:
    """Force of one rotor toward a wall ``distance_m`` from its hub: c (R/d)^2 of its thrust (d >= R)."""
    d = max(distance_m, radius_m)
    return coefficient * thrust_n * (radius_m / d) ** 2


class WallDistance:
    """Distance from a point to the wall, along the normal of the segment in front of it (plain floats:
    it runs every control period)."""

    def __init__(self, wall: WallGeometry):
        vertices = wall.vertices_xy()
        self._segments = [(float(v[0]), float(v[1]), float(s.normal[0]), float(s.normal[1]),
                           float(vertices[k + 1][0]))
                          for k, (v, s) in enumerate(zip(vertices, wall.segments))]

    def of(self, x_m: float, y_m: float) -> tuple[float, float, float]:
        """(distance, normal x, normal y) of the segment whose x-range holds ``x_m`` (the normal into the wall)."""
        segment = next((s for s in self._segments if x_m <= s[4]), self._segments[-1])
        vx, vy, nx, ny, _ = segment
        return (vx - x_m) * nx + (vy - y_m) * ny, nx, ny


@dataclass(frozen=True)
class MotorImperfection:
    """Per-motor thrust coefficients (drawn once) and the ripple's 1 sigma."""

    coefficients: tuple[float, float, float, float]
    noise: float

    @classmethod
    def drawn(cls, scatter: float, noise: float, rng: np.random.Generator) -> "MotorImperfection":
        return cls(tuple(float(v) for v in 1.0 + scatter * rng.normal(size=4)), noise)


class Disturbances:
    """Everything the rough world adds to one control period: the air-relative drag's wind, the motors'
    thrust factors (scatter, ripple, ground effect) and the wall's suction force."""

    def __init__(self, section: DisturbancesSection, wall: WallGeometry | None, dt_s: float,
                 rng: np.random.Generator, arm_length_m: float):
        self.section = section
        self.turbulence = (DrydenTurbulence(DrydenScales.low_altitude(section.turbulence_height_m,
                                                                      section.turbulence_sigma_w_mps),
                                            section.turbulence_convection_mps, dt_s, rng)
                           if section.turbulence_sigma_w_mps > 0 else None)
        self.motors = MotorImperfection.drawn(section.motor_thrust_scatter, section.motor_thrust_noise, rng)
        width = (DrydenTurbulence.NOISE_WIDTH if self.turbulence is not None else 0) + len(self.motors.coefficients)
        self._noise = NormalBlocks(rng, width)  # one row a period: the gusts' noise, then the motors' ripple
        self._ripple = [0.0] * len(self.motors.coefficients)
        self._wall = WallDistance(wall) if wall is not None and section.wall_effect_coefficient > 0 else None
        self._arm_m = arm_length_m

    def advance(self) -> tuple[float, float, float]:
        """Start a control period: draw its noise, move the gusts on; the wind of the period in R_w."""
        row = self._noise.next()
        self._ripple = row[-len(self._ripple):]
        return (0.0, 0.0, 0.0) if self.turbulence is None else self.turbulence.step(row)

    def thrust_factors(self, rotor_height_m: float) -> list[float]:
        """Each motor's thrust factor in this period: its coefficient, the ground effect, the period's ripple."""
        ground = ground_effect_factor(rotor_height_m) if self.section.ground_effect else 1.0
        noise = self.motors.noise
        return [k * ground * (1.0 + r * noise) for k, r in zip(self.motors.coefficients, self._ripple)]

    def wall_force_w_n(self, x_m: float, y_m: float, thrust_n: float) -> tuple[float, float]:
        """Suction toward the wall in R_w (x, y): half the thrust on the rotor pair nearer the wall (the drone faces
        it with its pad), half on the far pair, ``arm`` nearer and farther than the centre."""
        if self._wall is None:
            return 0.0, 0.0
        d, nx, ny = self._wall.of(x_m, y_m)
        if d <= 0.0:
            return 0.0, 0.0
        c, half = self.section.wall_effect_coefficient, thrust_n / 2.0
        f = wall_suction_n(d - self._arm_m, half, c) + wall_suction_n(d + self._arm_m, half, c)
        return f * nx, f * ny
