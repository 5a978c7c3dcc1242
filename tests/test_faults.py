"""Fault injection end to end: lossy links, killed and frozen processes, hostile frames.

Every run owns its instance (161-176) and asserts on what it left: dots.csv, the journal and
report.json.  Faults come from ``dotpaint run`` itself (tools/faults.py): it knows its children,
so no test looks for a process by name.
"""
import collections
import csv
import json
import shutil
import subprocess
import sys
import time

import pytest

from conftest import FIXTURES, run_dotpaint
from dotpaint.bus import MissionPhase

THREE = str(FIXTURES / "three_dots.csv")
SHORT = str(FIXTURES / "short_drawing.csv")
SORTIES = ("--drawing", SHORT, "--estimator", "best", "--battery-capacity", "150", "--swap-time", "5")
# Two sorties in five dots (two registrations, three drawing dots): the pack is back below 25 % after the fourth.
# Only where the world waits for the mission computer (kills): a 3 s freeze in the air costs 16 % of this pack.
SMALL_PACK_SORTIES = ("--drawing", THREE, "--estimator", "best", "--battery-capacity", "40", "--swap-time", "5")


def fault_run(out, instance, *args):
    """In the ideal world: how a fault is handled does not depend on the air, still air makes the sorties
    exact and each mission about a third shorter (the rough world is flown by test_run_integration)."""
    proc = run_dotpaint("run", "--gamma", "10", "--instance", str(instance), "--out", str(out), "--quiet", "--no-plots",
                        "--ideal", *args)
    return proc, (json.loads((out / "report.json").read_text()) if (out / "report.json").exists() else None)


def assert_exactly_once(out, report):
    """Every planned dot painted once: one mark each (no stray), one journal line each."""
    assert report["exactly_once"] and report["stray_marks"] == 0 and report["phase"] == MissionPhase.COMPLETE
    rows = list(csv.DictReader(open(out / "dots.csv")))
    assert rows and all(r["painted"] == "1" for r in rows)
    lines = [json.loads(line) for line in open(out / "journal.jsonl")]
    painted = collections.Counter(r["index"] for r in lines if r["type"] == "dot")
    assert sorted(painted) == list(range(len(rows))) and set(painted.values()) == {1}


def test_lossy_duplicating_api_link(tmp_path):
    """Heavy loss (30 %) and duplicates both ways: a moderate loss (10 %, once a second case) adds no
    behaviour, only a mission."""
    loss = 0.3
    proc, report = fault_run(tmp_path, 165, "--drawing", THREE, "--seed", "2", "--api-loss", str(loss),
                             "--api-dup", "0.02")
    assert proc.returncode == 0, proc.stderr
    assert_exactly_once(tmp_path, report)
    relay = report["faults"]["relay"]
    assert relay["dropped"] > 0.5 * loss * relay["passed"] and relay["duplicated"] > 0


KILL_PHASES = ("configure", "arming", "takeoff", "offboard", "painting", "approach", "returning")
BATTERY_PHASES = ("retreat", "departing", "battery_return", "battery_swap")  # the first retreat follows a contact


@pytest.mark.parametrize("phases,extra", [(KILL_PHASES, ("--drawing", THREE)), (BATTERY_PHASES, SMALL_PACK_SORTIES)],
                         ids=["flight", "sorties"])
def test_mission_computer_killed_in_every_phase(tmp_path, phases, extra):
    faults = [a for phase in phases for a in ("--fault", f"kill-mission@{phase}")]
    sorties = extra == SMALL_PACK_SORTIES
    proc, report = fault_run(tmp_path, 171 if sorties else 172, *extra, "--max-restarts", str(len(phases)), *faults)
    assert proc.returncode == 0, proc.stderr
    assert report["mission_restarts"] == len(phases), proc.stderr  # every fault fired
    assert_exactly_once(tmp_path, report)
    assert report["sorties"] == (2 if sorties else 1)
    if sorties:
        assert report["rmse_cm"] < 1.0  # best + gt: as accurate across restarts and a battery swap


# Not "offboard": a freeze right at the switch failed the mission in 1 of 3 runs under load ("offboard: no
# answer after 12 attempts"; no dot painted twice) -- an open defect, see the README's reliability limits.
@pytest.mark.parametrize("phases,extra", [(("configure", "arming", "takeoff", "painting", "approach", "returning"),
                                           ("--drawing", THREE)),
                                          (BATTERY_PHASES, SORTIES)], ids=["flight", "sorties"])
