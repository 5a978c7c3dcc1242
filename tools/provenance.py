"""Where a result comes from: the code (commit, dirty tree), the packages, the inputs.

Every ``report.json`` carries a provenance record.  Whether a finished run still holds at other code is not
decided here by the code's text but by its behaviour (``tools.lab.golden``): ``tools.lab.campaign`` reuses a
run whose inputs are those it would run now (:func:`same_inputs`) and whose behaviour stamp is the code's now.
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
# what a run executes: its "dirty" says whether this differs from the commit (not the README, results, tests
# or the lab, which schedules and tabulates runs)
RUN_CODE_PATHSPEC = ("dotpaint", "autopilot", "sim_bridge", "mission", "tools", "pyproject.toml", ":(exclude)tools/lab")
PACKAGES = ("dotpaint", "numpy", "numba", "llvmlite", "mujoco", "pymavlink", "fastcrc", "filterpy", "eclipse-zenoh")


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(REPO), *args], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout if out.returncode == 0 else None


@functools.lru_cache(maxsize=1)
def code_provenance() -> dict:
    """The code that runs: git commit, whether its code (:data:`RUN_CODE_PATHSPEC`) differs from it (and a
    hash of how), packages.

    A dirty tree's hash covers the diff of tracked files and the content of
    untracked ones, so two runs of the same uncommitted code still match.
    """
    commit = (_git("rev-parse", "HEAD") or "unknown").strip()
    status = _git("status", "--porcelain", "--", *RUN_CODE_PATHSPEC) or ""
    dirty = bool(status.strip())
    diff_sha256 = None
    if dirty:
        h = hashlib.sha256((_git("diff", "HEAD", "--", *RUN_CODE_PATHSPEC) or "").encode())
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
    """Hash of the effective scenario (file merged over flat.toml, command-line values applied): its values,
    not where its file was (``source``: another clone or another host's copy is the same scenario)."""
    values = {k: v for k, v in asdict(scenario).items() if k != "source"}
    return hashlib.sha256(json.dumps(values, sort_keys=True, default=str).encode()).hexdigest()


CODE_KEYS = ("commit", "dirty", "diff_sha256")  # which code: not an input (its behaviour is, tools.lab.golden)
PLACE_ARGS = ("instance", "out", "quiet", "timeout", "no_plots")  # where and how a run is watched, not what it computes
HASHED_PATH_ARGS = ("drawing", "scenario")  # where an input file was: its content is in drawing_ / scenario_sha256


def same_inputs(recorded: dict | None, expected: dict) -> bool:
    """Whether a report's provenance is the run ``expected`` describes, whatever code made it: same packages,
    same arguments apart from :data:`PLACE_ARGS` (and input paths: a worker of another host reads its copy of
    the drawing), same scenario and drawing content."""
    if not recorded:
        return False
    def what(record: dict) -> dict:
        args = {k: v for k, v in record.get("run_args", {}).items() if k not in PLACE_ARGS + HASHED_PATH_ARGS}
        return {**{k: v for k, v in record.items() if k not in ("run_args",) + CODE_KEYS}, "run_args": args}
    return what(recorded) == what(expected)


def run_provenance(run_args: dict, scenario: Scenario, drawing: str | Path) -> dict:
    """The record a run's report.json carries: the code, every argument (after the scenario's defaults
    filled them in), the effective scenario and the drawing."""
    return {**code_provenance(), "run_args": dict(run_args), "scenario_sha256": scenario_sha256(scenario),
            "drawing_sha256": sha256_of_file(drawing)}
