"""Real PX4 SITL (``../shared/px4-sitl`` or ``$DOTPAINT_PX4_DIR``) flying the painting mission in the MuJoCo world.

Skipped, with the reason, where no PX4 build is found.  Each test owns its instance (PX4's ``-i`` and every
port through dotpaint/ports.py); the world runs at a speed factor real PX4 and the mission computer keep up
with on 2 cores.
"""
from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import pytest

from conftest import FIXTURES, run_dotpaint_all
from dotpaint.px4 import PX4_DIR_ENV, Px4NotFound, find_px4_dir
from dotpaint.bus import MissionPhase

SHARED_PX4 = Path(__file__).resolve().parents[2] / "shared" / "px4-sitl"
SPEED = "2"


def px4_dir() -> str:
    try:
        return str(find_px4_dir(os.environ.get(PX4_DIR_ENV) or (SHARED_PX4 if SHARED_PX4.is_dir() else None)))
    except Px4NotFound as exc:
        pytest.skip(f"no PX4 SITL build: {exc}")


pytestmark = pytest.mark.xdist_group("test_px4_sitl")  # the PX4 flights share a worker: PX4 runs in real time


@pytest.fixture(scope="module")
def px4_runs(tmp_path_factory):
    """Two missions at once: the three-dot drawing in gt, and the same with the mission computer killed in its
    first approach (it resumes from its journal against the same PX4)."""
    root = tmp_path_factory.mktemp("px4")
    common = ["run", "--autopilot", "px4", "--px4-dir", px4_dir(), "--speed", SPEED, "--estimator", "best",
              "--drawing", str(FIXTURES / "three_dots.csv"), "--seed", "1", "--no-plots", "--quiet",
              "--timeout", "400"]
    procs = run_dotpaint_all([[*common, "--instance", "40", "--out", str(root / "gt")],
                              [*common, "--instance", "41", "--out", str(root / "kill"),
                               "--fault", "kill-mission@approach"]], timeout=600)
    return {"gt": (procs[0], root / "gt"), "kill": (procs[1], root / "kill")}


def _assert_every_dot_once(proc, out: Path) -> dict:
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = list(csv.DictReader(open(out / "dots.csv")))
    assert rows and all(r["painted"] == "1" for r in rows)
    report = json.loads((out / "report.json").read_text())
    assert report["dots_planned"] == report["dots_painted"] == len(rows)
    assert report["stray_marks"] == 0 and report["phase"] == MissionPhase.COMPLETE and report["autopilot"] == "px4"
    return report


def test_px4_paints_every_dot_once_and_leaves_its_log(px4_runs):
    proc, out = px4_runs["gt"]
    report = _assert_every_dot_once(proc, out)
    assert report["rmse_cm"] < 5.0
    assert list(out.glob("px4-*.ulg")), "PX4's own log is copied into the run folder"


def test_px4_mission_computer_killed_mid_approach_resumes(px4_runs):
    proc, out = px4_runs["kill"]
    report = _assert_every_dot_once(proc, out)
    assert report["mission_restarts"] == 1


def test_px4_refused_without_a_build(tmp_path):
    proc, = run_dotpaint_all([["run", "--autopilot", "px4", "--px4-dir", str(tmp_path), "--out",
                               str(tmp_path / "out"), "--instance", "42"]])
    assert proc.returncode == 2 and "no bin/px4 there" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()
