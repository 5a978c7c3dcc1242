"""A LiPo pack drained by motor electrical power."""
from __future__ import annotations

from dataclasses import dataclass

from collections.abc import Sequence

from autopilot.hal import BatterySample


@dataclass(frozen=True)
class BatteryParams:
    capacity_mah: float  # from the scenario ([battery] capacity_mah): its one home
    cells: int = 3
    full_cell_v: float = 4.2
    empty_cell_v: float = 3.5
    internal_resistance_ohm: float = 0.05
    hover_power_w: float = 60.0  # electrical power at hover thrust (AR.Drone 2 ~ 60 W)
    hover_fraction: float = 0.42  # motor command at hover


class Battery:
    def __init__(self, params: BatteryParams):
        self.params = params
        self.consumed_mah = 0.0
        self.current_a = 0.0

    def set_remaining(self, fraction: float) -> None:
        """Start with a partly used pack (``dotpaint sim --battery-start``)."""
        self.consumed_mah = (1.0 - fraction) * self.params.capacity_mah

    def remaining_fraction(self) -> float:
        return max(0.0, 1.0 - self.consumed_mah / self.params.capacity_mah)

    def open_circuit_v(self, remaining_fraction: float | None = None) -> float:
        p = self.params
        fraction = self.remaining_fraction() if remaining_fraction is None else remaining_fraction
        return p.cells * (p.empty_cell_v + (p.full_cell_v - p.empty_cell_v) * fraction)

    def drain(self, motor_fractions: Sequence[float], dt_s: float) -> None:
        p = self.params
        # Rotor power grows with thrust^1.5 (momentum theory); thrust ~ command.
        hover, load = p.hover_fraction, 0.0
        for m in motor_fractions:  # a loop, not a generator: this runs at 250 Hz
            load += (min(max(m, 0.0), 1.0) / hover) ** 1.5
        power_w = p.hover_power_w / 4.0 * load
        self.current_a = power_w / max(self.open_circuit_v(), 1.0)
        self.consumed_mah += self.current_a * dt_s / 3.6

    def swap(self) -> None:
        self.consumed_mah = 0.0

    def sample(self) -> BatterySample:
        remaining = self.remaining_fraction()  # once: the autopilot reads a sample every tick
        voltage = self.open_circuit_v(remaining) - self.current_a * self.params.internal_resistance_ohm
        return BatterySample(voltage, self.current_a, self.consumed_mah, remaining, self.params.cells)
