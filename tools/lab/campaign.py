"""``python -m tools.lab.campaign``: the sweeps behind the paper's Tables 1 and 2.

``--table 1`` runs the flat wall over gamma; ``--table 2`` the four
three-segment walls (scenarios ``wall3-*``).  Each row x case x seed is one
``dotpaint run``, executed on Dask distributed (:mod:`tools.lab.engine`): by
default a local cluster of ``--jobs`` workers (the cores), or the running
cluster at ``--scheduler`` (default: ``$DASK_SCHEDULER_ADDRESS``); each
host gives its runs vehicle instances and ports of their own, and the run
folders come back into ``--out``.  Progress: runs done / running / failed
and the ETA.  ``tableN.md`` gets the mean and spread of the dot
RMSE beside the paper's table.  A case is ESTIMATOR+LOCALIZATION, e.g.
``paper+vo`` (the paper's "estimation and PTAM"), ``paper+gt``, ``none+gt``,
``best+vo``, ``best+gt``.  Finished runs are kept: a campaign resumes, but
only runs whose inputs (report.json: packages, every argument, the effective
scenario and drawing) are what it would run now and whose behaviour stamp
(``behaviour.json``, written beside each run it makes) is the code's
behaviour now: the golden runs' fingerprints (:mod:`tools.lab.golden`),
flown at the start (``--golden fly``) or taken from ``results/golden.json``
(``--golden committed``: right for committed code, which the suite checks).
Anything else is run again.
"""
from __future__ import annotations

import argparse
import collections
import itertools
import json
import math
import os
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from dotpaint.bus import MissionPhase
from tools import run as dotpaint_run
from tools.lab import golden
from tools.lab.campaign_report import write_campaign_report
from dotpaint import paper as published
from tools.lab.engine import EngineOptions, RunOutcome, RunSpec, run_all
from tools.provenance import run_provenance, same_inputs

BEHAVIOUR_STAMP = "behaviour.json"  # in each run folder a campaign made: the behaviour of the code that made it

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
    if scenarios:  # any scenario files, e.g. tools.lab.random_walls
        return [Row(Path(s).stem, Path(s).stem, ("--scenario", s, *extra), None) for s in scenarios]
    if table == 1:
        return [Row(f"{g:+g}", f"g{g:+g}", ("--gamma", str(g)), published.TABLE_1.get(int(g))) for g in gammas]
    suffix = f"_{projection}" if projection else ""
    return [Row(published.TABLE_2_ANGLES[s], s + suffix, ("--scenario", s, *extra), published.TABLE_2[s]) for s in published.TABLE_2]


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m tools.lab.campaign", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--table", type=int, choices=[1, 2], default=1)
    p.add_argument("--gammas", type=float, nargs="+", default=[0, 10, -10, 15, -15], help="table 1 rows")
    p.add_argument("--projection", choices=["viewer", "fresco"], help="table 2: override the scenarios' (viewer)")
    p.add_argument("--scenarios", nargs="+", default=[], metavar="FILE",
                   help="table 2 rows from these scenario files instead of the paper's four walls")
    p.add_argument("--cases", nargs="+", default=CASES)
    p.add_argument("--drawing", help="drawing CSV for every run (default: the 140-dot drawing)")
    p.add_argument("--ideal", action="store_true", help="every run in the ideal world (dotpaint run --ideal)")
    p.add_argument("--seeds", type=int, nargs="+", default=[1])
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                   help="workers of the local cluster: runs at once (default: the cores; a run's processes "
                        "take turns in lockstep)")
    p.add_argument("--scheduler", default=os.environ.get("DASK_SCHEDULER_ADDRESS"), metavar="ADDRESS",
                   help="a running Dask scheduler (e.g. tcp://host:8786) instead of a local cluster")
    p.add_argument("--shared-out", action="store_true",
                   help="with --scheduler: the workers see --out (a shared folder) and write there; "
                        "otherwise each run folder comes back as an archive")
    p.add_argument("--out", default="runs/campaign")
    p.add_argument("--first-instance", type=int, default=30, help="the first vehicle instance tried on each host")
    p.add_argument("--no-plots", action="store_true", help="runs without report.html, figures and replay.mcap")
    p.add_argument("--render-only", action="store_true", help="run nothing: tabulate what --out holds")
    golden.add_golden_argument(p)
    p.add_argument("--rerun", nargs="*", default=[], metavar="CASE",
                   help="run these cases again even where --out already holds their reports (others resume)")
    return p.parse_args(argv)


