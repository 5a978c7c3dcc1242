"""``dotpaint run``: one whole mission as separate processes on 127.0.0.1.

Starts the simulator (with the autopilot), the mission computer and the
ground-station upload, follows progress on zenoh, stops everything, and
writes dots.csv, report.json and drawing.png into ``--out``.  Exit status 0
only when every planned dot was painted exactly once.
"""
from __future__ import annotations

import argparse
import json
import math
import signal
import subprocess
from dataclasses import asdict
import sys
import threading
import time
from pathlib import Path

import zenoh

from dotpaint import bus
from dotpaint.drawing import DrawingError, default_drawing_path, load_drawing
from dotpaint.px4 import LinkPorts
from dotpaint.scenario import BUILTIN, ScenarioError, load_scenario
from dotpaint.wall import PROJECTIONS
from tools import results

STOP_GRACE_S = 5.0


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
    p.add_argument("--estimator", default="paper", choices=["none", "paper", "best"])
    p.add_argument("--localization", default="gt", choices=["gt", "vo"],
                   help="gt: ground truth in R_rho (the paper's GT case); vo: tracker model + EKF (its PTAM case)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--drawing", default=str(default_drawing_path()), help="drawing CSV (x_m,z_m)")
    p.add_argument("--instance", type=int, default=0, help="vehicle instance: shifts every port")
    p.add_argument("--out", default="runs/latest", help="result folder")
    p.add_argument("--timeout", type=float, default=3600.0, help="wall-clock limit, s")
    p.add_argument("--battery-capacity", type=float,
                   help="pack capacity, mAh (default: the scenario's, 1000: ~8 min sorties as the paper's)")
    p.add_argument("--swap-time", type=float, help="battery swap time on the pad, simulated s (default: the scenario's)")
    p.add_argument("--max-restarts", type=int, default=3, help="restart a dead mission computer this often")
    p.add_argument("--quiet", action="store_true")
    return p.parse_args(argv)


class Progress:
    """Follows the mission status on zenoh."""

    def __init__(self, quiet: bool):
        self.quiet = quiet
        self.status: bus.MissionStatus | None = None
        self.estimates: list[bus.WallEstimate] = []  # the estimate's history (paper Figures 8, 9)
        self.done = threading.Event()
        self._last_print = -1

    def on_estimate(self, sample: zenoh.Sample) -> None:
        self.estimates.append(bus.decode(bus.WallEstimate, sample.payload.to_string()))

    def on_status(self, sample: zenoh.Sample) -> None:
        status = bus.decode(bus.MissionStatus, sample.payload.to_string())
        self.status = status
        final = status.phase in ("complete", "failed")
        if not self.quiet and (status.dots_painted != self._last_print or final):
            if not (sys.stdout.isatty() or final or status.dots_painted % 10 == 0):
                return  # a log, not a terminal: a line every ten dots
            self._last_print = status.dots_painted
            line = f"[{status.time_s:7.1f} s sim] {status.phase:<10} {status.dots_painted:4d}/{status.dots_planned} dots"
            if sys.stdout.isatty():
                print("\r" + line, end="\n" if final else "", flush=True)
            else:
                print(line, flush=True)
        if status.phase in ("complete", "failed"):
            self.done.set()


