"""Where a result comes from: the code (commit, dirty tree), the packages, the inputs.

Every ``report.json`` carries a provenance record; ``tools.campaign`` reuses a
finished run only when the record matches what it would run now (same code,
same packages, same arguments, same effective scenario and drawing).  "Same
code" is the content of what a run executes (:data:`RUN_CODE_PATHSPEC`, as git
blobs), not the commit: a commit of results, notes, tests or campaign tools
leaves every finished run valid at the new HEAD, and a run is made again as soon
as one line of its code moves.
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
# ...except the tools that schedule, compare, tabulate or time runs (a change of the record a run writes shows
# in the record itself: these files cannot make a finished run's numbers stale)
NOT_RUN_CODE = tuple(f"tools/{name}.py" for name in (
    "bench_rtf", "calibrate", "calibrate_tracker", "campaign", "campaign_report", "compare_tables", "engine",
    "instances", "frame_costs", "make_drawing", "proc_sampler", "provenance", "random_walls", "scorecard"))
RUN_CODE_PATHSPEC = CODE + tuple(f":(exclude){path}" for path in NOT_RUN_CODE)
PACKAGES = ("dotpaint", "numpy", "numba", "llvmlite", "mujoco", "pymavlink", "fastcrc", "filterpy", "eclipse-zenoh")


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(REPO), *args], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout if out.returncode == 0 else None


@functools.lru_cache(maxsize=1)
def code_provenance() -> dict:
    """The code that runs: git commit, whether its code (:data:`RUN_CODE_PATHSPEC`; not the README,
    results, tests or campaign tools) differs from it (and a hash of how), packages.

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


@functools.lru_cache(maxsize=64)
def code_tree_sha256(commit: str) -> str | None:
    """The content of the run's code at ``commit`` (a hash of the blob ids of :data:`RUN_CODE_PATHSPEC`);
    None: git does not know the commit (a record from a history this clone lacks)."""
    listing = _git("ls-tree", "-r", commit, "--", *CODE) if commit and commit != "unknown" else None
    if not listing:
        return None
    run_code = [line for line in listing.splitlines() if line.split("\t", 1)[1] not in NOT_RUN_CODE]
    return hashlib.sha256("\n".join(run_code).encode()).hexdigest()


def same_code(recorded: dict, expected: dict) -> bool:
    """Whether two records ran the same code: the same run code (:func:`code_tree_sha256`, any commits), the same
    uncommitted change on top (a dirty tree's diff is relative to its commit: then the commit too)."""
    if recorded.get("dirty") or expected.get("dirty"):
        return all(recorded.get(k) == expected.get(k) for k in ("commit", "dirty", "diff_sha256"))
    if recorded.get("commit") == expected.get("commit"):
        return True
    tree = code_tree_sha256(recorded.get("commit", ""))
    return tree is not None and tree == code_tree_sha256(expected.get("commit", ""))


def sha256_of_file(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def scenario_sha256(scenario: Scenario) -> str:
    """Hash of the effective scenario (file merged over flat.toml, command-line values applied): its values,
    not where its file was (``source``: another clone or another host's copy is the same scenario)."""
    values = {k: v for k, v in asdict(scenario).items() if k != "source"}
    return hashlib.sha256(json.dumps(values, sort_keys=True, default=str).encode()).hexdigest()


CODE_KEYS = ("commit", "dirty", "diff_sha256")  # compared by :func:`same_code`
PLACE_ARGS = ("instance", "out", "quiet", "timeout", "no_plots")  # where and how a run is watched, not what it computes
HASHED_PATH_ARGS = ("drawing", "scenario")  # where an input file was: its content is in drawing_ / scenario_sha256


def same_run(recorded: dict | None, expected: dict) -> bool:
    """Whether a report's provenance is the run ``expected`` describes: same code (:func:`same_code`),
    same packages, same arguments apart from :data:`PLACE_ARGS` (and input paths: a worker of another
    host reads its copy of the drawing), same scenario and drawing content."""
    if not recorded:
        return False
    def what(record: dict) -> dict:
        args = {k: v for k, v in record.get("run_args", {}).items() if k not in PLACE_ARGS + HASHED_PATH_ARGS}
        return {**{k: v for k, v in record.items() if k not in ("run_args",) + CODE_KEYS}, "run_args": args}
    return same_code(recorded, expected) and what(recorded) == what(expected)


def run_provenance(run_args: dict, scenario: Scenario, drawing: str | Path) -> dict:
    """The record a run's report.json carries: the code, every argument (after the scenario's defaults
    filled them in), the effective scenario and the drawing."""
    return {**code_provenance(), "run_args": dict(run_args), "scenario_sha256": scenario_sha256(scenario),
            "drawing_sha256": sha256_of_file(drawing)}
