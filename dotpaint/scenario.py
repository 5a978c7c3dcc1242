"""Scenario files (TOML): every parameter of the simulated world in one place.

``flat`` and ``open`` are built in (``dotpaint/data/scenarios``); any other
value is a path to a file read *over* ``flat.toml``, so it needs only the
keys it changes.  Unknown sections or keys and wrong types are refused with
the file, section and key named.
"""
from __future__ import annotations

import tomllib
import json
from dataclasses import dataclass, fields, replace
from importlib import resources
from pathlib import Path
from typing import Any, cast

from dotpaint.choices import WallModel, values
from dotpaint.wall import PROJECTIONS, WallGeometry

BUILTIN = ("flat", "open", "wall3-m10-0-p10", "wall3-m15-0-p15", "wall3-p10-0-p10", "wall3-m10-0-m10")


class ScenarioError(ValueError):
    pass


@dataclass(frozen=True)
class WorldSection:
    walls: bool  # false: no wall (the "open" scenario)


@dataclass(frozen=True)
class WallSection:
    segment_widths_m: list[float]
    segment_angles_deg: list[float]
    model: str  # what the operator tells the mission computer: flat | segments
    projection: str  # viewer | fresco


@dataclass(frozen=True)
class PlacementSection:
    gamma_deg: float
    delta_x_m: float
    delta_y_m: float


@dataclass(frozen=True)
class BatterySection:
    capacity_mah: float
    swap_time_s: float
    placement_scatter_m: float


@dataclass(frozen=True)
class ImuSection:
    accel_noise_mps2: float
    accel_bias_mps2: float
    gyro_noise_radps: float
    gyro_bias_radps: float


@dataclass(frozen=True)
class VoSection:
    rate_hz: float
    latency_s: float
    noise_m: float
    noise_yaw_deg: float
    drift_m_per_sqrt_s: float
    drift_yaw_deg_per_sqrt_s: float
    scale_sigma: float
    loss_rate_per_s: float
    loss_min_s: float
    loss_max_s: float


@dataclass(frozen=True)
class DisturbancesSection:
    """The rough world (sim_bridge/disturbances.py); ``enabled = false`` is the ideal world."""

    enabled: bool
    turbulence_sigma_w_mps: float
    turbulence_height_m: float
    turbulence_convection_mps: float
    ground_effect: bool
    wall_effect_coefficient: float
    motor_thrust_scatter: float
    motor_thrust_noise: float
    paint_at_centroid: bool


SECTIONS = {"world": WorldSection, "wall": WallSection, "placement": PlacementSection, "battery": BatterySection,
            "imu": ImuSection, "vo": VoSection, "disturbances": DisturbancesSection}


@dataclass(frozen=True)
class Scenario:
    """Every world parameter, typed, one frozen dataclass per section of the file."""

    name: str
    source: str  # the file the values were read from, for error messages
    world: WorldSection
    wall: WallSection
    placement: PlacementSection
    battery: BatterySection
    imu: ImuSection
    vo: VoSection
    disturbances: DisturbancesSection

    def wall_geometry(self) -> WallGeometry:
        try:
            return WallGeometry.from_lists(self.wall.segment_widths_m, self.wall.segment_angles_deg)
        except ValueError as exc:
            raise ScenarioError(f"{self.source}: [wall] {exc}") from None

    def overridden(self, section: str, **values) -> "Scenario":
        """The scenario with command-line values over the file's (None: the file's); the one place
        options meet the file."""
        given = {key: value for key, value in values.items() if value is not None}
        return replace(self, **{section: replace(getattr(self, section), **given)}) if given else self


def _check_value(path: Path, section: str, key: str, value: Any, expected: type):
    if expected is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, expected):
        raise ScenarioError(f"{path}: [{section}] {key}: expected {expected.__name__}, got {value!r}")
    if expected is list:
        items = cast(list[Any], value)  # isinstance above narrowed it to ``object``
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in items):
            raise ScenarioError(f"{path}: [{section}] {key}: expected a list of numbers, got {value!r}")
        value = [float(v) for v in items]
    if section == "disturbances" and expected is float and value < 0:
        raise ScenarioError(f"{path}: [{section}] {key}: must be >= 0, got {value!r}")
    choices = {("wall", "model"): values(WallModel), ("wall", "projection"): PROJECTIONS}.get((section, key))
    if choices is not None and value not in choices:
        raise ScenarioError(f"{path}: [{section}] {key}: {value!r} is not one of {', '.join(choices)}")
    return value


def builtin_path(name: str) -> Path:
    """The file of a built-in scenario (flat, open, wall3-...)."""
    return Path(str(resources.files("dotpaint") / "data" / "scenarios" / f"{name}.toml"))


def _read(path: Path) -> dict:
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read scenario: {exc.strerror}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: {exc}") from exc


def load_scenario(spec: str) -> Scenario:
    base = _read(builtin_path("flat"))
    if spec == "flat":
        return _typed("flat", "flat.toml", base)
    path = builtin_path(spec) if spec in BUILTIN else Path(spec)
    override = _read(path)
    merged = {section: dict(keys) for section, keys in base.items()}
    for section, keys in override.items():
        if section not in base or not isinstance(keys, dict):
            raise ScenarioError(f"{path}: unknown section [{section}] (known: {', '.join(sorted(base))})")
        for key, value in keys.items():
            if key not in base[section]:
                raise ScenarioError(f"{path}: [{section}] {key}: unknown key")
            merged[section][key] = _check_value(path, section, key, value, type(base[section][key]))
    scenario = _typed(spec if spec in BUILTIN else path.stem, str(path), merged)
    scenario.wall_geometry()  # refuse a bad wall before anything starts
    return scenario


def _typed(name: str, source: str, values: dict) -> Scenario:
    return Scenario(name, source, **{section: cls(**values[section]) for section, cls in SECTIONS.items()})


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)  # the shortest text that reads back as the same float
    if isinstance(value, str):
        return json.dumps(value)
    return "[" + ", ".join(_toml_value(v) for v in value) + "]"


def scenario_toml(scenario: Scenario) -> str:
    """The whole scenario as a file :func:`load_scenario` reads back to equal values: what ``dotpaint run``
    hands every process, so that none resolves the options again."""
    lines = [f"# dotpaint scenario {scenario.name}: every value resolved (from {scenario.source} and the run's options)"]
    for section, cls in SECTIONS.items():
        lines.append(f"\n[{section}]")
        values = getattr(scenario, section)
        lines += [f"{f.name} = {_toml_value(getattr(values, f.name))}" for f in fields(cls)]
    return "\n".join(lines) + "\n"
