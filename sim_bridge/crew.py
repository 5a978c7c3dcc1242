"""The ground crew: swaps the battery (and refills the paint) once the drone has sat disarmed and still for
the swap time, wherever it came down, and puts it back upright on its pad with a seeded scatter (a new
operator placement).  Only on the pad, a drone that a battery failsafe landed near the wall was never
swapped: the run waited for its wall-clock timeout (seen with a 150 mAh pack, 1.0-1.7 m from the pad).
A drone tipped over is swapped too: the crew's move is not seen by the IMU, and the autopilot realigns
its attitude estimate on the pad before it lets itself be armed (autopilot/vision_source.py).

"Still" is judged over the swap time, by how far the drone moved, not tick by tick: in the rough world a drone
that came down with its hull over the pad's edge rocks in the gusts (its rate above the tick-by-tick threshold
for a few ms now and then), and a crew that restarted its wait at every such tick never came (seen: Table 1
+0 best+vo seed 1 at d5bfe41 waited 900 s beside the pad, and the mission failed with 36 dots to go)."""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

from sim_bridge.vehicle import SimVehicle

SWAP_BELOW_FRACTION = 0.9  # the crew only swaps a pack that has been used
STILL_DRIFT_M, STILL_TURN_RAD = 0.02, 0.05  # moved and turned less than these over the swap time: it lies there


class GroundCrew:
    def __init__(self, vehicle: SimVehicle, swap_time_s: float, placement_scatter_m: float,
                 rng: np.random.Generator, status_text: Callable[[int, str], None]):
        """``swap_time_s`` < 0: the crew never comes; ``placement_scatter_m``: 1 sigma, and x50 in degrees."""
        self.vehicle = vehicle
        self.swap_time_s = swap_time_s
        self.placement_scatter_m = placement_scatter_m
        self.rng = rng
        self.status_text = status_text
        self._watch: tuple[float, np.ndarray, np.ndarray] | None = None  # since when, and the pose then
        self.swaps = 0

    def step(self, armed: bool) -> None:
        v = self.vehicle
        if armed or v.battery.remaining_fraction() >= SWAP_BELOW_FRACTION or self.swap_time_s < 0:
            self._watch = None
            return
        if self._watch is None:
            if v.at_rest():  # it has come down: the crew starts watching
                self._watch = (v.time_s(), *v.true_pose_w())
            return
        since_s, position0_w, r0_w_flu = self._watch
        if v.time_s() - since_s < self.swap_time_s:
            return
        position_w, r_w_flu = v.true_pose_w()
        cos_turn = (float(np.trace(r0_w_flu.T @ r_w_flu)) - 1.0) / 2.0
        self._watch = None
        if np.linalg.norm(position_w - position0_w) >= STILL_DRIFT_M or cos_turn <= math.cos(STILL_TURN_RAD):
            return  # still moving: watch again
        v.battery.swap()
        self.swaps += 1
        sigma = self.placement_scatter_m
        dx, dy = self.rng.normal(0.0, sigma, 2)
        v.place_on_pad(dx, dy, math.radians(self.rng.normal(0.0, sigma * 50.0)))
        self.status_text(6, "Battery swapped, paint refilled")
