"""The ground crew: swaps the battery (and refills the paint) once the drone has sat disarmed and still for
the swap time, wherever it came down, and puts it back upright on its pad with a seeded scatter (a new
operator placement).  Only on the pad, a drone that a battery failsafe landed near the wall was never
swapped: the run waited for its wall-clock timeout (seen with a 150 mAh pack, 1.0-1.7 m from the pad).
A drone tipped over is swapped too: the crew's move is not seen by the IMU, and the autopilot realigns
its attitude estimate on the pad before it lets itself be armed (autopilot/vision_source.py)."""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

from sim_bridge.vehicle import SimVehicle

SWAP_BELOW_FRACTION = 0.9  # the crew only swaps a pack that has been used


class GroundCrew:
    def __init__(self, vehicle: SimVehicle, swap_time_s: float, placement_scatter_m: float,
                 rng: np.random.Generator, status_text: Callable[[int, str], None]):
        """``swap_time_s`` < 0: the crew never comes; ``placement_scatter_m``: 1 sigma, and x50 in degrees."""
        self.vehicle = vehicle
        self.swap_time_s = swap_time_s
        self.placement_scatter_m = placement_scatter_m
        self.rng = rng
        self.status_text = status_text
        self._idle_since_s: float | None = None

    def step(self, armed: bool) -> None:
        v = self.vehicle
        waiting = (not armed and v.battery.remaining_fraction() < SWAP_BELOW_FRACTION and v.at_rest()
                   and self.swap_time_s >= 0)
        if not waiting:
            self._idle_since_s = None
        elif self._idle_since_s is None:
            self._idle_since_s = v.time_s()
        elif v.time_s() - self._idle_since_s >= self.swap_time_s:
            v.battery.swap()
            sigma = self.placement_scatter_m
            dx, dy = self.rng.normal(0.0, sigma, 2)
            v.place_on_pad(dx, dy, math.radians(self.rng.normal(0.0, sigma * 50.0)))
            self._idle_since_s = None
            self.status_text(6, "Battery swapped, paint refilled")
