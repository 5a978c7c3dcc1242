"""Where the time goes, per 20 ms lockstep frame: one ``dotpaint run`` with timers in two processes.

``python -m tools.lab.frame_costs [--localization gt|vo] [--drawing CSV] [--instance N] [--out FILE]``

Samplers (py-spy) misplace time spent in system calls on this kind of host: py-spy put 31 % of the
simulator's samples in ``sendto`` where a timer around it measured 8 %.  This tool wraps the
per-frame calls of the simulator and of the mission computer in ``time.perf_counter`` timers instead,
inside the real processes of a real run (MAVLink over loopback UDP, zenoh, lockstep), and prints each
call's count per frame, its mean and its share of its process's main loop, and the CPU its thread spent in it
(``time.thread_time``: where that is far below the wall time, the thread was waiting or not running).  The timers go in through a
``sitecustomize`` on ``PYTHONPATH`` that acts only in those two processes, so the code measured is the
code a run executes, unchanged.  Each timed call costs about half a microsecond more; nested
timers count inside their parents.  Last, the CPU per simulated second of the calls the issue's rates and
seams fix (the simulator's 250 Hz periods; MAVLink's packing, signing, system calls and decoding in both
processes) beside the budget that flying both tables in 30 minutes on 2 cores leaves a run.
"""
from __future__ import annotations

import argparse
import atexit
import collections
import gc
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from dotpaint.choices import Localization
from tools.lab.bench_rtf import cpu_model, cpu_times, python_speed_index_s, steal_fraction_since
from tools.provenance import REPO, code_provenance

STATS_ENV = "DOTPAINT_FRAME_COSTS"  # the stem of the files the timed processes write (set only by this tool)
# the cyclic collector's passes, timed by gc.callbacks: inside whichever timed calls they interrupt
COLLECTOR = "the collector (gc), inside the calls it interrupts"
# per process (its ``-m`` module): (module, class or None for a module function, attribute, label), outermost
# first; each process's first entry is its main loop
TIMED = {
    "sim_bridge": (
        ("sim_bridge.main", "SimRunner", "run", "the simulator's main loop"),
        ("sim_bridge.main", "SimRunner", "frame", "frame: 5 control periods"),
        ("autopilot.node", "AutopilotNode", "tick", "  autopilot tick (250 Hz)"),
        ("autopilot.node", None, "queue_due", "    streams: schedule and build"),
        ("autopilot.commander", "Commander", "step", "    commander"),
        ("autopilot.control", "MulticopterController", "update", "    controller"),
        ("autopilot.vision_source", "VisionPositionSource", "on_imu", "    vision attitude filter (vo)"),
        ("sim_bridge.tracker_link", "TrackerLink", "step", "  tracker model (vo)"),
        ("sim_bridge.vehicle", "SimVehicle", "step", "  vehicle step (2 mj_step + forces, IMU, pose)"),
        ("sim_bridge.main", "SimRunner", "_mark_frame", "mark frame: pack, sign, send"),
        ("autopilot.link", None, "pack_message", "  pack + sign one message"),
        ("autopilot.link", "UdpLink", "send_bytes", "  sendto"),
        ("sim_bridge.main", "SimRunner", "wait_for_mission", "wait for the mission computer's answer"),
        ("select", None, "select", "  select (blocked: the answer not there yet)"),
        ("autopilot.link", "UdpLink", "receive", "  receive + decode"),
        ("autopilot.node", "AutopilotNode", "dispatch", "  apply a message"),
    ),
    "mission": (
        ("mission.main", "MissionComputer", "run", "the mission computer's main loop"),
        ("select", None, "select", "select (blocked: waiting for a frame)"),
        ("mission.link", "VehicleLink", "receive", "receive + decode"),
        ("mission.main", "MissionComputer", "handle", "handle one message"),
        ("mission.onboard_localization", "OnboardLocalization", "imu", "  EKF: IMU sample (vo)"),
        ("mission.onboard_localization", "OnboardLocalization", "tracker", "  EKF: tracker pose and replay (vo)"),
        ("mission.localizer", "VioLocalizer", "vision", "    localiser: rewind, update, replay (vo)"),
        ("filterpy.kalman", "ExtendedKalmanFilter", "update", "      filterpy's update (vo)"),
        ("mission.localizer", None, "_propagate_all", "      the compiled replay (vo)"),
        ("mission.painter", "PaintMission", "imu", "  contact detection"),
        ("mission.main", "MissionComputer", "tick", "answer the frame: mission tick"),
        ("mission.painter", "PaintMission", "tick", "  painter"),
        ("mission.link", "VehicleLink", "send", "  pack and sign (sent at the answer's end)"),
        ("mission.link", "VehicleLink", "_send_bytes", "  sendto"),
    ),
}