def spawn(args_list: list[str], log: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", *args_list], stdout=open(log, "w"), stderr=subprocess.STDOUT)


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


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # run the finally below: no orphan processes
    try:
        load_drawing(args.drawing)  # fail before starting anything
        world = load_scenario(args.scenario)
    except (DrawingError, ScenarioError) as exc:
        print(f"dotpaint run: error: {exc}", file=sys.stderr)
        return 2
    if not world.get("world", "walls"):
        print(f"dotpaint run: error: scenario {args.scenario} has no wall to paint", file=sys.stderr)
        return 2
    wall = world.wall()
    for attr, section, key in (("gamma", "placement", "gamma_deg"), ("delta_x", "placement", "delta_x_m"),
                               ("delta_y", "placement", "delta_y_m"), ("projection", "wall", "projection")):
        if getattr(args, attr) is None:
            setattr(args, attr, world.get(section, key))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ports = LinkPorts.for_instance(args.instance)
    mission_zport, sim_zport = bus.zenoh_ports(args.instance)
    vehicle = f"v{args.instance}"
    journal = out / "journal.jsonl"
    journal.unlink(missing_ok=True)  # a new run; a restarted mission computer resumes from it
    mission_cmd = ["mission", "--lockstep", "--estimator", args.estimator, "--localization", args.localization,
                   "--wall-model", world.get("wall", "model"), "--projection", args.projection,
                   "--url", f"udpin:127.0.0.1:{ports.api_remote}",
                   "--zenoh-port", str(mission_zport), "--vehicle", vehicle, "--journal", str(journal)]
    procs = [
        spawn(["sim_bridge", "--lockstep", "--scenario", args.scenario, "--gamma", str(args.gamma),
               "--delta-x", str(args.delta_x), "--delta-y", str(args.delta_y), "--seed", str(args.seed),
               "--instance", str(args.instance), "--zenoh-port", str(sim_zport), "--vehicle", vehicle,
               "--state-dir", str(out / "vehicle"), "--tlog", str(out / "flight.tlog"),
               "--localization", args.localization,
               *(["--battery-capacity", str(args.battery_capacity)] if args.battery_capacity else []),
               *(["--swap-time", str(args.swap_time)] if args.swap_time is not None else [])],
              out / "sim.log"),
        spawn(mission_cmd, out / "mission.log"),
    ]
    restarts = 0
    progress = Progress(args.quiet)
    session = zenoh.open(bus.loopback_config(connect_ports=[mission_zport, sim_zport]))
    try:
        session.declare_subscriber(bus.status_key(vehicle), progress.on_status)
        session.declare_subscriber(bus.estimate_key(vehicle), progress.on_estimate)
        gcs = spawn(["tools.gcs", "--url", f"udpin:127.0.0.1:{ports.gcs_remote}", "--drawing", args.drawing],
                    out / "gcs.log")
        procs.append(gcs)
        if gcs.wait(timeout=120) != 0:
            print(f"dotpaint run: ground station failed, see {out / 'gcs.log'}", file=sys.stderr)
            return 3
        wall_start = time.monotonic()
        while not progress.done.wait(0.5):
            if procs[1].poll() is not None and restarts < args.max_restarts:
                restarts += 1  # the journal makes this safe: no dot lost or painted twice
                print(f"\ndotpaint run: mission computer exited ({procs[1].returncode}), restart {restarts}",
                      file=sys.stderr)
                procs[1] = spawn(mission_cmd, out / f"mission.restart{restarts}.log")
                continue
            dead = [p for p in procs[:2] if p.poll() is not None]
            if dead or time.monotonic() - wall_start > args.timeout:
                print(f"\ndotpaint run: {'a process died' if dead else 'timeout'}, see logs in {out}", file=sys.stderr)
                break
        wall_time_s = time.monotonic() - wall_start
        snapshot = [bus.from_dict(bus.MissionSnapshot, r) for r in bus.query_json(session, bus.mission_state_key(vehicle))]
        paint = bus.query_json(session, bus.paint_all_key(vehicle))
    finally:
        stop_all(procs)
        session.close()
    if not snapshot or not paint:
        print("dotpaint run: could not collect mission state or paint marks", file=sys.stderr)
        return 4
    state = snapshot[0]
    marks = [bus.from_dict(bus.PaintMark, m) for m in paint[0]]
    score = results.match_marks(state.dots, marks,
                                lambda design_w: wall.desired_point(design_w[0], design_w[2], args.projection))
    sim_time_s = state.status.time_s
    results.write_dots_csv(out / "dots.csv", score)
    report = results.write_report(out / "report.json", score, state.estimate, {
        "sim_time_s": sim_time_s, "wall_time_s": wall_time_s,
        "real_time_factor": sim_time_s / wall_time_s if wall_time_s > 0 else math.nan,
        "scenario": args.scenario, "gamma_deg": args.gamma, "seed": args.seed, "estimator": args.estimator,
        "localization": args.localization, "phase": state.status.phase, "message": state.status.message,
        "sorties": state.status.sortie, "mission_restarts": restarts,
        "localizer_in_wall_plane_rmse_cm": results.localizer_in_wall_plane_rmse_cm(score, wall, math.radians(args.gamma)),
        "projection": args.projection, "wall_angles_deg": [seg.angle_deg for seg in wall.segments],
        "wall_model": None if state.wall_model is None else results.score_wall_model(
            state.wall_model, wall, (min(d.ref_w[0] for d in score.dots), max(d.ref_w[0] for d in score.dots))),
    })
    if state.wall_model is not None:
        (out / "wall_model.json").write_text(json.dumps({
            "estimated": asdict(state.wall_model),
            "true_vertices_w": wall.vertices_xy().round(5).tolist(),
            "score": report["wall_model"]}, indent=2) + "\n")
    results.plot_drawing(out / "drawing.png", score,
                         f"{args.scenario} ({args.projection}), gamma={args.gamma:+g} deg, {args.estimator}+{args.localization}: "
                         f"RMSE {report['rmse_cm']:.2f} cm")
    results.write_localizer_csv(out / "localizer.csv", score, wall, math.radians(args.gamma))
    results.plot_history(out / "estimates.png", out / "errors.png", score, progress.estimates,
                         {"delta_x_m": args.delta_x, "delta_y_m": args.delta_y, "gamma_deg": args.gamma})
    if not args.quiet:
        print(json.dumps({k: report[k] for k in ("rmse_cm", "dots_planned", "dots_painted", "stray_marks", "sorties",
                                                  "sim_time_s", "wall_time_s", "real_time_factor")}))
    return 0 if score.exactly_once and state.status.phase == "complete" else 1


if __name__ == "__main__":
    sys.exit(main())
