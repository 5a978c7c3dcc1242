"""``dotpaint run``: one whole mission as separate processes on 127.0.0.1.

Checks every input first (nothing starts, no folder is left, exit 2), then
starts the simulator (with the autopilot), the mission computer and the
ground-station upload, follows progress on zenoh, restarts a mission
computer that dies (it resumes from its journal), stops everything, and
writes dots.csv, report.json, report.html (:mod:`tools.run_report`), the
replay.mcap for Foxglove (:mod:`tools.replay`) and the recordings both are
made of (flight.csv, bus.jsonl, flight.tlog) into ``--out``.

Exit status: 0 every planned dot painted exactly once and the mission
complete; 1 the mission ended otherwise (failed, a dot missed or painted
twice); 2 bad input or a port in use; 3 the ground station failed; 4 the
results could not be collected; 5 the simulator died; 6 the mission
computer died more than ``--max-restarts`` times; 7 ``--timeout``; 8 the
vehicle was disarmed in flight (its failure detector cut the motors); 9 the
journal or the results could not be written (disk full, read-only); 130 or
143 stopped by SIGINT (Ctrl-C) or SIGTERM, with the results of what was
painted until then written as for any other ending.

The MAVLink links are signed with a fresh key per run (``signing.key`` in
the result folder, mode 0600); ``--no-signing`` turns that off.  Faults for
testing: ``--api-loss``/``--api-dup`` put a lossy relay on the API link,
``--fault KIND@PHASE`` kills or freezes a process at a mission phase,
``--hostile N`` sends N hostile frames at every MAVLink port.
"""
from __future__ import annotations

import argparse
import atexit
import fcntl
import json
import math
import os
import signal
import socket
import subprocess
from dataclasses import asdict, dataclass
import sys
import threading
import time
from pathlib import Path

import zenoh

from dotpaint import bus
from dotpaint.choices import Autopilot, Estimator, Localization
from dotpaint.checks import (RUN_RECORDS, InputError, check_drawing, check_option, check_options,
                             check_output_folder)
from dotpaint.drawing import DrawingError, default_drawing_path, load_drawing
from dotpaint.lifecycle import LAUNCHER_PID_ENV
from dotpaint.mavlink_udp import PortInUse, read_key_file
from dotpaint.ports import check_free, instance_ports
from dotpaint.px4 import LinkPorts, Px4NotFound, find_px4_dir
from dotpaint.scenario import BUILTIN, ScenarioError, load_scenario, scenario_toml
from dotpaint.wall import PROJECTIONS, WallGeometry
from tools import replay, results, run_report
from tools.faults import FailureSender, Flood, LossyRelay, PhaseFault, VehicleFault, gap_alarms_m
from tools.provenance import run_provenance
from tools.recording import BusRecording

