"""The airframe as the autopilot is configured for it (as a PX4 airframe file): nominal values, never
read from the simulation.  The simulated AR.Drone 2.0 class quadrotor (sim_bridge/world.py) is
built to these today; tests/test_inputs.py checks that the two agree."""
from __future__ import annotations

from autopilot.hal import AirframeParams

NOMINAL_AIRFRAME = AirframeParams(
    mass_kg=0.45,
    arm_length_m=0.09,  # quad X: motors at (+-a, +-a)
    max_thrust_per_motor_n=2.6,
    yaw_torque_per_thrust_m=0.016,
    inertia_kgm2=(2.4e-3, 2.4e-3, 4.5e-3),
)
