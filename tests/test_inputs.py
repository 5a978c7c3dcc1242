"""Bad input is refused before anything starts: one line naming the file, line and field (or the
option), exit 2, no result folder left behind, no process started."""
import os
import socket
import subprocess
import sys

import pytest

from conftest import FIXTURES, run_dotpaint
from dotpaint.checks import PAD_DIAMETER_M
from dotpaint.ports import instance_ports

INSTANCE = 180  # never started: every case is refused first


def drawing(tmp_path, body: str | bytes, name="d.csv"):
    path = tmp_path / name
    if isinstance(body, bytes):
        path.write_bytes(body)
    else:
        path.write_text("x_m,z_m\n" + body)
    return path


CASES = {
    "binary": (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe", "not a text drawing"),
    "nan": ("0.1,1.0\nnan,1.2\n", ":3: field x_m: 'nan' is not finite"),
    "duplicate": ("0.1,1.0\n0.4,1.2\n0.11,1.01\n", ":4: dot 0.11,1.01 overlaps the dot of line 2"),
    "off the wall": ("0.1,1.0\n40,1.2\n", ":3: field x_m: 40 is off the wall"),
    "out of reach": ("0.1,1.0\n0.5,3.4\n", ":3: field z_m: 3.4 is out of reach"),
    "too many": ("".join(f"{-4 + 0.05 * (i % 150):.2f},{0.5 + 0.05 * (i // 150):.2f}\n" for i in range(2001)),
                 "2001 dots, more than the 2000 a mission upload carries"),
}


@pytest.mark.parametrize("case", CASES, ids=list(CASES))
def test_bad_drawings_are_refused(tmp_path, case):
    body, message = CASES[case]
    path = drawing(tmp_path, body)
    out = tmp_path / "never"
    proc = run_dotpaint("run", "--drawing", str(path), "--instance", str(INSTANCE), "--out", str(out))
    assert proc.returncode == 2, proc.stderr
    assert message in proc.stderr and str(path) in proc.stderr
    assert proc.stderr.strip().count("\n") == 0  # one line
    assert not out.exists()


OPTIONS = {
    "capacity": (["--battery-capacity", "-5"], "--battery-capacity -5.0: must be within"),
    "seed": (["--seed", "-1"], "--seed -1: must be within 0.."),
    "gamma": (["--gamma", "1e308"], "--gamma 1e+308: must be within -30..30"),
    "instance": (["--instance", "99999"], "--instance 99999: must be within 0..3999"),
    "delta": (["--delta-y", "0.1"], "--delta-y 0.1: must be within -3..-0.5"),
    "fault": (["--fault", "explode@approach"], "--fault 'explode@approach': expected KIND@PHASE"),
    "fault phase": (["--fault", "kill-mission@aproach"], "--fault 'kill-mission@aproach': no mission phase 'aproach'"),
    "loss": (["--api-loss", "1.5"], "--api-loss 1.5: must be within 0..1"),
}


@pytest.mark.parametrize("case", OPTIONS, ids=list(OPTIONS))
def test_bad_options_are_refused(tmp_path, case):
    args, message = OPTIONS[case]
    out = tmp_path / "never"
    proc = run_dotpaint("run", "--instance", str(INSTANCE), *args, "--out", str(out))
    assert proc.returncode == 2 and message in proc.stderr, proc.stderr
    assert not out.exists()


def test_unwritable_output_folder_is_refused(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    proc = run_dotpaint("run", "--instance", str(INSTANCE), "--out", str(blocker / "out"))
    assert proc.returncode == 2 and f"--out {blocker / 'out'}: cannot write there" in proc.stderr, proc.stderr


def test_scenario_value_out_of_range_names_file_section_and_key(tmp_path):
    scenario = tmp_path / "steep.toml"
    scenario.write_text("[placement]\ngamma_deg = 45.0\n")
    proc = run_dotpaint("run", "--scenario", str(scenario), "--instance", str(INSTANCE), "--out", str(tmp_path / "n"))
    assert proc.returncode == 2 and f"{scenario}: [placement] gamma_deg: must be within -30..30" in proc.stderr
    assert not (tmp_path / "n").exists()


@pytest.mark.parametrize("owner,instance", [("sim_api", 181), ("mission_zenoh", 182), ("gcs", 183)])
def test_a_port_in_use_is_refused_naming_it(tmp_path, owner, instance):
    """A second run on one instance stops at once instead of talking to the first one's processes."""
    port = instance_ports(instance)[owner]
    kind = socket.SOCK_DGRAM if port.protocol == "udp" else socket.SOCK_STREAM
    with socket.socket(socket.AF_INET, kind) as sock:
        sock.bind(("127.0.0.1", port.number))
        if kind == socket.SOCK_STREAM:
            sock.listen()
        proc = run_dotpaint("run", "--instance", str(instance), "--out", str(tmp_path / "n"))
        sim = run_dotpaint("sim", "--instance", str(instance), "--lockstep") if owner == "sim_api" else None
    assert proc.returncode == 2, proc.stderr
    assert f"127.0.0.1:{port.number} ({port.purpose} of instance {instance}) is already in use" in proc.stderr
    assert not (tmp_path / "n").exists()
    if sim is not None:
        assert sim.returncode == 2 and f"{port.number}" in sim.stderr and "in use" in sim.stderr


def test_nominal_airframe_matches_the_simulated_one():
    from dotpaint import airframe
    from sim_bridge import world
    assert PAD_DIAMETER_M == airframe.PAD_DIAMETER_M == pytest.approx(2 * world.PAD_RADIUS_M)
    assert airframe.PAD_REACH_M == pytest.approx(world.PAD_OFFSET_Y_M + world.PAD_RADIUS_M)
    assert airframe.HOME_HEIGHT_M == pytest.approx(world.start_height_m(), abs=0.005)
    from autopilot.airframe import NOMINAL_AIRFRAME as nominal
    assert (nominal.mass_kg, nominal.arm_length_m, nominal.max_thrust_per_motor_n, nominal.yaw_torque_per_thrust_m,
            nominal.inertia_kgm2) == (world.DRONE_MASS_KG, world.ARM_LENGTH_M, world.MAX_THRUST_PER_MOTOR_N,
                                      world.YAW_TORQUE_PER_THRUST_M, world.INERTIA_KGM2)


def test_instance_shifts_every_port_in_every_command():
    from mission.main import parse_args as mission_args
    from sim_bridge.cli import parse_args as sim_args
    ports = instance_ports(3)
    sim = sim_args(["--instance", "3", "--state-dir", "/tmp/dotpaint-test-state"])
    mission = mission_args(["--instance", "3"])
    assert sim.zenoh_port == ports["sim_zenoh"].number == 7478 and sim.vehicle == "v3"
    assert mission.zenoh_port == ports["mission_zenoh"].number == 7477 and mission.vehicle == "v3"
    assert mission.port == ports["mission_api"].number == 14543
    assert {link.local_port for link in sim.links} == {ports["sim_gcs"].number, ports["sim_api"].number}


def test_sim_viewer_without_a_display_says_why(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = subprocess.run([sys.executable, "-m", "tools.cli", "sim", "--viewer", "--instance", str(INSTANCE)],
                          capture_output=True, text=True, timeout=60, env=env)
    assert proc.returncode == 2
    assert "--viewer needs a display" in proc.stderr and "DISPLAY" in proc.stderr


def test_a_second_run_on_the_same_folder_is_refused_unless_fresh(tmp_path):
    """A re-run on a folder with a journal used to delete it and paint the wall again from the first dot."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "journal.jsonl").write_text('{"kind": "plan"}\n')
    proc = run_dotpaint("run", "--out", str(out), "--instance", "96")
    assert proc.returncode == 2 and "holds an earlier run (journal.jsonl)" in proc.stderr
    assert (out / "journal.jsonl").read_text() == '{"kind": "plan"}\n'  # nothing touched


def test_two_runs_on_one_folder_at_once_are_refused(tmp_path):
    import fcntl
    out = tmp_path / "out"
    out.mkdir()
    with open(out / ".run.lock", "w") as held:  # what a running dotpaint run holds
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        proc = run_dotpaint("run", "--out", str(out), "--instance", "97")
    assert proc.returncode == 2 and "another dotpaint run is using this folder" in proc.stderr


@pytest.mark.parametrize("command", [["sim_bridge"], ["mission"], ["tools.gcs"]], ids=["sim", "mission", "gcs"])
def test_a_missing_signing_key_file_is_one_line_not_a_traceback(tmp_path, command):
    proc = subprocess.run([sys.executable, "-m", *command, "--instance", "93", "--signing-key", str(tmp_path / "nokey")],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "nokey: cannot read the signing key file" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_the_ground_station_waits_for_the_mission_computer_then_says_so(processes, tmp_path):
    """Started before `dotpaint mission`, the upload used to go into silence and fail at once."""
    from dotpaint.px4 import LinkPorts
    from pymavlink import mavutil
    processes.start("sim", "sim_bridge", "--lockstep", "--instance", "92", "--state-dir", str(tmp_path / "v"))
    probe = mavutil.mavlink_connection(f"udpin:127.0.0.1:{LinkPorts.for_instance(92).gcs_remote}")
    assert probe.recv_match(type="HEARTBEAT", blocking=True, timeout=30) is not None  # the vehicle is up
    probe.close()
    proc = subprocess.run([sys.executable, "-m", "tools.gcs", "--instance", "92", "--drawing",
                           str(FIXTURES / "three_dots.csv"), "--wait-mission", "1"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "no mission computer (component 191)" in proc.stderr


@pytest.mark.parametrize("command", [["sim", "--lockstep", "--battery-capacity", "5"],
                                     ["mission", "--standoff", "0"], ["sim", "--lockstep", "--speed", "-1"]],
                         ids=["sim capacity", "mission standoff", "sim speed"])
def test_every_command_refuses_an_option_by_the_same_range(command):
    """One table of ranges (dotpaint/checks.py) for every command: the simulator used to take any capacity > 0
    while ``dotpaint run`` took 20..20,000 mAh."""
    from dotpaint.checks import RANGES
    name, value = command[-2:]
    proc = run_dotpaint(*command, "--instance", str(INSTANCE))
    assert proc.returncode == 2 and f"{name} {float(value)}: must be within {RANGES[name]}" in proc.stderr, proc.stderr
