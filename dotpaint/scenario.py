"""Scenario files (TOML): every parameter of the simulated world in one place.

``flat`` and ``open`` are built in (``dotpaint/data/scenarios``); any other
value is a path to a file read *over* ``flat.toml``, so it needs only the
keys it changes.  Unknown sections or keys and wrong types are refused with
the file, section and key named.
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from dotpaint.wall import PROJECTIONS, WallGeometry

BUILTIN = ("flat", "open", "wall3-m10-0-p10", "wall3-m15-0-p15", "wall3-p10-0-p10", "wall3-m10-0-m10")
WALL_MODELS = ("flat", "segments")


class ScenarioError(ValueError):
    pass


@dataclass(frozen=True)
class Scenario:
    name: str
    values: dict[str, dict[str, float | bool | str | list]]  # section -> key -> value
    source: str = "flat.toml"  # the file the values were read from, for error messages

    def section(self, name: str) -> dict[str, float | bool]:
        return dict(self.values[name])

    def get(self, section: str, key: str):
        return self.values[section][key]

    def wall(self) -> WallGeometry:
        w = self.values["wall"]
        try:
            return WallGeometry.from_lists(w["segment_widths_m"], w["segment_angles_deg"])
        except ValueError as exc:
            raise ScenarioError(f"{self.source}: [wall] {exc}") from None


def _check_value(path: Path, section: str, key: str, value, expected: type):
    if expected is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, expected):
        raise ScenarioError(f"{path}: [{section}] {key}: expected {expected.__name__}, got {value!r}")
    if expected is list:
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            raise ScenarioError(f"{path}: [{section}] {key}: expected a list of numbers, got {value!r}")
        value = [float(v) for v in value]
    choices = {("wall", "model"): WALL_MODELS, ("wall", "projection"): PROJECTIONS}.get((section, key))
    if choices is not None and value not in choices:
        raise ScenarioError(f"{path}: [{section}] {key}: {value!r} is not one of {', '.join(choices)}")
    return value


def _builtin_path(name: str) -> Path:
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
    base = _read(_builtin_path("flat"))
    if spec == "flat":
        return Scenario("flat", base)
    path = _builtin_path(spec) if spec in BUILTIN else Path(spec)
    override = _read(path)
    merged = {section: dict(keys) for section, keys in base.items()}
    for section, keys in override.items():
        if section not in base or not isinstance(keys, dict):
            raise ScenarioError(f"{path}: unknown section [{section}] (known: {', '.join(sorted(base))})")
        for key, value in keys.items():
            if key not in base[section]:
                raise ScenarioError(f"{path}: [{section}] {key}: unknown key")
            merged[section][key] = _check_value(path, section, key, value, type(base[section][key]))
    scenario = Scenario(spec if spec in BUILTIN else path.stem, merged, str(path))
    scenario.wall()  # refuse a bad wall before anything starts
    return scenario