# Issue 11's last bar: both tables flown again in 30 minutes on 2 cores.  What that leaves per simulated
# second follows from the simulated time of the tables' runs in results/ (their own data)
BAR_MINUTES, BAR_CORES = 30, 2
TABLE_RUNS = tuple(REPO / "results" / "scorecard_runs" / table / "results.json" for table in ("table1", "table2"))
# the simulator's calls made once per control period (250 Hz, a rate the issue keeps)
PER_PERIOD = ("autopilot tick (250 Hz)", "vehicle step (2 mj_step + forces, IMU, pose)", "tracker model (vo)")
# MAVLink over loopback UDP in both processes: packing and signing, the system calls, decoding and verifying
TRANSPORT = {"sim_bridge": ("pack + sign one message", "sendto", "select (blocked: the answer not there yet)",
                            "receive + decode"),
             "mission": ("select (blocked: waiting for a frame)", "receive + decode",
                         "pack and sign (sent at the answer's end)", "sendto")}


def budget_ms_per_sim_s(runs_files=TABLE_RUNS, minutes: float = BAR_MINUTES, cores: int = BAR_CORES) -> tuple[float, float]:
    """(the tables' simulated seconds, the CPU ms every process of a run may spend per simulated second to
    fly them all in ``minutes`` on ``cores``, perfectly packed and without start-up)."""
    sim_s = sum(run["sim_time_s"] for path in runs_files for run in json.loads(Path(path).read_text()))
    return sim_s, cores * minutes * 60.0 / sim_s * 1e3


def install(process: str, stats_path: str) -> None:
    """In the ``process`` (its ``-m`` module): wrap its TIMED calls, write the totals at exit."""
    import importlib
    totals: dict[str, list] = collections.defaultdict(lambda: [0, 0.0, 0.0])  # calls, wall s, this thread's CPU s

    def add(label: str, start_s: float, start_cpu_s: float) -> None:
        entry = totals[label]
        entry[0] += 1
        entry[1] += time.perf_counter() - start_s
        entry[2] += time.thread_time() - start_cpu_s

    def timed(function, label):
        def wrapper(*args, **kwargs):
            start_s, start_cpu_s = time.perf_counter(), time.thread_time()
            try:
                return function(*args, **kwargs)
            finally:
                add(label, start_s, start_cpu_s)
        return wrapper

    collection_start = [0.0, 0.0]

    def collector(phase, _info):
        if phase == "start":
            collection_start[:] = time.perf_counter(), time.thread_time()
        else:
            add(COLLECTOR, *collection_start)
    gc.callbacks.append(collector)
    for module_name, class_name, attribute, label in TIMED[process]:
        module = importlib.import_module(module_name)
        owner = getattr(module, class_name) if class_name else module
        setattr(owner, attribute, timed(getattr(owner, attribute), label))
    cpu_start = time.process_time()

    def write() -> None:
        Path(stats_path).write_text(json.dumps({"cpu_s": time.process_time() - cpu_start, "calls": totals}))
    atexit.register(write)


def render(stats: dict[str, dict], report: dict, speed_index_s: tuple[float, float], steal_fraction: float) -> str:
    """One table per process; counts per frame of the simulator (the lockstep frame both work on).  The
    machine's moment beside it (speed index before / after, the hypervisor's steal): on a shared host the
    absolute times follow it, the shares much less."""
    frames = stats["sim_bridge"]["calls"]["frame: 5 control periods"][0]
    prov = code_provenance()
    lines = ["# Where the time goes, per 20 ms lockstep frame",
             "",
             f"Made at commit {prov['commit'][:12]}{' (dirty tree)' if prov['dirty'] else ''}, "
             f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {os.cpu_count()} cores, {cpu_model()}.",
             "",
             f"`python -m tools.lab.frame_costs --localization {report['localization']}`: {report['dots_planned']} dots, "
             f"{report['sim_time_s']:.0f} s simulated in {report['wall_time_s']:.1f} s (RTF {report['real_time_factor']:.1f}), "
             f"{frames} frames. Each timed call costs ~0.5 µs more than it would; nested calls count inside their parents.",
             "",
             f"The machine's moment: speed index {speed_index_s[0]:.3f} s before the run and {speed_index_s[1]:.3f} s "
             f"after (`tools.lab.bench_rtf`'s fixed loop; lower is faster), steal {100 * steal_fraction:.0f} % during it."]
    for process, timed in TIMED.items():
        calls, main_loop = stats[process]["calls"], timed[0][3]
        _, loop_s, loop_cpu_s = calls[main_loop]
        lines += ["", f"**{main_loop}**: {loop_s:.2f} s wall, {stats[process]['cpu_s']:.2f} s CPU in the process "
                  "(start-up included).", "",
                  "| call | calls per frame | µs per call | µs per frame | share of the loop | CPU µs per call |",
                  "|---|---|---|---|---|---|"]
        for label in [entry[3] for entry in timed[1:]] + [COLLECTOR]:
            count, total_s, cpu_s = calls.get(label, (0, 0.0, 0.0))
            if count:
                lines.append(f"| {label.strip()} | {count / frames:.2f} | {total_s / count * 1e6:.1f} | "
                             f"{total_s / frames * 1e6:.1f} | {100 * total_s / loop_s:.1f} % | {cpu_s / count * 1e6:.1f} |")
        lines.append(f"| the whole loop | 1 | {loop_s / frames * 1e6:.1f} | {loop_s / frames * 1e6:.1f} | 100 % | "
                     f"{loop_cpu_s / frames * 1e6:.1f} |")
    return "\n".join(lines + _against_the_bar(stats, report["sim_time_s"])) + "\n"