def run_name(row: Row, case: str, seed: int) -> str:
    estimator, localization = case.split("+")
    return f"{row.folder}_{estimator}_{localization}_s{seed}"


def run_argv(row: Row, case: str, seed: int) -> list[str]:
    """What the run computes; where it runs (instance, folder) is the engine's choice."""
    estimator, localization = case.split("+")
    return [*row.run_args, "--estimator", estimator, "--localization", localization, "--seed", str(seed)]


def expected_provenance(argv: list[str]) -> dict:
    """The provenance a run of ``argv`` would record with the code as it is now."""
    args = dotpaint_run.parse_args(argv)
    world, _, _ = dotpaint_run.resolve_inputs(args)
    return json.loads(json.dumps(run_provenance(vars(args), world, args.drawing)))


def _result(report: dict, row: Row, case: str, seed: int, exit_code: int, behaviour: str | None, **extra) -> dict:
    return {**report, "row": row.label, "case": case, "seed": seed, "exit": exit_code, "behaviour": behaviour,
            **extra}


def stamp(run_dir: Path, behaviour: str) -> None:
    (run_dir / BEHAVIOUR_STAMP).write_text(json.dumps({"behaviour": behaviour}) + "\n")


def stamped_behaviour(run_dir: Path) -> str | None:
    path = run_dir / BEHAVIOUR_STAMP
    return json.loads(path.read_text()).get("behaviour") if path.exists() else None


def finished(out: Path, row: Row, case: str, seed: int, behaviour: str) -> dict | None:
    """The result of an earlier run into the same folder, if it completed with the inputs this campaign
    would use now, made by code of the same ``behaviour`` (else it is stale: run it again)."""
    run_dir = out / run_name(row, case, seed)
    path = run_dir / "report.json"
    if not path.exists() or stamped_behaviour(run_dir) != behaviour:
        return None
    report = json.loads(path.read_text())
    if report.get("phase") != MissionPhase.COMPLETE or not same_inputs(
            report.get("provenance"), expected_provenance(run_argv(row, case, seed))):
        return None
    return _result(report, row, case, seed, 0 if report.get("exactly_once") else 1, behaviour)


def run_spec(row: Row, case: str, seed: int, ship_inputs: bool, no_plots: bool = False) -> RunSpec:
    """``ship_inputs``: the workers may not see this host's files: send the drawing and a
    scenario file along (their content is in the provenance, not their path)."""
    argv = run_argv(row, case, seed) + (["--no-plots"] if no_plots else [])
    inputs = {}
    if ship_inputs:
        for option in ("--drawing", "--scenario"):
            if option in argv and Path(argv[argv.index(option) + 1]).is_file():
                path = Path(argv[argv.index(option) + 1])
                inputs[option] = (path.name, path.read_bytes())
    return RunSpec(run_name(row, case, seed), tuple(argv), inputs, {"row": row, "case": case, "seed": seed})


def collect(out: Path, spec: RunSpec, outcome: RunOutcome, behaviour: str) -> dict:
    """A run's result; its folder stamped with the behaviour of the code that made it."""
    report_path = out / spec.name / "report.json"
    report = json.loads(report_path.read_text()) if report_path.exists() else {}
    if outcome.error and not report:
        report = {"message": outcome.error.splitlines()[-1] if outcome.error else ""}
    if (out / spec.name).is_dir():
        stamp(out / spec.name, behaviour)
    return _result(report, spec.meta["row"], spec.meta["case"], spec.meta["seed"], outcome.exit, behaviour,
                   host=outcome.host)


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