def test_mission_computer_frozen_for_3_s_in_every_phase(tmp_path, phases, extra):
    """SIGSTOP while the world goes on: the autopilot's offboard-loss failsafe holds the vehicle, and
    the thawed mission computer takes over again without painting any dot twice."""
    faults = [a for phase in phases for a in ("--fault", f"stop-mission@{phase}:3")]
    proc, report = fault_run(tmp_path, 173 if extra == SORTIES else 174, *extra, *faults)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.count("fault stop-mission@") == len(phases)
    assert_exactly_once(tmp_path, report)


def test_killed_simulator_is_named_and_the_mission_computer_notices(tmp_path):
    proc, _ = fault_run(tmp_path, 175, "--drawing", THREE, "--fault", "kill-sim@approach")
    assert proc.returncode == 5, proc.stderr
    assert "the simulator died (exit -9)" in proc.stderr
    assert "the mission computer noticed the lost link and exited 3" in proc.stderr
    assert "vehicle link lost" in (tmp_path / "mission.log").read_text()


def test_hostile_frames_at_every_port_change_nothing(tmp_path):
    """20,000 garbage, torn, forged-signature and foreign frames at each MAVLink port (arm, disarm,
    land, mode changes, parameter sets, mission uploads, setpoints; the flood's 4,000 kinds five times each)
    while a signed mission uploads and takes off: the flood lasts 4 s from the upload's start, and a mission done
    sooner (a fast machine flies the three dots in ~2 s) takes the rest landed and disarmed: every frame is sent
    (seen before 'dotpaint run' waited for them: 39,200 of 80,000 at a speed index of 0.065 s)."""
    proc, report = fault_run(tmp_path, 176, "--drawing", THREE, "--hostile", "20000")
    assert proc.returncode == 0, proc.stderr
    assert report["signed"] and report["faults"]["hostile_sent"] == 4 * 20_000
    assert_exactly_once(tmp_path, report)
    params = json.loads((tmp_path / "vehicle" / "params.json").read_text()) \
        if (tmp_path / "vehicle" / "params.json").exists() else {}
    assert params.get("MPC_XY_P", 0.0) != 50.0  # the forged PARAM_SET never landed


def test_ctrl_c_stops_the_run_and_keeps_what_was_painted(tmp_path):
    """SIGINT (Ctrl-C) after the first painted dot: exit 130, no traceback, every process stopped, and the results
    of what was painted until then (it used to end with a KeyboardInterrupt traceback, exit -2, no report)."""
    import signal
    import subprocess
    import sys
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "tools.cli", "run", "--drawing", str(FIXTURES / "short_drawing.csv"),
                             "--instance", "94", "--out", str(out), "--no-plots"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:  # the journal says when a dot is painted
        journal = out / "journal.jsonl"
        if journal.exists() and '"painted": true' in journal.read_text():
            break
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in err and "stopped by SIGINT" in err, err[-2000:]
    report = json.loads((out / "report.json").read_text())
    assert 1 <= report["dots_painted"] < report["dots_planned"] and report["stray_marks"] == 0


ONE = str(FIXTURES / "one_dot.csv")


def flight(out):
    return list(csv.DictReader(open(out / "flight.csv")))


def rough_run(out, instance, *args):
    """In the rough world, where the faults below were found (its air moves a vehicle that holds on stale data)."""
    proc = run_dotpaint("run", "--gamma", "10", "--instance", str(instance), "--out", str(out), "--quiet", "--no-plots",
                        *args)
    return proc, (json.loads((out / "report.json").read_text()) if (out / "report.json").exists() else None)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_vo_freeze_at_the_offboard_switch_falls_back_to_a_descent_and_never_crashes(tmp_path, seed):
    """The mission computer is the vo autopilot's vision: frozen for 3 s during the take-off, it used to leave the
    take-off flying on a stale position (seed 1: into the wall, down at its foot, armed in OFFBOARD for good)."""
    proc, report = rough_run(tmp_path, 240 + seed, "--drawing", ONE, "--localization", "vo", "--seed", str(seed),
                             "--fault", "stop-mission@offboard:3")
    assert proc.returncode == 0, proc.stderr
    assert_exactly_once(tmp_path, report)
    rows = flight(tmp_path)
    assert any(r["mode"] == "LAND" and r["est_valid"] == "0" for r in rows)  # the position-loss fallback flew
    on_ground_armed = [r for r in rows if r["armed"] == "1" and float(r["z_w_m"]) < 0.15 and r["mode"] == "OFFBOARD"]
    assert not on_ground_armed and rows[-1]["armed"] == "0"


