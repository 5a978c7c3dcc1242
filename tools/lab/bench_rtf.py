"""``python -m tools.lab.bench_rtf``: how fast the whole multi-process stack runs, and where the time goes.

For the 140-dot flat mission (gt and vo; in the scenario's rough world, the
default, and in the ideal one) it runs ``dotpaint run`` (lockstep,
every process on loopback, signed) alone on the machine and reports the
real-time factor (RTF: simulated s per wall s, from the mission's start),
each process's CPU milliseconds per simulated second and peak RSS, and the
ratio to bare MuJoCo stepping of the same model measured in the same run
(``sim_bridge.step_bench``: the physical limit).  Then the cost per dot of
grid drawings of 35, 140 and 560 dots at one spacing (it must stay flat: no
part of the stack may slow down with the number of dots).  ``--against REV``
also flies the 140-dot missions with the code of REV (a git worktree),
alternating with HEAD, for a before/after that a machine whose speed drifts
cannot fake; a fixed pure-Python loop timed at the start and the end, and
around every run, says how fast the machine was (``--repeats N`` flies each
140-dot mission N times: one moment is a lottery on a shared host).  Writes ``results/bench.md`` (``--out``) with the
machine and the commit.  A benchmark, not a test: run it on an idle machine.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from dotpaint.choices import Localization
from dotpaint.drawing import Dot, save_drawing
from tools.lab.proc_sampler import TreeSampler
from tools.provenance import REPO, code_provenance

ROLES = ("sim", "mission", "gcs", "run")
GRID_SPACING_M = 0.10  # about the 140-dot drawing's dot spacing
GRID_SHAPES = {35: (7, 5), 140: (14, 10), 560: (28, 20)}  # dots: (columns, rows)


@dataclass
class BenchRun:
    label: str
    localization: str
    world: str  # "rough" (the scenario's disturbances: the default) or "ideal" (--ideal)
    dots: int
    sim_time_s: float
    wall_time_s: float  # from the mission's start (the RTF's clock)
    total_wall_s: float  # the whole ``dotpaint run``: start-up, mission, results
    rtf: float
    usage: dict  # role -> (cpu_s, peak_rss_mb)
    exit_code: int
    speed_index_s: tuple[float, float]  # the machine's Python speed just before and just after the run
    steal_fraction: float  # of the machine's CPU time during the run, taken by the hypervisor for others


def cpu_model() -> str:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor() or "unknown"


def grid_drawing(path: Path, dots: int) -> Path:
    """``dots`` on a centred grid of GRID_SPACING_M (the 560-dot one fills most of the wall)."""
    cols, rows = GRID_SHAPES[dots]
    x0, z0 = -(cols - 1) * GRID_SPACING_M / 2.0, 1.85 - (rows - 1) * GRID_SPACING_M / 2.0
    save_drawing(path, [Dot(round(x0 + c * GRID_SPACING_M, 4), round(z0 + r * GRID_SPACING_M, 4))
                        for r in range(rows) for c in range(cols)])
    return path


def cpu_times() -> tuple[int, int]:
    """(steal, total) clock ticks of all CPUs since boot, from /proc/stat's ``cpu`` line."""
    with open("/proc/stat") as f:
        fields = [int(v) for v in f.readline().split()[1:]]
    return fields[7] if len(fields) > 7 else 0, sum(fields[:8])


def steal_fraction_since(before: tuple[int, int]) -> float:
    """The hypervisor's share of the machine's CPU time since ``before`` (a :func:`cpu_times` reading)."""
    steal, total = cpu_times()
    return (steal - before[0]) / max(1, total - before[1])


def python_speed_index_s() -> float:
    """Seconds for a fixed pure-Python loop (best of 3): how fast this machine runs Python right now."""
    best = float("inf")
    for _ in range(3):
        start, x = time.process_time(), 0.0
        for i in range(2_000_000):
            x += i * 0.5
        best = min(best, time.process_time() - start)
    return best


