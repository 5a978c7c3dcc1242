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

BUILTIN = ("flat", "open")


class ScenarioError(ValueError):
    pass


@dataclass(frozen=True)
class Scenario:
    name: str
    values: dict[str, dict[str, float | bool]]  # section -> key -> value

    def section(self, name: str) -> dict[str, float | bool]:
        return dict(self.values[name])

    def get(self, section: str, key: str):
        return self.values[section][key]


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
            expected = type(base[section][key])
            if expected is float and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)
            if not isinstance(value, expected):
                raise ScenarioError(f"{path}: [{section}] {key}: expected {expected.__name__}, got {value!r}")
            merged[section][key] = value
    return Scenario(spec if spec in BUILTIN else path.stem, merged)
