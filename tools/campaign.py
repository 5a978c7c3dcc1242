"""``python -m tools.campaign``: the sweeps behind the paper's Tables 1 and 2.

``--table 1`` runs the flat wall over gamma; ``--table 2`` the four
three-segment walls (scenarios ``wall3-*``).  Each row x case x seed is one
``dotpaint run``, ``--jobs`` at a time (each on its own vehicle instance and
ports), with progress; ``tableN.md`` gets the mean and spread of the dot
RMSE beside the paper's table.  A case is ESTIMATOR+LOCALIZATION, e.g.
``paper+vo`` (the paper's "estimation and PTAM"), ``paper+gt``, ``none+gt``,
``best+vo``, ``best+gt``.  Finished runs are kept: a campaign resumes, but
only runs whose provenance (report.json: commit and tree, packages, every
argument, the effective scenario and drawing) is what it would run now;
anything else is run again.  ``--jobs`` defaults to the number of cores.
"""
from __future__ import annotations

import argparse
import collections
import itertools
import json
import math
import os
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

from tools import run as dotpaint_run
from tools.provenance import run_provenance, same_run

# The paper's tables (cm): row -> (estimation+PTAM, estimation+GT, none+GT)
PAPER_TABLE_1 = {0: (8.09, 5.67, 4.81), 10: (15.71, 4.67, 15.79), -10: (15.51, 7.71, 14.49),
                 15: (22.68, 7.71, 18.89), -15: (23.37, 11.49, 17.34)}
PAPER_TABLE_2 = {"wall3-m10-0-p10": (3.74, 4.96, 4.68), "wall3-m15-0-p15": (6.75, 5.91, 4.59),
                 "wall3-p10-0-p10": (7.70, 5.85, 5.03), "wall3-m10-0-m10": (5.01, 5.72, 4.63)}
WALL3_ANGLES = {"wall3-m10-0-p10": "−10, 0, +10", "wall3-m15-0-p15": "−15, 0, +15",
                "wall3-p10-0-p10": "+10, 0, +10", "wall3-m10-0-m10": "−10, 0, −10"}
CASES = ["paper+vo", "paper+gt", "none+gt", "best+vo", "best+gt"]


@dataclass(frozen=True)
class Row:
    """One line of a table: the run arguments that make it."""

    label: str
    folder: str
    run_args: tuple[str, ...]
    paper: tuple[float, float, float] | None


def table_rows(table: int, gammas: list[float], projection: str | None, scenarios: list[str]) -> list[Row]:
    extra = ("--projection", projection) if projection else ()
    if scenarios:  # any scenario files, e.g. tools.random_walls
        return [Row(Path(s).stem, Path(s).stem, ("--scenario", s, *extra), None) for s in scenarios]
    if table == 1:
        return [Row(f"{g:+g}", f"g{g:+g}", ("--gamma", str(g)), PAPER_TABLE_1.get(int(g))) for g in gammas]
    suffix = f"_{projection}" if projection else ""
    return [Row(WALL3_ANGLES[s], s + suffix, ("--scenario", s, *extra), PAPER_TABLE_2[s]) for s in PAPER_TABLE_2]


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m tools.campaign", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--table", type=int, choices=[1, 2], default=1)
    p.add_argument("--gammas", type=float, nargs="+", default=[0, 10, -10, 15, -15], help="table 1 rows")
    p.add_argument("--projection", choices=["viewer", "fresco"], help="table 2: override the scenarios' (viewer)")
    p.add_argument("--scenarios", nargs="+", default=[], metavar="FILE",
                   help="table 2 rows from these scenario files instead of the paper's four walls")
    p.add_argument("--cases", nargs="+", default=CASES)
    p.add_argument("--drawing", help="drawing CSV for every run (default: the 140-dot drawing)")
    p.add_argument("--seeds", type=int, nargs="+", default=[1])
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                   help="runs at once (default: the cores; a run's processes take turns in lockstep)")
    p.add_argument("--out", default="runs/campaign")
    p.add_argument("--first-instance", type=int, default=30)
    p.add_argument("--render-only", action="store_true", help="run nothing: tabulate what --out holds")
    p.add_argument("--rerun", nargs="*", default=[], metavar="CASE",
                   help="run these cases again even where --out already holds their reports (others resume)")
    return p.parse_args(argv)


