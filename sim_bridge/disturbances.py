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
from typing import NamedTuple

import numba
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


class DrydenFilters(NamedTuple):
    """The discrete Dryden filters :func:`_dryden_step` runs, by name: u first order (x' = f x + g n, gust c x),
    v and w second order (x' = F x + G n with F and G row by row, gust C x); sigma is in the c's."""

    u_f: float
    u_g: float
    u_c: float
    v_f00: float
    v_f01: float
    v_f10: float
    v_f11: float
    v_g00: float
    v_g01: float
    v_g10: float
    v_g11: float
    v_c0: float
    v_c1: float
    w_f00: float
    w_f01: float
    w_f10: float
    w_f11: float
    w_g00: float
    w_g01: float
    w_g10: float
    w_g11: float
    w_c0: float
    w_c1: float

    @classmethod
    def of(cls, f: np.ndarray, g: np.ndarray, c: np.ndarray) -> "DrydenFilters":
        """From the block-diagonal (F, G, C) of the three filters, states (u, v1, v2, w1, w2)."""
        return cls(*(float(v) for v in (f[0, 0], g[0, 0], c[0, 0],
                                        *f[1:3, 1:3].ravel(), *g[1:3, 1:3].ravel(), *c[1, 1:3],
                                        *f[3:5, 3:5].ravel(), *g[3:5, 3:5].ravel(), *c[2, 3:5])))


NO_GUSTS = DrydenFilters(*[0.0] * len(DrydenFilters._fields))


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
        self.state = x  # the filters' state, advanced in place
        self.matrices = (f, g, c)  # x' = F x + G n, gust = C x': what the compiled step is held to (tests)
        self.filters = DrydenFilters.of(f, g, c)
        self.wind_w_mps = _dryden_output(self.state, self.filters)

    def step(self, n) -> tuple[float, float, float]:
        """Advance one period driven by ``n``: NOISE_WIDTH standard normal numbers."""
        self.wind_w_mps = _dryden_step(self.state, self.filters, np.asarray(n, dtype=float))
        return self.wind_w_mps


@numba.njit(cache=True)
def _dryden_output(x, d):
    return d.u_c * x[0], d.v_c0 * x[1] + d.v_c1 * x[2], d.w_c0 * x[3] + d.w_c1 * x[4]


@numba.njit(cache=True)
def _second_order_step(x, k, n, f00, f01, f10, f11, g00, g01, g10, g11):
    """x[k:k+2] = F x[k:k+2] + G n[k:k+2], in place, in that order of additions."""
    a, b = x[k], x[k + 1]
    x[k] = (f00 * a + f01 * b) + (g00 * n[k] + g01 * n[k + 1])
    x[k + 1] = (f10 * a + f11 * b) + (g10 * n[k] + g11 * n[k + 1])


@numba.njit(cache=True)
def _dryden_step(x, d, n):
    """One period of the three shaping filters (x advanced in place); the gust (u, v, w)."""
    x[0] = d.u_f * x[0] + d.u_g * n[0]
    _second_order_step(x, 1, n, d.v_f00, d.v_f01, d.v_f10, d.v_f11, d.v_g00, d.v_g01, d.v_g10, d.v_g11)
    _second_order_step(x, 3, n, d.w_f00, d.w_f01, d.w_f10, d.w_f11, d.w_g00, d.w_g01, d.w_g10, d.w_g11)
    return _dryden_output(x, d)


@numba.njit(cache=True)
def ground_effect_factor(rotor_height_m: float, radius_m: float = ROTOR_RADIUS_M) -> float:
    """Thrust in ground effect over thrust out of it, Cheeseman & Bennett: 1 / (1 - (R / 4z)^2)."""
    z = max(rotor_height_m, GROUND_EFFECT_MIN_HEIGHT_RADII * radius_m)
    return 1.0 / (1.0 - (radius_m / (4.0 * z)) ** 2)


@numba.njit(cache=True)
def wall_suction_n(distance_m: float, thrust_n: float, coefficient: float, radius_m: float = ROTOR_RADIUS_M) -> float:
    """Force of one rotor toward a wall ``distance_m`` from its hub: c (R/d)^2 of its thrust (d >= R)."""
    d = max(distance_m, radius_m)
    return coefficient * thrust_n * (radius_m / d) ** 2


class WallDistance:
    """Distance from a point to the wall, along the normal of the segment in front of it (plain floats:
    it runs every control period)."""

    def __init__(self, wall: WallGeometry):
        vertices = wall.vertices_xy()
        # one row a segment: its first vertex (x, y), its normal (x, y), the x where it ends
        self.segments = np.array([(v[0], v[1], s.normal[0], s.normal[1], vertices[k + 1][0])
                                  for k, (v, s) in enumerate(zip(vertices, wall.segments))], dtype=float)

    def of(self, x_m: float, y_m: float) -> tuple[float, float, float]:
        """(distance, normal x, normal y) of the segment whose x-range holds ``x_m`` (the normal into the wall)."""
        return _wall_distance(self.segments, x_m, y_m)


@numba.njit(cache=True)
def _wall_distance(segments, x_m, y_m):
    k = 0
    while k < len(segments) - 1 and x_m > segments[k, 4]:
        k += 1
    vx, vy, nx, ny = segments[k, 0], segments[k, 1], segments[k, 2], segments[k, 3]
    return (vx - x_m) * nx + (vy - y_m) * ny, nx, ny


