"""``python -m tools.campaign``: the flat-wall sweep behind Table 1.

Runs ``dotpaint run`` over gamma x case x seed, ``--jobs`` at a time (each
on its own vehicle instance and ports), shows progress, and writes
``table1.md``: mean and spread of the dot RMSE beside the paper's Table 1.
A case is ESTIMATOR+LOCALIZATION, e.g. ``paper+vo`` (the paper's "offset
estimation and PTAM"), ``paper+gt``, ``none+gt``, ``best+vo``, ``best+gt``.
"""
from __future__ import annotations

import argparse
import itertools
import json
import statistics
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

# Paper Table 1 (cm): gamma -> (estimation+PTAM, estimation+GT, none+GT)
PAPER_TABLE_1 = {0: (8.09, 5.67, 4.81), 10: (15.71, 4.67, 15.79), -10: (15.51, 7.71, 14.49),
                 15: (22.68, 7.71, 18.89), -15: (23.37, 11.49, 17.34)}


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m tools.campaign", description=__doc__)
    p.add_argument("--gammas", type=float, nargs="+", default=[0, 10, -10, 15, -15])
    p.add_argument("--cases", nargs="+", default=["paper+vo", "paper+gt", "none+gt", "best+vo", "best+gt"])
    p.add_argument("--seeds", type=int, nargs="+", default=[1])
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", default="runs/campaign")
    p.add_argument("--first-instance", type=int, default=30)
    p.add_argument("--render-only", action="store_true", help="run nothing: tabulate what --out holds")
    p.add_argument("--rerun", nargs="*", default=[], metavar="CASE",
                   help="run these cases again even where --out already holds their reports (others resume)")
    return p.parse_args(argv)


def run_folder(out: Path, gamma: float, case: str, seed: int) -> Path:
    estimator, localization = case.split("+")
    return out / f"g{gamma:+g}_{estimator}_{localization}_s{seed}"


def finished(out: Path, gamma: float, case: str, seed: int) -> dict | None:
    """The result of an earlier campaign into the same folder, if that run completed."""
    path = run_folder(out, gamma, case, seed) / "report.json"
    if not path.exists():
        return None
    report = json.loads(path.read_text())
    if report.get("phase") != "complete":
        return None
    return {**report, "gamma": gamma, "case": case, "seed": seed, "exit": 0 if report.get("exactly_once") else 1}


def run_one(out: Path, instance: int, gamma: float, case: str, seed: int) -> dict:
    estimator, localization = case.split("+")
    folder = run_folder(out, gamma, case, seed)
    proc = subprocess.run([sys.executable, "-m", "tools.run", "--gamma", str(gamma), "--estimator", estimator,
                           "--localization", localization, "--seed", str(seed), "--instance", str(instance),
                           "--out", str(folder), "--quiet"], capture_output=True, text=True)
    report_path = folder / "report.json"
    report = json.loads(report_path.read_text()) if report_path.exists() else {}
    return {**report, "gamma": gamma, "case": case, "seed": seed, "exit": proc.returncode}


def cell(values: list[float]) -> str:
    if not values:
        return "n/a"
    if len(values) == 1:
        return f"{values[0]:.2f}"
    return f"{statistics.mean(values):.2f} ± {statistics.stdev(values):.2f}"


def table(results: list[dict], cases: list[str], gammas: list[float], key: str = "rmse_cm",
          with_paper: bool = True) -> str:
    paper_head = " | paper: est.+PTAM | paper: est.+GT | paper: none+GT" if with_paper else ""
    lines = ["| γ (deg) | " + " | ".join(cases) + paper_head + " |",
             "|" + "---|" * (len(cases) + 1 + 3 * with_paper)]
    for g in gammas:
        ours = [cell([r[key] for r in results if r["gamma"] == g and r["case"] == c and r.get(key) is not None])
                for c in cases]
        paper = " | " + " | ".join(str(v) for v in PAPER_TABLE_1.get(int(g), ("", "", ""))) if with_paper else ""
        lines.append(f"| {g:+g} | " + " | ".join(ours) + paper + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    grid = []
    results = []
    for g, c, sd in itertools.product(args.gammas, args.cases, args.seeds):
        done = None if c in args.rerun else finished(out, g, c, sd)
        if done is None:
            grid.append((g, c, sd))
        else:
            results.append(done)
    if args.render_only:
        grid = []
    print(f"{len(results)} runs already done in {out}, {len(grid)} to run", flush=True)
    with ThreadPoolExecutor(args.jobs) as pool:
        futures = {}
        for i, (g, e, s) in enumerate(grid):
            futures[pool.submit(run_one, out, args.first_instance + i, g, e, s)] = (g, e, s)
        for n, fut in enumerate(as_completed(futures), start=1):
            r = fut.result()
            results.append(r)
            (out / "results.json").write_text(json.dumps(results, indent=2))  # as it goes
            print(f"[{n}/{len(grid)}] gamma={r['gamma']:+g} {r['case']} seed={r['seed']}: "
                  f"rmse={r.get('rmse_cm', float('nan')):.2f} cm exit={r['exit']} rtf={r.get('real_time_factor', 0):.1f}",
                  flush=True)
    (out / "results.json").write_text(json.dumps(results, indent=2))
    seeds = ", ".join(map(str, args.seeds))
    md = (f"RMSE of dot positions (cm), mean ± std over seeds {seeds}; flat wall, delta = [0, -1.1, 0] m, "
          f"141 dots (142 for best).\n\n" + table(results, args.cases, args.gammas)
          + "\nLocaliser error at contacts (RMSE, cm):\n\n"
          + table(results, args.cases, args.gammas, "localizer_rmse_cm", with_paper=False)
          + "\nIts part along the wall and vertical (what no flat-wall contact reveals: a floor for any estimator):\n\n"
          + table(results, args.cases, args.gammas, "localizer_in_wall_plane_rmse_cm", with_paper=False))
    failed = [r for r in results if r["exit"] != 0]
    md += "\nRuns that did not paint every dot exactly once: " + (
        ", ".join(f"γ={r['gamma']:+g} {r['case']} seed {r['seed']} ({r.get('message', '')})" for r in failed)
        if failed else "none") + ".\n"
    (out / "table1.md").write_text(md)
    print(md)
    return 0 if all(r["exit"] == 0 for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