def run_folder(out: Path, row: Row, case: str, seed: int) -> Path:
    estimator, localization = case.split("+")
    return out / f"{row.folder}_{estimator}_{localization}_s{seed}"


def run_argv(out: Path, instance: int, row: Row, case: str, seed: int) -> list[str]:
    estimator, localization = case.split("+")
    return [*row.run_args, "--estimator", estimator, "--localization", localization, "--seed", str(seed),
            "--instance", str(instance), "--out", str(run_folder(out, row, case, seed)), "--quiet"]


def expected_provenance(argv: list[str]) -> dict:
    """The provenance a run of ``argv`` would record with the code as it is now."""
    args = dotpaint_run.parse_args(argv)
    world, _, _ = dotpaint_run.resolve_inputs(args)
    return json.loads(json.dumps(run_provenance(vars(args), world, args.drawing)))


def finished(out: Path, row: Row, case: str, seed: int) -> dict | None:
    """The result of an earlier run into the same folder, if it completed with the code and
    inputs this campaign would use now (else it is stale: run it again)."""
    path = run_folder(out, row, case, seed) / "report.json"
    if not path.exists():
        return None
    report = json.loads(path.read_text())
    if report.get("phase") != "complete" or not same_run(report.get("provenance"),
                                                          expected_provenance(run_argv(out, 0, row, case, seed))):
        return None
    return {**report, "row": row.label, "case": case, "seed": seed, "exit": 0 if report.get("exactly_once") else 1}


def run_one(out: Path, instance: int, row: Row, case: str, seed: int) -> dict:
    folder = run_folder(out, row, case, seed)
    proc = subprocess.run([sys.executable, "-m", "tools.run", *run_argv(out, instance, row, case, seed)],
                          capture_output=True, text=True)
    report_path = folder / "report.json"
    report = json.loads(report_path.read_text()) if report_path.exists() else {}
    return {**report, "row": row.label, "case": case, "seed": seed, "exit": proc.returncode}


def cell(values: list[float]) -> str:
    values = [v for v in values if v is not None and not math.isnan(v)]
    if not values:
        return "n/a"
    if len(values) == 1:
        return f"{values[0]:.2f}"
    return f"{statistics.mean(values):.2f} ± {statistics.stdev(values):.2f}"


def table(results: list[dict], cases: list[str], rows: list[Row], head: str, value=lambda r: r.get("rmse_cm"),
          with_paper: bool = True) -> str:
    paper_head = " | paper: est.+PTAM | paper: est.+GT | paper: none+GT" if with_paper else ""
    lines = [f"| {head} | " + " | ".join(cases) + paper_head + " |",
             "|" + "---|" * (len(cases) + 1 + 3 * with_paper)]
    for row in rows:
        ours = [cell([value(r) for r in results if r["row"] == row.label and r["case"] == c]) for c in cases]
        paper = " | " + " | ".join(str(v) for v in (row.paper or ("", "", ""))) if with_paper else ""
        lines.append(f"| {row.label} | " + " | ".join(ours) + paper + " |")
    return "\n".join(lines) + "\n"


def wall_model_value(key: str, scale: float = 1.0):
    def value(r: dict):
        model = r.get("wall_model")
        return None if not model else model[key] * scale
    return value


def _values(results: list[dict], key: str) -> str:
    """The distinct values of ``key`` over the runs, for a caption."""
    return ", ".join(map(str, sorted({r[key] for r in results if r.get(key) is not None}))) or "n/a"


def provenance_line(results: list[dict]) -> str:
    """Which code made the runs (from their report.json), and how many runs each cell holds."""
    records = [r.get("provenance") or {} for r in results]
    commits = sorted({p.get("commit", "unknown")[:12] + (" (dirty)" if p.get("dirty") else "") for p in records})
    counts = sorted(set(collections.Counter((r["row"], r["case"]) for r in results).values()))
    return (f"Runs: {len(results)}, made at commit {', '.join(commits) or 'n/a'}; runs per cell: "
            f"{'/'.join(map(str, counts)) or 'n/a'}; seeds {_values(results, 'seed')}.")