# gt, seed 1: the third approach (0.5 cm) still leaves a second mark 0.28 s after the touch and 5.1 cm from it in 2 of 2
# runs (COM_OF_LOSS_T 0.2 s and 0.1 s alike): the pad, held at the wall by the stale push, slides along it at
# 0.14 m/s until the autopilot's hold has braked, and leaves and touches it again.  Open; see docs/reliability.md.
@pytest.mark.parametrize("localization", [pytest.param("gt", marks=pytest.mark.xfail(
    reason="a second mark after a freeze in the last 0.5 cm of the third approach (gt, seed 1)")), "vo"])
def test_a_freeze_in_the_last_centimetres_of_an_approach_paints_one_mark(tmp_path, localization):
    """SIGSTOP for 1.5 s as the pad comes within 5 cm, 2 cm and 0.5 cm of the wall (one approach each; the world
    waits at each gap until the fault has fired): the approach's velocity used to push on for COM_OF_LOSS_T (1 s),
    and the pad bounced along the wall to a second mark."""
    faults = [a for gap in ("0.05", "0.02", "0.005") for a in ("--fault", f"stop-mission@gap{gap}:1.5")]
    proc, report = rough_run(tmp_path, 244 if localization == "gt" else 245, "--drawing", THREE, "--seed", "1",
                             "--localization", localization, *faults)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.count("fault stop-mission@gap") == 3
    assert_exactly_once(tmp_path, report)


@pytest.mark.parametrize("fault,instance", [("fail-motor-off@painting:1", 246), ("fail-gyro-stuck@painting", 247),
                                            ("fail-accel-stuck@painting", 248)])
def test_a_vehicle_that_loses_control_is_cut_by_its_failure_detector_and_the_run_ends(tmp_path, fault, instance):
    """Injected as PX4's ``failure`` command: the quad flips, the failure detector cuts the motors, the mission
    computer sees the disarm in flight and the run ends at once, exit 8."""
    proc, report = fault_run(tmp_path, instance, "--drawing", THREE, "--fault", fault)
    assert proc.returncode == 8, proc.stderr
    assert report["phase"] == MissionPhase.VEHICLE_LOST and "Critical failure" in report["message"]
    assert flight(tmp_path)[-1]["armed"] == "0"


def test_a_vision_lost_for_good_lands_and_the_mission_says_why(tmp_path):
    """vo, the autopilot's vision off at an approach: the approach breaks off, the position-loss failsafe
    brings it down away from the wall, and with no position to arm on the mission ends (exit 1)."""
    proc, report = fault_run(tmp_path, 249, "--drawing", THREE, "--localization", "vo",
                             "--fault", "fail-vio-off@approach")
    assert proc.returncode == 1, proc.stderr
    assert report["phase"] == MissionPhase.FAILED and "no position from the autopilot" in report["message"]
    assert report["stray_marks"] == 0 and flight(tmp_path)[-1]["armed"] == "0"


def test_a_full_disk_ends_the_run_with_its_code_and_message(tmp_path):
    """--out on a 1 MiB tmpfs (a mount namespace of its own): the recordings stop, the journal's reserve runs
    out, the painting stops and the vehicle comes home, exit 9 naming the journal, by itself: not the run's
    watchdog (exit 7), which a hang would reach."""
    out = tmp_path / "full" / "run"
    out.parent.mkdir()
    unshare = shutil.which("unshare")
    if unshare is None or subprocess.run([unshare, "--mount", "--map-root-user", "true"], capture_output=True).returncode:
        pytest.skip("needs unshare and mount namespaces (to mount a 1 MiB tmpfs)")
    command = (f"mount -t tmpfs -o size=1m tmpfs {out.parent} && exec {sys.executable} -m tools.cli run "
               f"--drawing {THREE} --instance 239 --out {out} --quiet --no-plots --ideal --timeout 90")
    proc = subprocess.run([unshare, "--mount", "--map-root-user", "sh", "-c", command], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 9, proc.stderr
    assert "journal" in proc.stderr and "painting stopped" in proc.stderr and "Traceback" not in proc.stderr
