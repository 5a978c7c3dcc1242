"""Where a result comes from: the code (commit, dirty tree), the packages, the inputs.

Every ``report.json`` carries a provenance record; ``tools.campaign`` reuses a
finished run only when the record matches what it would run now (same code,
same packages, same arguments, same effective scenario and drawing).
"""
from __future__ import annotations

import functools
import hashlib
import json
import subprocess
from dataclasses import asdict
from importlib import metadata
from pathlib import Path

from dotpaint.scenario import Scenario

REPO = Path(__file__).resolve().parents[1]
CODE = ("dotpaint", "autopilot", "sim_bridge", "mission", "tools", "pyproject.toml")  # what a run executes
PACKAGES = ("dotpaint", "numpy", "mujoco", "pymavlink", "fastcrc", "filterpy", "eclipse-zenoh")


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(REPO), *args], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout if out.returncode == 0 else None


@functools.lru_cache(maxsize=1)
def code_provenance() -> dict:
    """The code that runs: git commit, whether its code (:data:`CODE`; not the README, results or
    tests) differs from it (and a hash of how), packages.

    A dirty tree's hash covers the diff of tracked files and the content of
    untracked ones, so two runs of the same uncommitted code still match.
    """
    commit = (_git("rev-parse", "HEAD") or "unknown").strip()
    status = _git("status", "--porcelain", "--", *CODE) or ""
    dirty = bool(status.strip())
    diff_sha256 = None
    if dirty:
        h = hashlib.sha256((_git("diff", "HEAD", "--", *CODE) or "").encode())
        for line in sorted(status.splitlines()):
            if line.startswith("??"):
                path = REPO / line[3:].strip()
                for f in sorted(path.rglob("*") if path.is_dir() else [path]):
                    if f.is_file():
                        h.update(str(f.relative_to(REPO)).encode() + f.read_bytes())
        diff_sha256 = h.hexdigest()
    packages = {}
    for name in PACKAGES:
        try:
            packages[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            packages[name] = None
    return {"commit": commit, "dirty": dirty, "diff_sha256": diff_sha256, "packages": packages}


def sha256_of_file(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def scenario_sha256(scenario: Scenario) -> str:
    """Hash of the effective scenario (file merged over flat.toml, command-line values applied)."""
    return hashlib.sha256(json.dumps(asdict(scenario), sort_keys=True, default=str).encode()).hexdigest()


PLACE_ARGS = ("instance", "out", "quiet", "timeout", "no_plots")  # where and how a run is watched, not what it computes
HASHED_PATH_ARGS = ("drawing", "scenario")  # where an input file was: its content is in drawing_ / scenario_sha256


def same_run(recorded: dict | None, expected: dict) -> bool:
    """Whether a report's provenance is the run ``expected`` describes: same code (commit, tree,
    packages), same arguments apart from :data:`PLACE_ARGS` (and input paths: a worker of another
    host reads its copy of the drawing), same scenario and drawing content."""
    if not recorded:
        return False
    def what(record: dict) -> dict:
        args = {k: v for k, v in record.get("run_args", {}).items() if k not in PLACE_ARGS + HASHED_PATH_ARGS}
        return {**{k: v for k, v in record.items() if k != "run_args"}, "run_args": args}
    return what(recorded) == what(expected)


def run_provenance(run_args: dict, scenario: Scenario, drawing: str | Path) -> dict:
    """The record a run's report.json carries: the code, every argument (after the scenario's defaults
    filled them in), the effective scenario and the drawing."""
    return {**code_provenance(), "run_args": dict(run_args), "scenario_sha256": scenario_sha256(scenario),
            "drawing_sha256": sha256_of_file(drawing)}