def provenance_line(results: list[dict], behaviour: str) -> str:
    """Which code made the runs (from their report.json), whether it behaves as the code that tabulates them
    (``behaviour``), and how many runs each cell holds."""
    records = [r.get("provenance") or {} for r in results]
    commits = sorted({p.get("commit", "unknown")[:12] + (" (dirty)" if p.get("dirty") else "") for p in records})
    counts = sorted(set(collections.Counter((r["row"], r["case"]) for r in results).values()))
    by_behaviour = collections.Counter(r.get("behaviour") for r in results)
    same = by_behaviour.pop(behaviour, 0)
    code = (f"{'all' if same == len(results) else f'{same} of the {len(results)}'} of the behaviour "
            f"{behaviour[:12]} of the code that tabulated them"
            + "".join(f", {n} of {(b or 'no recorded behaviour')[:12]}" for b, n in sorted(
                by_behaviour.items(), key=lambda item: -item[1])))
    return (f"Runs: {len(results)}, made at commit {', '.join(commits) or 'n/a'} ({code}); runs per cell: "
            f"{'/'.join(map(str, counts)) or 'n/a'}; seeds {_values(results, 'seed')}.")


def render(args: argparse.Namespace, rows: list[Row], results: list[dict], behaviour: str) -> str:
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
    worlds = sorted({"ideal" if (r.get("provenance") or {}).get("run_args", {}).get("ideal", True) else "rough"
                     for r in results})  # runs made before the rough world existed have no "ideal" argument
    md += provenance_line(results, behaviour) + f" World: {', '.join(worlds) or 'n/a'}.\n\n"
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
    extra = (("--drawing", args.drawing) if args.drawing else ()) + (("--ideal",) if args.ideal else ())
    rows = [Row(r.label, r.folder, (*r.run_args, *extra), r.paper) for r in rows]
    behaviour = golden.behaviour_by(args.golden)
    grid = []
    results = []
    for row, c, sd in itertools.product(rows, args.cases, args.seeds):
        done = None if c in args.rerun else finished(out, row, c, sd, behaviour)
        if done is None:
            grid.append((row, c, sd))
        else:
            results.append(done)
    if args.render_only:
        grid = []
    where = args.scheduler or f"a local cluster of {args.jobs} workers"
    print(f"{len(results)} runs already done in {out} by code of this behaviour ({behaviour[:12]}), {len(grid)} "
          f"to run on {where}", flush=True)
    specs = [run_spec(row, c, sd, ship_inputs=bool(args.scheduler) and not args.shared_out, no_plots=args.no_plots)
             for row, c, sd in grid]

    def on_outcome(spec: RunSpec, outcome: RunOutcome, progress: dict) -> None:
        r = collect(out, spec, outcome, behaviour)
        results.append(r)
        (out / "results.json").write_text(json.dumps(results, indent=2))  # as it goes
        print(f"[done {progress['done']}/{progress['total']}, running {progress['running']}, failed "
              f"{progress['failed']} | {progress['elapsed_s']:.0f} s, ETA {progress['eta_s']:.0f} s] {r['row']} "
              f"{r['case']} seed={r['seed']}: rmse={r.get('rmse_cm', float('nan')):.2f} cm exit={r['exit']} "
              f"rtf={r.get('real_time_factor', 0):.1f} on {outcome.host or '?'}", flush=True)

    if specs:
        options = EngineOptions(args.scheduler, args.jobs, args.shared_out, args.first_instance)
        start_s = time.monotonic()
        run_all(specs, out, options, on_outcome)
        print(f"{len(specs)} runs in {time.monotonic() - start_s:.0f} s wall", flush=True)
    (out / "results.json").write_text(json.dumps(results, indent=2))
    md = render(args, rows, results, behaviour)
    (out / (f"table{args.table}.md" if not args.scenarios else "scenarios.md")).write_text(md)
    by_label = {row.label: row for row in rows}
    title = f"dotpaint campaign: table {args.table}" if not args.scenarios else "dotpaint campaign: scenarios"
    write_campaign_report(out, title, md, rows, args.cases, results,
                          lambda r: run_name(by_label[r["row"]], r["case"], r["seed"]))
    print(md)
    return 0 if all(r["exit"] == 0 for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