STOP_GRACE_S = 5.0
# hostile frames per second and port (--hostile): what a vehicle parses besides its mission; a flood beyond its
# CPU is a denial of service, not a test of what the frames change (seen at 20 000 on a machine running Python 4x
# slower than usual, beside two other missions: the simulator fell 3 s behind, the mission computer gave up)
HOSTILE_RATE_HZ = 5_000
SIM_DEATH_NOTICE_S = 5.0  # how long the mission computer gets to notice a dead simulator by itself
EXIT_MISSION, EXIT_INPUT, EXIT_GCS, EXIT_RESULTS, EXIT_SIM_DIED, EXIT_MISSION_DIED, EXIT_TIMEOUT = 1, 2, 3, 4, 5, 6, 7
EXIT_VEHICLE_LOST = 8  # the vehicle was disarmed in flight (the autopilot's failure detector cut its motors)
RESULT_FILES = ("dots.csv", "report.json", "wall_model.json", "localizer.csv")  # what scoring writes, in order
EXIT_STORAGE = 9  # a record that must be kept (the journal, the results) could not be written: disk full, read-only


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="dotpaint run", description=__doc__)
    p.add_argument("--scenario", default="flat",
                   help=f"one of {', '.join(s for s in BUILTIN if s != 'open')}, or a scenario file (TOML, read over "
                        "flat.toml)")
    p.add_argument("--projection", choices=PROJECTIONS,
                   help="desired dot positions on a segmented wall (default: the scenario's [wall] projection)")
    p.add_argument("--gamma", type=float, help="true placement angle error, degrees (default: the scenario's)")
    p.add_argument("--delta-x", type=float, help="true placement offset x in R_w, m (default: the scenario's)")
    p.add_argument("--delta-y", type=float, help="true placement offset y in R_w, m (default: the scenario's)")
    p.add_argument("--estimator", default=Estimator.PAPER, type=Estimator, choices=list(Estimator))
    p.add_argument("--localization", default=Localization.GT, type=Localization, choices=list(Localization),
                   help="gt: ground truth in R_rho (the paper's GT case); vo: tracker model + EKF (its PTAM case)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--ideal", action="store_true",
                   help="the ideal world: no turbulence, ground or wall effect, perfect motors (exact numbers)")
    p.add_argument("--drawing", default=str(default_drawing_path()), help="drawing CSV (x_m,z_m)")
    p.add_argument("--instance", type=int, default=0, help="vehicle instance: shifts every port")
    p.add_argument("--out", default="runs/latest", help="result folder")
    p.add_argument("--timeout", type=float, default=3600.0, help="wall-clock limit, s")
    p.add_argument("--battery-capacity", type=float,
                   help="pack capacity, mAh (default: the scenario's, 1000: ~8 min sorties as the paper's)")
    p.add_argument("--swap-time", type=float, help="battery swap time on the pad, simulated s (default: the scenario's)")
    p.add_argument("--return-battery", type=float,
                   help="the mission computer's reserve: home for a fresh pack before a dot would take the charge "
                        "below this (0..1; default the mission computer's); below the autopilot's battery "
                        "thresholds, the autopilot's failsafe brings it home instead")
    p.add_argument("--max-restarts", type=int, default=3, help="restart a dead mission computer this often")
    p.add_argument("--no-signing", action="store_true", help="unsigned MAVLink links (default: a fresh key per run)")
    p.add_argument("--api-loss", type=float, default=0.0, help="fault: drop this fraction of API-link datagrams")
    p.add_argument("--api-dup", type=float, default=0.0, help="fault: duplicate this fraction of API-link datagrams")
    p.add_argument("--fault", action="append", default=[], metavar="KIND@PHASE[:S]",
                   help="fault: kill-mission@PHASE, kill-sim@PHASE or stop-mission@PHASE:SECONDS (SIGSTOP; the "
                        "world goes on meanwhile) the first time the mission status shows PHASE")
    p.add_argument("--hostile", type=int, default=0, metavar="N",
                   help="fault: send N hostile MAVLink frames at every MAVLink port during the mission")
    p.add_argument("--autopilot", default=Autopilot.OWN, type=Autopilot, choices=list(Autopilot),
                   help="own: the project's autopilot, in lockstep with the mission computer (deterministic); px4: "
                        "a real PX4 SITL (--px4-dir) in the MuJoCo world at --speed times real time")
    p.add_argument("--px4-dir", help="PX4 SITL build folder for --autopilot px4 (default $DOTPAINT_PX4_DIR)")
    p.add_argument("--speed", type=float, default=1.0,
                   help="--autopilot px4: simulated seconds per wall-clock second (the mission computer runs on "
                        "the wall clock)")
    p.add_argument("--lockstep-timeout", type=float, metavar="S",
                   help="own autopilot: the world goes on in real time when the mission computer has not answered "
                        "a frame for S wall-clock seconds (default: it waits; 0.5 with a stop-mission fault)")
    p.add_argument("--fresh", action="store_true",
                   help="--out holds an earlier run: delete its journal and results and start from the first dot")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--no-plots", action="store_true",
                   help="skip report.html, its figures and replay.mcap (about 2 s of CPU per run)")
    return p.parse_args(argv)