class PeriodConstants(NamedTuple):
    """What the compiled period reads of the rough world's switches, by name (a record numba passes by value)."""

    ground_effect: bool
    ripple_sigma: float  # the motors' thrust ripple, 1 sigma, as a fraction of thrust
    wall_suction_coefficient: float  # c of :func:`wall_suction_n`
    arm_length_m: float  # the rotor pairs' distance nearer and farther than the centre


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
    thrust factors (scatter, ripple, ground effect) and the wall's suction force.

    :meth:`period_forces` is the simulator's path, once a control period: all of it in one compiled call
    (the other methods give its parts one by one, for the model's tests)."""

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
        self._coefficients = np.array(self.motors.coefficients)
        self._ripple = np.zeros(len(self._coefficients))
        wall_distance = WallDistance(wall) if wall is not None and section.wall_effect_coefficient > 0 else None
        self._segments = wall_distance.segments if wall_distance is not None else np.zeros((0, 5))
        self._gusts = ((self.turbulence.state, self.turbulence.filters) if self.turbulence is not None
                       else (np.zeros(0), NO_GUSTS))
        self._constants = PeriodConstants(bool(section.ground_effect), float(self.motors.noise),
                                          float(section.wall_effect_coefficient), float(arm_length_m))

    def advance(self) -> tuple[float, float, float]:
        """Start a control period: draw its noise, move the gusts on; the wind of the period in R_w."""
        row = self._noise.next()
        self._ripple = row[-len(self._ripple):]
        return (0.0, 0.0, 0.0) if self.turbulence is None else self.turbulence.step(row)

    def thrust_factors(self, rotor_height_m: float) -> list[float]:
        """Each motor's thrust factor in this period: its coefficient, the ground effect, the period's ripple."""
        factors = np.empty(len(self._coefficients))
        _thrust_factors(self._coefficients, self._ripple, rotor_height_m, self._constants, 1.0, factors)
        return factors.tolist()

    def wall_force_w_n(self, x_m: float, y_m: float, thrust_n: float) -> tuple[float, float]:
        """Suction toward the wall in R_w (x, y): half the thrust on the rotor pair nearer the wall (the drone faces
        it with its pad), half on the far pair, ``arm`` nearer and farther than the centre."""
        return _wall_force(self._segments, x_m, y_m, thrust_n, self._constants)

    def period_forces(self, position_w: np.ndarray, velocity_w: np.ndarray, motor_forces_n: np.ndarray,
                      drag_ns_per_m: float, max_thrust_n: float, force_w_out: np.ndarray,
                      motor_gain_out: np.ndarray) -> None:
        """One control period (:meth:`advance` first): the body force in R_w (the wall's suction plus the linear
        rotor drag on the air-relative velocity) and each motor's gain (``max_thrust_n`` times its thrust factor),
        written into the two outputs."""
        row = self._noise.next()
        self._ripple = row[-len(self._ripple):]
        state, filters = self._gusts
        _period_forces(row, self.turbulence is not None, state, filters, position_w, velocity_w, motor_forces_n,
                       self._segments, self._constants, self._coefficients, drag_ns_per_m, max_thrust_n,
                       force_w_out, motor_gain_out)


@numba.njit(cache=True)
def _thrust_factors(coefficients, ripple, rotor_height_m, constants, scale, out):
    ground = ground_effect_factor(rotor_height_m) if constants.ground_effect else 1.0
    for k in range(len(coefficients)):
        out[k] = scale * (coefficients[k] * ground * (1.0 + ripple[k] * constants.ripple_sigma))


@numba.njit(cache=True)
def _wall_force(segments, x_m, y_m, thrust_n, constants):
    if len(segments) == 0:
        return 0.0, 0.0
    d, nx, ny = _wall_distance(segments, x_m, y_m)
    if d <= 0.0:
        return 0.0, 0.0
    c, half, arm = constants.wall_suction_coefficient, thrust_n / 2.0, constants.arm_length_m
    f = wall_suction_n(d - arm, half, c) + wall_suction_n(d + arm, half, c)
    return f * nx, f * ny


# typed: compiled (or loaded from the cache) at import, not at its first call in flight (README, "Speed")
@numba.njit((numba.float64[:], numba.boolean, numba.float64[:], numba.typeof(NO_GUSTS), numba.float64[:],
             numba.float64[:], numba.float64[:], numba.float64[:, :], numba.typeof(PeriodConstants(False, 0.0, 0.0, 0.0)),
             numba.float64[:], numba.float64, numba.float64, numba.float64[:], numba.float64[:]), cache=True)
def _period_forces(row, gusty, state, filters, position_w, velocity_w, motor_forces_n, segments, constants,
                   motor_coefficients, drag, max_thrust_n, force_w_out, motor_gain_out):
    wx, wy, wz = _dryden_step(state, filters, row) if gusty else (0.0, 0.0, 0.0)
    thrust_n = 0.0
    for f in motor_forces_n:
        thrust_n += f
    fx, fy = _wall_force(segments, position_w[0], position_w[1], thrust_n, constants)
    force_w_out[0] = fx - drag * (velocity_w[0] - wx)
    force_w_out[1] = fy - drag * (velocity_w[1] - wy)
    force_w_out[2] = -drag * (velocity_w[2] - wz)
    n = len(motor_coefficients)
    _thrust_factors(motor_coefficients, row[len(row) - n:], position_w[2], constants, max_thrust_n, motor_gain_out)