def render(args: argparse.Namespace, rows: list[Row], results: list[dict]) -> str:
    dots = _values(results, "dots_planned")
    delta = sorted({(r.get("provenance") or {}).get("run_args", {}).get("delta_y") for r in results} - {None})
    delta_text = ", ".join(f"[0, {d:g}, 0]" for d in delta) or "n/a"
    if args.table == 1:
        head = "γ (deg)"
        md = (f"RMSE of dot positions (cm), mean ± std over the seeds; flat wall, delta = {delta_text} m, "
              f"{dots} dots planned.\n\n")
    else:
        head = "angles (deg)"
        projection = args.projection or "viewer"
        walls = ("the scenario files named" if args.scenarios else
                 "three-segment walls (widths 2.0, 1.2, 2.0 m, corners at x ~ ±0.6 m)")
        md = (f"RMSE of dot positions (cm), mean ± std over the seeds; {walls}, placement as assumed, "
              f"delta = {delta_text} m, {projection} projection, {dots} dots planned.\n\n")
    md += provenance_line(results) + "\n\n"
    md += table(results, args.cases, rows, head)
    md += "\nLocaliser error at contacts (RMSE, cm):\n\n" + table(
        results, args.cases, rows, head, lambda r: r.get("localizer_rmse_cm"), with_paper=False)
    md += ("\nIts part along the wall and vertical (what contacts with a flat segment do not reveal):\n\n"
           + table(results, args.cases, rows, head, lambda r: r.get("localizer_in_wall_plane_rmse_cm"),
                   with_paper=False))
    if args.table == 2:
        md += ("\nWall model: largest segment angle error (deg, |estimated - true|) over the segments the drawing "
               "covers:\n\n" + table(results, args.cases, rows, head, wall_model_value("max_abs_angle_error_deg"),
                                     with_paper=False)
               + "\nWall model: largest corner position error (cm; n/a: no model, or a corner not found):\n\n"
               + table(results, args.cases, rows, head, wall_model_value("max_corner_error_m", 100.0),
                       with_paper=False))
    failed = [r for r in results if r["exit"] != 0]
    md += "\nRuns that did not paint every dot exactly once: " + (
        ", ".join(f"{r['row']} {r['case']} seed {r['seed']} ({r.get('message', '')})" for r in failed)
        if failed else "none") + ".\n"
    return md


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = table_rows(args.table, args.gammas, args.projection, args.scenarios)
    if args.drawing:
        rows = [Row(r.label, r.folder, (*r.run_args, "--drawing", args.drawing), r.paper) for r in rows]
    grid = []
    results = []
    for row, c, sd in itertools.product(rows, args.cases, args.seeds):
        done = None if c in args.rerun else finished(out, row, c, sd)
        if done is None:
            grid.append((row, c, sd))
        else:
            results.append(done)
    if args.render_only:
        grid = []
    print(f"{len(results)} runs already done in {out} with this code, {len(grid)} to run, {args.jobs} at a time",
          flush=True)
    start = time.monotonic()
    with ThreadPoolExecutor(args.jobs) as pool:
        futures = [pool.submit(run_one, out, args.first_instance + i, row, c, sd) for i, (row, c, sd) in enumerate(grid)]
        for n, fut in enumerate(as_completed(futures), start=1):
            r = fut.result()
            results.append(r)
            (out / "results.json").write_text(json.dumps(results, indent=2))  # as it goes
            elapsed_s = time.monotonic() - start
            print(f"[{n}/{len(grid)} {elapsed_s:5.0f} s, ETA {elapsed_s / n * (len(grid) - n):4.0f} s] {r['row']} "
                  f"{r['case']} seed={r['seed']}: rmse={r.get('rmse_cm', float('nan')):.2f} cm exit={r['exit']} "
                  f"rtf={r.get('real_time_factor', 0):.1f}", flush=True)
    if grid:
        print(f"{len(grid)} runs in {time.monotonic() - start:.0f} s wall", flush=True)
    (out / "results.json").write_text(json.dumps(results, indent=2))
    md = render(args, rows, results)
    (out / (f"table{args.table}.md" if not args.scenarios else "scenarios.md")).write_text(md)
    print(md)
    return 0 if all(r["exit"] == 0 for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