def run_once(label: str, localization: str, drawing: str | None, instance: int, code: Path = REPO,
             world: str = "rough") -> BenchRun:
    """One ``dotpaint run`` with the code in ``code`` (a checkout: its packages shadow the installed ones)."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "tools.run", "--localization", localization, "--instance", str(instance),
               "--out", tmp, "--quiet"] + (["--drawing", drawing] if drawing else []) + (
               ["--ideal"] if world == "ideal" else [])
        speed_before, times_before = python_speed_index_s(), cpu_times()
        start = time.monotonic()
        proc = subprocess.Popen(cmd, cwd=code)
        sampler = TreeSampler(proc.pid).start()
        exit_code = proc.wait()
        total_wall_s = time.monotonic() - start
        usage = sampler.stop()
        steal = steal_fraction_since(times_before)
        r = json.loads((Path(tmp) / "report.json").read_text())
    return BenchRun(label, localization, world, r["dots_planned"], r["sim_time_s"], r["wall_time_s"], total_wall_s,
                    r["real_time_factor"], {u.role: (u.cpu_s, u.peak_rss_mb) for u in usage.values()}, exit_code,
                    (speed_before, python_speed_index_s()), steal)


def step_limit() -> dict:
    out = subprocess.run([sys.executable, "-m", "sim_bridge.step_bench"], capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def against(rev: str, localizations: list[str], rounds: int, instance: int) -> list[tuple[str, BenchRun, BenchRun]]:
    """The 140-dot missions with the code of ``rev`` and of HEAD, alternating, ``rounds`` times each."""
    pairs = []
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "tree"
        subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(tree), rev], check=True,
                       capture_output=True)
        try:
            for loc in localizations:
                for _ in range(rounds):
                    before = run_once(f"{rev} {loc}", loc, None, instance, tree)
                    after = run_once(f"HEAD {loc}", loc, None, instance)
                    pairs.append((loc, before, after))
                    print(f"{loc}: RTF {before.rtf:.1f} at {rev}, {after.rtf:.1f} at HEAD", flush=True)
        finally:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(tree)], capture_output=True)
    return pairs


def cpu_ms_per_sim_s(run: BenchRun, role: str) -> float:
    return 1000.0 * run.usage.get(role, (float("nan"), 0.0))[0] / run.sim_time_s


def _median(values) -> float:
    return statistics.median(list(values))


def _all_cpu_ms_per_sim_s(run: BenchRun) -> float:
    return 1000.0 * sum(cpu_s for cpu_s, _ in run.usage.values()) / run.sim_time_s


def render_against(rev: str, pairs: list[tuple[str, BenchRun, BenchRun]]) -> list[str]:
    lines = ["", f"## Before and after: the code of {rev} against HEAD", "",
             "The same 140-dot missions (rough world), alternating old and new code (medians of the rounds):", "",
             f"| localization | rounds | RTF at {rev} | RTF at HEAD | speed-up | sim CPU ms/sim s | mission CPU ms/sim s "
             "| all processes CPU ms/sim s | exit codes |", "|---|---|---|---|---|---|---|---|---|"]
    for loc in dict.fromkeys(loc for loc, _, _ in pairs):
        before = [b for k, b, _ in pairs if k == loc]
        after = [a for k, _, a in pairs if k == loc]
        rtf = [_median(r.rtf for r in runs) for runs in (before, after)]
        cells = []
        for role in ("sim", "mission"):
            old, new = (_median(cpu_ms_per_sim_s(r, role) for r in runs) for runs in (before, after))
            cells.append(f"{old:.0f} → {new:.0f}")
        old, new = (_median(_all_cpu_ms_per_sim_s(r) for r in runs) for runs in (before, after))
        codes = sorted({r.exit_code for r in before + after})
        lines.append(f"| {loc} | {len(before)} | {rtf[0]:.1f} | {rtf[1]:.1f} | {rtf[1] / rtf[0]:.2f}× | "
                     + " | ".join(cells) + f" | {old:.0f} → {new:.0f} | {codes} |")
    return lines


def render(runs: list[BenchRun], grids: list[BenchRun], limit: dict, wall_s: float, speed: tuple[float, float],
           before_after: list[str]) -> str:
    prov = code_provenance()
    lines = [
        "# Benchmark: speed of the whole stack",
        "",
        f"Made by `python -m tools.lab.bench_rtf` at commit {prov['commit'][:12]}{' (dirty tree)' if prov['dirty'] else ''}, "
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, in {wall_s:.0f} s.",
        f"Machine: {os.cpu_count()} cores, {cpu_model()}, Python {platform.python_version()}, {platform.system()} "
        f"{platform.release()}.",
        f"Python speed index (a fixed loop, best of 3; lower is faster; this machine's speed drifts): "
        f"{speed[0]:.3f} s at the start, {speed[1]:.3f} s at the end.",
        "",
        "Every process is real: the simulator (MuJoCo + the autopilot), the mission computer, the ground station "
        "and the `dotpaint run` parent, on loopback UDP (signed MAVLink) and zenoh, lockstep at the 2 ms physics "
        "step, 250 Hz control and IMU, 20 ms frames.  RTF = simulated s / wall s from the mission's start; "
        "CPU = user + system time of the process per simulated second (sampled from /proc).",
        "",
        f"Bare MuJoCo (`mj_step` of the same model, free flight): {limit['mj_step_us']:.1f} µs per 2 ms step, "
        f"RTF {limit['mj_step_rtf']:.0f} (the physical limit); `SimVehicle.step` of one 4 ms period: "
        f"{limit['vehicle_step_ideal_us']:.1f} µs in the ideal world (RTF {limit['vehicle_step_ideal_rtf']:.0f}), "
        f"{limit['vehicle_step_rough_us']:.1f} µs in the rough one (RTF {limit['vehicle_step_rough_rtf']:.0f}).",
        "",
        "## The 140-dot flat mission",
        "",
        "Each run's speed index is measured just before and just after it, and its steal (the share of the "
        "machine's CPU time the hypervisor gave to others during the run, /proc/stat): this host's speed moves by "
        "up to 2× within minutes, and each row is only as fast as its moment.",
        "",
        "| world | localization | sim s | wall s | RTF | speed index before / after (s) | steal | % of bare MuJoCo | "
        + " | ".join(f"{r} CPU ms/sim s | {r} peak RSS MB" for r in ROLES) + " | whole run wall s | exit |",
        "|" + "---|" * (8 + 2 * len(ROLES) + 2),
    ]
    for run in runs:
        cells = []
        for role in ROLES:
            cpu_s, rss = run.usage.get(role, (float("nan"), float("nan")))
            cells += [f"{1000.0 * cpu_s / run.sim_time_s:.1f}", f"{rss:.0f}"]
        lines.append(f"| {run.world} | {run.localization} | {run.sim_time_s:.0f} | {run.wall_time_s:.1f} | {run.rtf:.1f} | "
                     f"{run.speed_index_s[0]:.3f} / {run.speed_index_s[1]:.3f} | {100 * run.steal_fraction:.0f} % | "
                     f"{100.0 * run.rtf / limit['mj_step_rtf']:.0f} % | " + " | ".join(cells)
                     + f" | {run.total_wall_s:.1f} | {run.exit_code} |")
    lines += ["", "## Cost per dot (gt, rough world, grid drawings at one spacing)", "",
              f"Grids of {GRID_SPACING_M * 100:.0f} cm spacing; wall and CPU per dot must not grow with the "
              "drawing.", "",
              "| dots | sim s | wall s | RTF | speed index before / after (s) | steal | sim s per dot | wall ms per dot | "
              "CPU ms per dot (all processes) | mission peak RSS MB | exit |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for run in grids:
        cpu_s = sum(c for c, _ in run.usage.values())
        lines.append(f"| {run.dots} | {run.sim_time_s:.0f} | {run.wall_time_s:.1f} | {run.rtf:.1f} | "
                     f"{run.speed_index_s[0]:.3f} / {run.speed_index_s[1]:.3f} | {100 * run.steal_fraction:.0f} % | "
                     f"{run.sim_time_s / run.dots:.2f} | {1000.0 * run.wall_time_s / run.dots:.0f} | "
                     f"{1000.0 * cpu_s / run.dots:.0f} | {run.usage.get('mission', (0, 0))[1]:.0f} | "
                     f"{run.exit_code} |")
    return "\n".join(lines + before_after) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tools.lab.bench_rtf", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--localizations", nargs="+", type=Localization, choices=list(Localization),
                   default=list(Localization))
    p.add_argument("--worlds", nargs="+", default=["rough", "ideal"], choices=["rough", "ideal"],
                   help="the 140-dot missions in the scenario's rough world and in the ideal one (--ideal)")
    p.add_argument("--grids", type=int, nargs="*", default=sorted(GRID_SHAPES), choices=sorted(GRID_SHAPES),
                   help="cost-per-dot drawings (none: skip)")
    p.add_argument("--repeats", type=int, default=1, help="fly each 140-dot mission this many times (one row each)")
    p.add_argument("--instance", type=int, default=5)
    p.add_argument("--against", metavar="REV", help="also fly the 140-dot missions with the code of REV")
    p.add_argument("--rounds", type=int, default=2, help="with --against: old/new pairs per localization")
    p.add_argument("--out", default="results/bench.md")
    args = p.parse_args(argv)
    start = time.monotonic()
    speed_start = python_speed_index_s()
    limit = step_limit()
    runs = []
    for _ in range(args.repeats):
        for world in args.worlds:
            for loc in args.localizations:
                runs.append(run_once(f"140 {loc}", loc, None, args.instance, world=world))
                print(f"{world} {loc}: RTF {runs[-1].rtf:.1f}", flush=True)
    grids = []
    with tempfile.TemporaryDirectory() as tmp:
        for dots in args.grids:
            grids.append(run_once(f"grid {dots}", "gt", str(grid_drawing(Path(tmp) / f"grid{dots}.csv", dots)),
                                  args.instance))
            print(f"grid {dots}: RTF {grids[-1].rtf:.1f}", flush=True)
    pairs = against(args.against, args.localizations, args.rounds, args.instance) if args.against else []
    md = render(runs, grids, limit, time.monotonic() - start, (speed_start, python_speed_index_s()),
                render_against(args.against, pairs) if pairs else [])
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(md)
    print(md)
    return 0 if all(r.exit_code == 0 for r in runs + grids + [r for _, b, a in pairs for r in (b, a)]) else 1


if __name__ == "__main__":
    sys.exit(main())
