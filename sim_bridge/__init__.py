"""Vehicle simulator: MuJoCo physics, sensors, wall, paint, battery, clock.

Hosts the autopilot through :class:`autopilot.hal.VehicleHal`.
"""
