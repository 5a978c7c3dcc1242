"""The rough world's models against their sources (sim_bridge/disturbances.py), seeded."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from dotpaint.scenario import load_scenario
from dotpaint.wall import WallGeometry
from sim_bridge import world
from sim_bridge.battery import BatteryParams
from sim_bridge.disturbances import (Disturbances, DrydenScales, DrydenTurbulence, MotorImperfection, WallDistance,
                                     dryden_psd, ground_effect_factor, wall_suction_n)
from sim_bridge.paint import PaintRecorder
from sim_bridge.vehicle import SimVehicle

DT_S = 0.004


def test_dryden_scales_are_the_standard_s_low_altitude_forms():
    at_1000_ft = DrydenScales.low_altitude(1000 / 3.2808399, 1.0)  # where the low-altitude model meets isotropy
    assert at_1000_ft.length_u_m == pytest.approx(at_1000_ft.length_w_m, rel=1e-9)
    assert at_1000_ft.sigma_u_mps == pytest.approx(1.0, rel=1e-9)
    low = DrydenScales.low_altitude(1.5, 0.4)
    assert low.length_w_m == pytest.approx(1.5)
    assert low.length_u_m == pytest.approx(1.5 * 3.2808399 / (0.177 + 0.000823 * 1.5 * 3.2808399) ** 1.2 / 3.2808399)
    assert low.sigma_u_mps > 0.4 and low.sigma_v_mps == low.sigma_u_mps


def _gusts(seed: int, n: int) -> tuple[DrydenScales, np.ndarray]:
    scales = DrydenScales.low_altitude(1.5, 0.5)
    rng = np.random.default_rng(seed)
    turbulence = DrydenTurbulence(scales, 1.0, DT_S, rng)
    noise = rng.normal(size=(n, DrydenTurbulence.NOISE_WIDTH)).tolist()
    return scales, np.array([turbulence.step(row) for row in noise])


def test_dryden_turbulence_has_the_standard_s_variance_and_spectrum():
    scales, w = _gusts(1, 250_000)
    assert w[:, 2].std() == pytest.approx(scales.sigma_w_mps, rel=0.05)  # L_w / V = 1.5 s: 670 correlation times
    freq_hz, psd_per_hz = signal.welch(w[:, 2], fs=1 / DT_S, nperseg=4096)
    omega = 2 * np.pi * freq_hz
    expected = dryden_psd(omega, scales.sigma_w_mps, scales.length_w_m, 1.0, longitudinal=False)
    band = (freq_hz > 0.1) & (freq_hz < 20)
    ratio = psd_per_hz[band] / (2 * np.pi) / expected[band]  # per Hz -> per rad/s
    assert np.median(ratio) == pytest.approx(1.0, abs=0.1)
    assert np.all((ratio > 0.5) & (ratio < 2.0))
    total = np.trapezoid(dryden_psd(np.linspace(0, 2000, 400_001), 1.0, 11.0, 1.0, longitudinal=True), dx=2000 / 400_000)
    assert total == pytest.approx(1.0, abs=0.01)  # the spectrum integrates to sigma^2


def test_turbulence_is_seeded():
    assert np.array_equal(_gusts(3, 500)[1], _gusts(3, 500)[1])
    assert not np.array_equal(_gusts(3, 500)[1], _gusts(4, 500)[1])


def test_ground_effect_is_cheeseman_bennett():
    r = 0.07
    assert ground_effect_factor(r, r) == pytest.approx(1 / (1 - 1 / 16))
    assert ground_effect_factor(2 * r, r) == pytest.approx(1 / (1 - 1 / 64))
    assert ground_effect_factor(3.0, r) == pytest.approx(1.0, abs=1e-4)
    assert ground_effect_factor(0.0, r) == ground_effect_factor(0.5 * r, r)  # held below R/2, where the fit ends


def test_wall_suction_falls_with_the_square_of_the_distance():
    r, c = 0.07, 0.06
    assert wall_suction_n(2 * r, 1.0, c, r) == pytest.approx(c / 4)  # 1.5 % at one rotor diameter
    assert wall_suction_n(4 * r, 1.0, c, r) == pytest.approx(wall_suction_n(2 * r, 1.0, c, r) / 4)
    wall = WallGeometry.from_lists([2.0, 2.0], [0.0, 20.0])
    distance = WallDistance(wall)
    assert distance.of(-0.5, -0.3) == pytest.approx((0.3, 0.0, 1.0))
    d, nx, ny = distance.of(1.0, -0.8)
    assert (nx, ny) == pytest.approx((np.sin(np.radians(20)), np.cos(np.radians(20))))
    assert d == pytest.approx((0.8 - np.tan(np.radians(20)) * 1.0) * np.cos(np.radians(20)))


def test_motor_scatter_statistics():
    rng = np.random.default_rng(5)
    k = np.array([MotorImperfection.drawn(0.02, 0.01, rng).coefficients for _ in range(5000)]).ravel()
    assert k.mean() == pytest.approx(1.0, abs=0.002)
    assert k.std() == pytest.approx(0.02, rel=0.05)


def test_disturbances_push_a_hovering_drone_and_the_ideal_world_does_not():
    flat = load_scenario("flat")
    dist = Disturbances(flat.disturbances, flat.wall_geometry(), DT_S, np.random.default_rng(1), world.ARM_LENGTH_M)
    factors = np.array([(dist.advance(), dist.thrust_factors(1.5))[1] for _ in range(2000)])
    assert np.allclose(factors.mean(0), dist.motors.coefficients, atol=0.002)
    assert factors.std(0) == pytest.approx([0.01] * 4, rel=0.1)
    assert np.mean(dist.thrust_factors(0.04)) > 1.1  # on the pad: ground effect
    fx, fy = dist.wall_force_w_n(0.0, -0.3, 4.4)
    assert fx == 0.0 and 0 < fy < 0.05  # toward the wall (+y_w), a few hundredths of a newton

    def drift(section) -> float:
        vehicle = SimVehicle(world.Placement(0.0, -1.1, 0.0), seed=2, battery=BatteryParams(flat.battery.capacity_mah),
                             wall=flat.wall_geometry(), disturbances=section)
        vehicle.data.qpos[2] = 1.5
        hover = world.DRONE_MASS_KG * 9.80665 / 4 / world.MAX_THRUST_PER_MOTOR_N
        start = vehicle.true_pose_w()[0]
        for _ in range(250):
            vehicle.write_motors([hover] * 4)
            vehicle.step(DT_S)
        return float(np.linalg.norm((vehicle.true_pose_w()[0] - start)[:2]))

    ideal = flat.overridden("disturbances", enabled=False).disturbances
    assert drift(ideal) < 1e-6  # level, nominal thrust, still air: it only sinks or rises
    assert drift(flat.disturbances) > 1e-3


def test_paint_at_centroid_is_the_force_weighted_touch():
    paint = PaintRecorder(at_centroid=True)
    assert paint.observe(1.000, np.array([0.0, 0.0, 1.0]), "wall0", 1.0).opened == [paint.marks[0]]
    assert paint.observe(1.002, np.array([0.01, 0.0, 1.0]), "wall0", 3.0).opened == []
    assert paint.finished(1.5).final == []  # a rebound may still come
    # a bounce 3.75 cm from the wet blot's centre: the blots (2 cm radius) overlap, the same mark
    assert not paint.observe(1.3, np.array([0.045, 0.0, 1.0]), "wall0", 4.0).opened
    final = paint.finished(2.31).final
    assert len(final) == 1 and final[0].pos_w == pytest.approx([0.02625, 0.0, 1.0]) and final[0].time_s == 1.0
    assert paint.finished(2.5).final == [] and len(paint.marks) == 1
    assert paint.observe(3.0, np.array([0.03, 0.0, 1.0]), "wall0", 1.0).opened and len(paint.marks) == 2
    # a touch 5 cm away while that one is still open: the first is final (published), a new one begins
    events = paint.observe(3.5, np.array([0.08, 0.0, 1.0]), "wall0", 1.0)
    assert events.final == [paint.marks[1]] and events.opened == [paint.marks[2]]
    first = PaintRecorder()
    events = first.observe(1.0, np.array([0.0, 0.0, 1.0]))
    assert events.opened == events.final == [first.marks[0]]
    assert first.observe(1.002, np.array([0.01, 0.0, 1.0])).opened == [] and first.marks[0].pos_w[0] == 0.0