class Progress:
    """Follows the mission status on zenoh (and fires the phase faults)."""

    def __init__(self, quiet: bool, faults: list[PhaseFault | VehicleFault], procs: dict[str, subprocess.Popen]):
        self.quiet = quiet
        self.faults = faults
        self.procs = procs
        self.status: bus.MissionStatus | None = None
        self.estimates: list[bus.WallEstimate] = []  # the estimate's history (paper Figures 8, 9)
        self.done = threading.Event()
        self._last_print = -1

    def on_estimate(self, sample: zenoh.Sample) -> None:
        self.estimates.append(bus.decode(bus.WallEstimate, sample.payload.to_string()))

    def on_pad_gap(self, query: zenoh.Query) -> None:
        """The world asks, and waits, as the pad first comes within a gap: the gap's faults fire before it goes on."""
        self._fire(f"gap{float(query.payload.to_string()):g}", self.status.time_s if self.status else None)
        query.reply(query.key_expr, "fired")

    def _fire(self, phase: str, time_s: float | None) -> None:
        """The faults of ``phase`` (a mission phase, or a pad gap), each once; ``time_s``: the status's, if one."""
        for fault in self.faults:
            if fault.maybe_fire(phase, 0.0 if time_s is None else time_s, self.procs):
                when = "" if phase.startswith("gap") or time_s is None else f" at {time_s:.2f} s sim"
                print(f"\ndotpaint run: fault {fault.kind}@{fault.phase}{when}", file=sys.stderr)

    def on_status(self, sample: zenoh.Sample) -> None:
        status = bus.decode(bus.MissionStatus, sample.payload.to_string())
        self.status = status
        self._fire(status.phase, status.time_s)
        final = status.final
        if not self.quiet and (status.dots_painted != self._last_print or final):
            if not (sys.stdout.isatty() or final or status.dots_painted % 10 == 0):
                return  # a log, not a terminal: a line every ten dots
            self._last_print = status.dots_painted
            line = f"[{status.time_s:7.1f} s sim] {status.phase:<10} {status.dots_painted:4d}/{status.dots_planned} dots"
            if sys.stdout.isatty():
                print("\r" + line, end="\n" if final else "", flush=True)
            else:
                print(line, flush=True)
        if final:
            self.done.set()


def spawn(args_list: list[str], log: Path, stdin: int | None = None) -> subprocess.Popen:
    """A child that stops when this process dies, however it dies (:func:`dotpaint.lifecycle.stop_on_signals`)."""
    return subprocess.Popen([sys.executable, "-m", *args_list], stdin=stdin, stdout=open(log, "w"),
                            stderr=subprocess.STDOUT, env={**os.environ, LAUNCHER_PID_ENV: str(os.getpid())})


def let_go(gcs: subprocess.Popen) -> None:
    """The ground station, started with the vehicle and waiting (``--wait-for-go``), may connect and upload."""
    try:
        gcs.stdin.write(b"go\n")
        gcs.stdin.close()
    except BrokenPipeError:
        pass  # it has exited already: the run's loop reads its exit code