def _against_the_bar(stats: dict[str, dict], sim_time_s: float) -> list[str]:
    """The CPU per simulated second of the calls whose rates and seams the issue keeps (the 250 Hz periods,
    MAVLink over UDP) beside what the 30-minute bar leaves for every process of a run."""
    cpu_s = {process: {label.strip(): entry[2] for label, entry in stats[process]["calls"].items()} for process in TIMED}

    def cpu_ms_per_sim_s(process: str, wanted) -> float:
        return sum(cpu_s[process].get(label.strip(), 0.0) for label in wanted) / sim_time_s * 1e3
    sim_s, budget_ms = budget_ms_per_sim_s()
    timed_periods = [label for label in PER_PERIOD if label in cpu_s["sim_bridge"]]
    period_ms = cpu_ms_per_sim_s("sim_bridge", PER_PERIOD)
    transport_ms = sum(cpu_ms_per_sim_s(process, labels) for process, labels in TRANSPORT.items())
    loops_ms = sum(cpu_ms_per_sim_s(process, [timed[0][3]]) for process, timed in TIMED.items())

    def share(ms: float) -> str:
        return f"**{ms:.1f} ms** per simulated second, {100 * ms / budget_ms:.0f} % of it"
    return ["", f"**Against the {BAR_MINUTES}-minute bar** (the CPU of each call's thread). Both tables' runs in "
            f"`results/` simulate {sim_s:,.0f} s: to fly them in {BAR_MINUTES} min on {BAR_CORES} cores, perfectly "
            "packed and without start-up, every process of a run together may spend "
            f"**{budget_ms:.1f} ms of CPU per simulated second**. Here:", "",
            f"- the simulator's calls at 250 Hz ({', '.join(timed_periods)}): {share(period_ms)};",
            f"- MAVLink transport in both processes (pack and sign, `sendto`, `select`, receive and decode): "
            f"{share(transport_ms)};",
            f"- the two main loops in all: {share(loops_ms)} (the ground station, `dotpaint run` and zenoh's "
            "threads come on top)."]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tools.lab.frame_costs", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--localization", type=Localization, choices=list(Localization), default=Localization.GT)
    p.add_argument("--drawing", help="the drawing (default: the scenario's)")
    p.add_argument("--instance", type=int, default=5)
    p.add_argument("--out", help="also write the table here")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        shim, stats_path, run_out = Path(tmp) / "shim", Path(tmp) / "stats.json", Path(tmp) / "run"
        shim.mkdir()
        (shim / "sitecustomize.py").write_text(
            "import os, sys\n"
            "module = sys.orig_argv[sys.orig_argv.index('-m') + 1] if '-m' in sys.orig_argv else None\n"
            f"if module in {sorted(TIMED)!r} and '{STATS_ENV}' in os.environ:\n"
            "    import tools.lab.frame_costs\n"
            f"    tools.lab.frame_costs.install(module, os.environ['{STATS_ENV}'] + '.' + module + '.json')\n")
        env = dict(os.environ, **{STATS_ENV: str(stats_path)},
                   PYTHONPATH=os.pathsep.join([str(shim), str(REPO), os.environ.get("PYTHONPATH", "")]))
        cmd = [sys.executable, "-m", "tools.run", "--localization", args.localization, "--instance", str(args.instance),
               "--out", str(run_out), "--quiet", "--no-plots"] + (["--drawing", args.drawing] if args.drawing else [])
        speed_before_s, times_before = python_speed_index_s(), cpu_times()
        code = subprocess.run(cmd, cwd=REPO, env=env).returncode
        steal, speed_after_s = steal_fraction_since(times_before), python_speed_index_s()
        paths = {process: Path(f"{stats_path}.{process}.json") for process in TIMED}
        missing = [process for process, path in paths.items() if not path.exists()]
        if code != 0 or missing:
            print(f"tools.lab.frame_costs: error: the run exited {code}" + (f"; no timers from {missing}" if missing else ""),
                  file=sys.stderr)
            return 1
        md = render({process: json.loads(path.read_text()) for process, path in paths.items()},
                    json.loads((run_out / "report.json").read_text()), (speed_before_s, speed_after_s), steal)
    print(md)
    if args.out:
        Path(args.out).write_text(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