def stop_all(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + STOP_GRACE_S
    for p in procs:
        try:
            p.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


class StopRequest:
    """SIGINT or SIGTERM to ``dotpaint run``: noted here, acted on by the run's loop (a KeyboardInterrupt used to
    end it with a traceback, exit -2 and no results)."""

    def __init__(self):
        self.signum: int | None = None

    def set(self, signum: int, _frame) -> None:
        self.signum = signum

    def outcome(self) -> tuple[int, str]:
        return 128 + self.signum, f"stopped by {signal.Signals(self.signum).name}"


def hold_run_lock(out: Path):
    """An exclusive lock on ``out`` for this run's life: a second run on the same folder at once is refused
    (both used to append to one journal).  The open file holds it; the kernel drops it however the run ends."""
    lock = open(out / ".run.lock", "w")
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        lock.close()
        raise InputError(f"--out {out}: another dotpaint run is using this folder") from None
    return lock


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def write_key(path: Path) -> None:
    """A fresh 32-byte signing key, readable by this user only."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(os.urandom(32))


def check_inputs(args: argparse.Namespace):
    """Everything the run needs, refused before anything starts (ports too); returns (scenario, wall, faults)."""
    world, wall, faults = resolve_inputs(args)
    check_free(list(instance_ports(args.instance).values()), args.instance)
    return world, wall, faults


def resolve_inputs(args: argparse.Namespace):
    """The run's effective scenario, wall and faults from its arguments (the scenario's defaults
    filled into ``args``); :class:`InputError` and friends for anything refused."""
    check_options(args, "--gamma", "--delta-x", "--delta-y", "--battery-capacity", "--swap-time", "--seed", "--instance",
                  "--api-loss", "--api-dup", "--hostile", "--max-restarts", "--timeout", "--return-battery", "--speed",
                  "--lockstep-timeout")
    if args.autopilot == Autopilot.PX4:
        try:
            args.px4_dir = str(find_px4_dir(args.px4_dir))
        except Px4NotFound as exc:
            raise InputError(str(exc)) from None
    try:
        faults = [PhaseFault.parse(spec) for spec in args.fault]
    except ValueError as exc:
        raise InputError(str(exc)) from None
    dots = load_drawing(args.drawing)
    file_world = load_scenario(args.scenario)
    if not file_world.world.walls:
        raise InputError(f"scenario {args.scenario} has no wall to paint")
    for option, section, key in (("--gamma", "placement", "gamma_deg"), ("--delta-x", "placement", "delta_x_m"),
                                 ("--delta-y", "placement", "delta_y_m"), ("--battery-capacity", "battery", "capacity_mah"),
                                 ("--swap-time", "battery", "swap_time_s")):
        try:  # the file's value, where no option overrides it: a refusal names the file, section and key
            check_option(option, getattr(getattr(file_world, section), key))
        except InputError as exc:
            if getattr(args, option[2:].replace("-", "_")) is None:
                raise InputError(f"{file_world.source}: [{section}] {key}: {str(exc).split(': ', 1)[1]}") from None
    world = (file_world.overridden("placement", gamma_deg=args.gamma, delta_x_m=args.delta_x, delta_y_m=args.delta_y)
             .overridden("wall", projection=args.projection)
             .overridden("battery", capacity_mah=args.battery_capacity, swap_time_s=args.swap_time)
             .overridden("disturbances", enabled=False if args.ideal else None))
    args.gamma, args.delta_x, args.delta_y = world.placement.gamma_deg, world.placement.delta_x_m, world.placement.delta_y_m
    args.projection = world.wall.projection
    wall = world.wall_geometry()
    check_drawing(args.drawing, dots, wall, args.projection)
    return world, wall, faults


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    stop = StopRequest()
    signal.signal(signal.SIGTERM, stop.set)  # ends the run's loop: processes stopped, results written
    signal.signal(signal.SIGINT, stop.set)
    try:
        world, wall, faults = check_inputs(args)
        out = Path(args.out)
        check_output_folder(out, args.fresh)
        atexit.register(hold_run_lock(out).close)  # held until this process ends
    except (DrawingError, ScenarioError, InputError, PortInUse) as exc:
        print(f"dotpaint run: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    # read at launch, from the code the processes are about to import: a commit made while a run flies
    # (seen: a run launched at a1bf88d reported b13daf4, committed while it flew) is not the code that ran
    provenance = run_provenance(vars(args), world, args.drawing)
    ports = LinkPorts.for_instance(args.instance)
    mission_zport, sim_zport = bus.zenoh_ports(args.instance)
    vehicle = f"v{args.instance}"
    (out / "scenario.toml").write_text(scenario_toml(world))  # the one resolved scenario every process reads
    for name in RUN_RECORDS:  # only with --fresh is there one: a new run (its restarts resume the new journal)
        (out / name).unlink(missing_ok=True)
    signing: list[str] = []
    sim_signing: list[str] = []
    px4 = args.autopilot == Autopilot.PX4
    if not args.no_signing and not px4:  # PX4's signing needs its key set over MAVLink first: not done yet
        write_key(out / "signing.key")
        signing = ["--signing-key", str(out / "signing.key")]
        sim_signing = [*signing, "--signed-links", "gcs,api"]
    relay = None
    mission_port = ports.api_remote
    if args.api_loss > 0 or args.api_dup > 0:
        mission_port = free_udp_port()
        relay = LossyRelay(ports.api_remote, mission_port, args.api_loss, args.api_dup, args.seed)
        relay.start()
    failure_sender = None
    if any(isinstance(f, VehicleFault) for f in faults):
        failure_sender = FailureSender(ports.gcs_local, read_key_file(out / "signing.key") if signing else None)
        for fault in faults:
            fault.sender = failure_sender
    procs, mission_cmd = start_processes(args, out, faults, world.wall.model, mission_port, signing, sim_signing)
    progress = Progress(args.quiet, faults, procs)
    session = zenoh.open(bus.loopback_config(connect_ports=[mission_zport, sim_zport]))
    flood = None
    outcome = None  # (exit code, message) of a run that did not end by itself
    recording = BusRecording(session, vehicle, out / "bus.jsonl")
    try:
        session.declare_subscriber(bus.status_key(vehicle), progress.on_status)
        session.declare_subscriber(bus.estimate_key(vehicle), progress.on_estimate)
        session.declare_queryable(bus.pad_gap_key(vehicle), progress.on_pad_gap)
        outcome = wait_for_zenoh(session, vehicle, procs, stop)  # every status from the first on reaches us
        if outcome is not None:
            return outcome[0]
        let_go(procs["gcs"])
        if args.hostile:
            flood = Flood([ports.gcs_local, ports.api_local, mission_port, ports.gcs_remote], args.hostile,
                          duration_s=args.hostile / HOSTILE_RATE_HZ, seed=args.seed)
            flood.start()
        outcome, restarts, wall_time_s = supervise(procs, progress, stop, mission_cmd, out, args)
        if flood is not None and outcome is None:
            flood.join(flood.duration_s + STOP_GRACE_S)  # every frame sent, to the landed vehicle too, before the tally
        snapshot, paint = [], []
        if outcome is None or outcome[0] not in (EXIT_SIM_DIED, EXIT_MISSION_DIED):
            snapshot = [bus.from_dict(bus.MissionSnapshot, r) for r in bus.query_json(session, bus.mission_state_key(vehicle))]
            paint = bus.query_json(session, bus.paint_all_key(vehicle))
    finally:
        if flood is not None:
            flood.stop()
        stop_all(list(procs.values()))
        if relay is not None:
            relay.stop()
        if failure_sender is not None:
            failure_sender.close()
        recording.close()
        session.close()
        if px4:  # PX4's own logs, one a sortie, beside the run's recordings
            for k, ulog in enumerate(sorted((out / "vehicle" / "px4" / "rootfs" / "log").rglob("*.ulg")), 1):
                os.replace(ulog, out / f"px4-{k}.ulg")
    relay_counts = None if relay is None else {"passed": relay.passed, "dropped": relay.dropped,
                                               "duplicated": relay.duplicated}
    return score(args, out, wall, provenance, FlightEnd(
        outcome, snapshot[0] if snapshot else None, paint[0] if paint else None, wall_time_s, restarts,
        bool(signing), relay_counts, 0 if flood is None else flood.sent))


@dataclass(frozen=True)
class FlightEnd:
    """What a flight leaves for scoring: how it ended if not by itself ((exit code, message) or None), the mission
    computer's last state and the world's paint marks (None: not collected), and what the report counts."""

    outcome: tuple[int, str] | None
    state: bus.MissionSnapshot | None
    marks: list[dict] | None
    wall_time_s: float
    restarts: int
    signed: bool
    relay: dict | None  # the lossy relay's counts, with --api-loss or --api-dup
    hostile_sent: int


def score(args: argparse.Namespace, out: Path, wall: WallGeometry, provenance: dict, flown: FlightEnd) -> int:
    """Match the marks to the dots and write the results (dots.csv, report.json, the wall model, the localiser's
    errors, the figures and replay): the run's exit code.  Nothing half-written is left if the disk refuses."""
    outcome = flown.outcome
    if outcome is not None:
        print(f"\ndotpaint run: {outcome[1]}; logs in {out}", file=sys.stderr)
        if flown.state is None or flown.marks is None or not flown.state.dots:
            return outcome[0]  # nothing to score
    if flown.state is None or flown.marks is None:
        print("dotpaint run: could not collect mission state or paint marks", file=sys.stderr)
        return EXIT_RESULTS
    state = flown.state
    try:  # a full disk or a read-only folder: say so, with its own exit code
        marks = [bus.from_dict(bus.PaintMark, m) for m in flown.marks]
        matched = results.match_marks(state.dots, marks,
                                    lambda design_w: wall.desired_point(design_w[0], design_w[2], args.projection))
        sim_time_s = state.status.time_s
        results.write_dots_csv(out / "dots.csv", matched)
        report = results.write_report(out / "report.json", matched, state.estimate, {
            "provenance": provenance,
            "sim_time_s": sim_time_s, "wall_time_s": flown.wall_time_s,
            "real_time_factor": sim_time_s / flown.wall_time_s if flown.wall_time_s > 0 else math.nan,
            "scenario": args.scenario, "gamma_deg": args.gamma, "seed": args.seed, "estimator": args.estimator,
            "localization": args.localization, "phase": state.status.phase, "message": state.status.message,
            "sorties": state.status.sortie, "mission_restarts": flown.restarts, "signed": flown.signed,
            "autopilot": args.autopilot, "speed": args.speed if args.autopilot == Autopilot.PX4 else None,
            "faults": {"api_loss": args.api_loss, "api_dup": args.api_dup, "fault": args.fault, "hostile": args.hostile,
                       "relay": flown.relay, "hostile_sent": flown.hostile_sent},
            "localizer_in_wall_plane_rmse_cm": results.localizer_in_wall_plane_rmse_cm(matched, wall, math.radians(args.gamma)),
            "projection": args.projection, "wall_angles_deg": [seg.angle_deg for seg in wall.segments],
            "wall_model": None if state.wall_model is None else results.score_wall_model(
                state.wall_model, wall, (min(d.ref_w[0] for d in matched.dots), max(d.ref_w[0] for d in matched.dots))),
        })
        if state.wall_model is not None:
            (out / "wall_model.json").write_text(json.dumps({
                "estimated": asdict(state.wall_model),
                "true_vertices_w": wall.vertices_xy().round(5).tolist(),
                "score": report["wall_model"]}, indent=2) + "\n")
        results.write_localizer_csv(out / "localizer.csv", matched, wall, math.radians(args.gamma))
        if not args.no_plots:
            with open(out / "render.log", "w") as render_log:
                render = start_render_3d(args, out, render_log)  # beside the plots: its own process
                try:
                    replay.write_replay(out)
                    run_report.write_report(out, picture_ready=render.wait)
                finally:  # never outlive the log it writes to, even when the report fails
                    render.wait()
    except OSError as exc:
        for name in RESULT_FILES:  # half-written: gone, not mistaken for results
            (out / name).unlink(missing_ok=True)
        print(f"dotpaint run: mission {state.status.phase}: {state.status.message or '-'}; cannot write the results "
              f"in {out}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_STORAGE
    if not args.quiet:
        print(json.dumps({k: report[k] for k in ("rmse_cm", "dots_planned", "dots_painted", "stray_marks", "sorties",
                                                  "sim_time_s", "wall_time_s", "real_time_factor")}))
    if outcome is not None:
        return outcome[0]
    if not (matched.exactly_once and state.status.phase == bus.MissionPhase.COMPLETE):
        print(f"dotpaint run: mission {state.status.phase}: {state.status.message or 'see report.json'}; "
              f"{report['dots_painted']}/{report['dots_planned']} dots, {report['stray_marks']} stray marks",
              file=sys.stderr)
        return {bus.MissionPhase.VEHICLE_LOST: EXIT_VEHICLE_LOST,
                bus.MissionPhase.STORAGE_FAILED: EXIT_STORAGE}.get(state.status.phase, EXIT_MISSION)
    return 0


def start_processes(args: argparse.Namespace, out: Path, faults: list, wall_model: str, mission_port: int,
                    signing: list[str], sim_signing: list[str]) -> tuple[dict[str, subprocess.Popen], list[str]]:
    """The simulator (reading the run's one resolved scenario, ``scenario.toml``), the mission computer and the
    ground station, each logging into ``out``: (the processes by role, the mission computer's command, for its
    restarts)."""
    px4 = args.autopilot == Autopilot.PX4
    ports = LinkPorts.for_instance(args.instance)
    journal = out / "journal.jsonl"
    lockstep = [] if px4 else ["--lockstep"]  # real PX4 keeps its own lockstep with the world
    mission_cmd = ["mission", *lockstep, "--estimator", args.estimator, "--localization", args.localization,
                   "--wall-model", wall_model, "--projection", args.projection,
                   "--url", f"udpin:127.0.0.1:{mission_port}", "--instance", str(args.instance),
                   "--journal", str(journal), "--wait-listener", "10", *signing,
                   *(["--return-battery", str(args.return_battery)] if args.return_battery is not None else []),
                   *(["--camera-url", f"udpin:127.0.0.1:{ports.camera}"] if px4 and args.localization == Localization.VO else [])]
    autopilot = (["--autopilot", "px4", "--px4-dir", args.px4_dir, "--speed", str(args.speed)] if px4
                 else ["--lockstep", "--tlog", str(out / "flight.tlog")])
    lockstep_timeout = args.lockstep_timeout or (0.5 if any(f.kind == "stop-mission" for f in faults) else None)
    procs = {
        "sim": spawn(["sim_bridge", *autopilot, "--scenario", str(out / "scenario.toml"), "--seed", str(args.seed),
                      "--instance", str(args.instance), "--state-dir", str(out / "vehicle"),
                      "--flight-log", str(out / "flight.csv"),
                      "--localization", args.localization, *sim_signing,
                      *[a for gap_m in gap_alarms_m(faults) for a in ("--pad-gap-alarm", str(gap_m))],
                      *(["--lockstep-timeout", str(lockstep_timeout)] if lockstep_timeout and not px4 else [])],
                     out / "sim.log"),
        "mission": spawn(mission_cmd, out / "mission.log"),
        # its imports overlap the vehicle's start-up; it connects once this process listens (let_go below)
        "gcs": spawn(["tools.gcs", "--instance", str(args.instance), "--drawing", args.drawing, "--wait-for-go",
                      *signing], out / "gcs.log", stdin=subprocess.PIPE),
    }
    return procs, mission_cmd


def supervise(procs: dict[str, subprocess.Popen], progress: Progress, stop: StopRequest, mission_cmd: list[str],
              out: Path, args: argparse.Namespace) -> tuple[tuple[int, str] | None, int, float]:
    """Watch the processes until the mission ends by itself, a stop is asked for, a process fails or the run times
    out; a mission computer that dies is started again from its journal, up to ``--max-restarts``.  (How it ended
    if not by itself: (exit code, message) or None; the restarts; the wall time since the mission started.)"""
    restarts = 0
    wall_start = time.monotonic()
    started_wall = None  # when the ground station had started the mission: the RTF's clock
    outcome = None
    while not progress.done.wait(0.25):
        if stop.signum is not None:
            outcome = stop.outcome()
            break
        if started_wall is None and procs["gcs"].poll() == 0:
            started_wall = time.monotonic()
        if procs["sim"].poll() is not None:
            outcome = (EXIT_SIM_DIED, f"the simulator died (exit {procs['sim'].returncode})"
                       + mission_noticed(procs["mission"]))
            break
        if procs["gcs"].poll() not in (None, 0):
            outcome = (EXIT_GCS, f"the ground station failed (exit {procs['gcs'].returncode}), see {out / 'gcs.log'}")
            break
        if procs["mission"].poll() is not None:
            if restarts >= args.max_restarts:
                outcome = (EXIT_MISSION_DIED, f"the mission computer died {restarts + 1} times "
                                              f"(last exit {procs['mission'].returncode})")
                break
            restarts += 1  # the journal makes this safe: no dot lost or painted twice
            print(f"\ndotpaint run: mission computer exited ({procs['mission'].returncode}), restart {restarts}",
                  file=sys.stderr)
            procs["mission"] = spawn(mission_cmd, out / f"mission.restart{restarts}.log")
            continue
        if time.monotonic() - wall_start > args.timeout:
            outcome = (EXIT_TIMEOUT, f"timeout after {args.timeout:.0f} s wall clock")
            break
    return outcome, restarts, time.monotonic() - (started_wall or wall_start)


def start_render_3d(args: argparse.Namespace, out: Path, log) -> subprocess.Popen:
    """wall_3d.png by MuJoCo off-screen (the simulator's model of the world: its own process)."""
    return subprocess.Popen([sys.executable, "-m", "sim_bridge.render", "--scenario", str(out / "scenario.toml"),
                             "--dots", str(out / "dots.csv"), "--out", str(out / "wall_3d.png")],
                            stdout=log, stderr=subprocess.STDOUT, env={"MUJOCO_GL": "egl", **os.environ})


def wait_for_zenoh(session: zenoh.Session, vehicle: str, procs: dict[str, subprocess.Popen], stop: "StopRequest",
                   timeout_s: float = 60.0) -> tuple[int, str] | None:
    """Until both queryables answer (the subscriptions then hold too); an error if a process died or the run
    was stopped."""
    deadline = time.monotonic() + timeout_s
    for key, name in ((bus.mission_state_key(vehicle), "mission"), (bus.paint_all_key(vehicle), "sim")):
        while not bus.query_json(session, key, timeout_s=0.5):
            if stop.signum is not None:
                return stop.outcome()
            if procs[name].poll() is not None or time.monotonic() > deadline:
                code = EXIT_SIM_DIED if name == "sim" else EXIT_MISSION_DIED
                what = "simulator" if name == "sim" else "mission computer"
                print(f"dotpaint run: the {what} did not start (exit {procs[name].poll()}), see its log",
                      file=sys.stderr)
                return code, what
            time.sleep(0.05)
    return None


def mission_noticed(mission: subprocess.Popen) -> str:
    """Give the mission computer the time to notice the dead link by itself, and say what it did."""
    try:
        code = mission.wait(SIM_DEATH_NOTICE_S)
    except subprocess.TimeoutExpired:
        return "; the mission computer did not notice"
    return f"; the mission computer noticed the lost link and exited {code}"


if __name__ == "__main__":
    sys.exit(main())
