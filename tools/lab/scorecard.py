"""``python -m tools.lab.scorecard``: all 27 cells of the paper's Tables 1 and 2 against ours.

Runs both tables through :mod:`tools.lab.campaign` (every case, the seeds given; finished runs of the
same code are reused) and writes ``results/scorecard.md``: for each paper cell our mean ± std, the
ratio, ✓ when within ×1.5 either way, and for every ✗ the reason in one line, computed where a
computation explains it (the geometry of the paper's flat-wall bias, of an unestimated drawing).
The ``best`` cases stand beside each row, with the floor of ``best+vo``: the tracker's in-plane
error at the contacts, which no contact observes.  Beside it, ``table1.md`` and ``table2.md``: the same runs laid
out as the paper's tables (:func:`tools.lab.campaign.render`), so that a case flown again at a later commit
(``--also``) reaches both at once.
"""
from __future__ import annotations

import argparse
import collections
import json
import math
import os
import shutil
import statistics
import sys
from pathlib import Path

from dotpaint.airframe import PAD_REACH_M
from dotpaint.bus import MissionPhase
from tools.lab import campaign, golden
from dotpaint import paper as published
from tools.lab.campaign import BEHAVIOUR_STAMP

PAPER_CASES = ("paper+vo", "paper+gt", "none+gt")  # the paper's three columns, in its order
WITHIN = 1.5
NOMINAL_DISTANCE_M = 1.1  # |delta_y| of the paper's placement
KEPT_FILES = ("report.json", "dots.csv", BEHAVIOUR_STAMP)  # what scores a run again or resumes it: ~12 KB of ~55 MB


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m tools.lab.scorecard", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    p.add_argument("--out", default="runs/scorecard")
    p.add_argument("--result", default="results/scorecard.md")
    p.add_argument("--tables", metavar="DIR",
                   help="where table1.md and table2.md, the same runs as the paper lays its tables out, go "
                        "(default: beside --result)")
    p.add_argument("--render-only", action="store_true",
                   help="run nothing: score the results.json the two campaigns left in --out (whatever commit made them)")
    p.add_argument("--also", nargs="*", default=[], metavar="DIR",
                   help="with --render-only: campaign folders (DIR/table1, DIR/table2) whose runs replace --out's "
                        "of the same row, case and seed (a case run again at a later commit)")
    p.add_argument("--keep-runs", default="results/scorecard_runs", metavar="DIR",
                   help="where the scored runs' summaries go (DIR/tableN/results.json, and each run's report.json "
                        "and dots.csv in DIR/tableN/RUN/): committed, so that `--render-only --out DIR` scores them "
                        "again, a later session's seeds or cells join them with --also, and --resume-from DIR "
                        "goes on where they stopped")
    p.add_argument("--resume-from", nargs="*", default=[], metavar="DIR",
                   help="kept runs (a --keep-runs folder) put into --out before the campaigns run: each is reused "
                        "if its inputs are what the campaign would run now (arguments, scenario, drawing) and its "
                        "behaviour stamp is the code's (--golden), else run again")
    golden.add_golden_argument(p)
    return p.parse_args(argv)


def within(ratio: float) -> bool:
    """The scorecard's test: ours within a factor WITHIN of the paper's, either way."""
    return 1 / WITHIN <= ratio <= WITHIN


def flat_bias_cm(gamma_deg: float) -> float:
    """The along-wall bias the paper's flat-wall equations keep at gamma (paper-notes, checked with an
    independent kinematic replica): (d - L cos gamma) tan gamma."""
    g = math.radians(abs(gamma_deg))
    return 100.0 * (NOMINAL_DISTANCE_M - PAD_REACH_M * math.cos(g)) * math.tan(g)


def unestimated_offset_cm(gamma_deg: float) -> float:
    """Without estimation the drone keeps psi = 0 and flies along y_rho: a drawing placed at gamma lands
    shifted along the wall by |delta_y| tan gamma (the pad is on the flight line)."""
    return 100.0 * NOMINAL_DISTANCE_M * math.tan(math.radians(abs(gamma_deg)))


def reason(table: int, row_key, case: str, paper: float, calibration_cm: float,
           delta_x_cm: float | None = None) -> str:
    """Why a cell is not within x1.5, from what the earlier notes derived and this function computes.
    ``delta_x_cm``: the cell's mean estimated along-wall offset (in still air the printed equations'
    bias itself, with the sign of gamma)."""
    if table == 1 and case == "paper+gt" and row_key != 0:
        bias = math.copysign(flat_bias_cm(row_key), row_key)
        text = (f"the paper's flat-wall equations as printed keep an along-wall bias of (d - L cos γ) tan γ = "
                f"{abs(bias):.1f} cm at this γ (an independent replica agrees): its {paper} cannot come from eqs. 3-12 "
                "as printed")
        if delta_x_cm is not None:
            text += (f". Our δ̂_x is {delta_x_cm:+.1f} cm (the bias alone: {bias:+.1f}): eq. 3 takes the gust-driven "
                     f"misses of the first contacts for a wall translation, {delta_x_cm - bias:+.1f} cm more")
        return text
    if table == 1 and case == "none+gt" and row_key != 0:
        geometry = unestimated_offset_cm(row_key)
        return (f"an unestimated drawing at γ lands |δ_y| tan γ = {geometry:.1f} cm along the wall; with the "
                f"vehicle's own {calibration_cm:.1f} cm: {math.hypot(geometry, calibration_cm):.1f} cm. The paper's "
                f"{paper} is below that geometry")
    if case == "paper+vo":
        own_gt = published.TABLE_1[row_key][1] if table == 1 else published.TABLE_2[row_key][1]
        if paper < own_gt:
            return (f"the paper's PTAM cell ({paper}) is below its own est.+GT cell ({own_gt}): a tracker that adds "
                    "error to ground truth cannot reach it")
        return ("the tracker model has one drift for the nine PTAM cells of both tables (fitted by "
                "tools.lab.calibrate_tracker, results/tracker_calibration.md): not this cell's")
    return "not explained"


def run_code(runs: list[dict], behaviour: str) -> str:
    """Which code made a cell's runs: ``HEAD`` (code that behaves as the tree that scores them: the same golden
    dots, ``behaviour``) or the commits that made them, commits of one behaviour joined by "=", with how many runs
    each when they differ: a mixed card says so cell by cell."""
    commits_by_code: dict[str, list[str]] = collections.defaultdict(list)  # behaviour -> the commit of each run
    for r in runs:
        commit = (r.get("provenance") or {}).get("commit", "unknown")
        if r.get("behaviour") == behaviour:
            commits_by_code["HEAD"].append("HEAD")
        else:
            commits_by_code[r.get("behaviour") or commit].append(commit[:7])
    labels = sorted((("=".join(sorted(set(commits))), len(commits)) for commits in commits_by_code.values()),
                    key=lambda label: (label[0] != "HEAD", label[0]))
    if len(labels) == 1:
        return labels[0][0]
    return ", ".join(f"{label} ×{count}" for label, count in labels)


def _paper_rows() -> list[tuple[int, object, str, tuple[float, float, float]]]:
    rows = [(1, g, f"{g:+d}", values) for g, values in published.TABLE_1.items()]
    return rows + [(2, s, published.TABLE_2_ANGLES[s], values) for s, values in published.TABLE_2.items()]


def _stats(values: list[float]) -> tuple[float | None, str]:
    """(mean or None, the campaign tables' "mean ± std" text)."""
    return (statistics.mean(values) if values else None), campaign.cell(values)


def render(results: dict[int, list[dict]], behaviour: str) -> str:
    def runs(table: int, label: str, case: str, key: str = "rmse_cm") -> list[dict]:
        """Completed runs; one that did not paint every dot exactly once still measures the others (marked †)."""
        return [r for r in results[table] if r["row"] == label and r["case"] == case
                and r.get("phase") == MissionPhase.COMPLETE and r.get(key) is not None]

    def values(table: int, label: str, case: str, key: str = "rmse_cm") -> list[float]:
        return [r[key] for r in runs(table, label, case, key)]

    def delta_x(table: int, label: str, case: str) -> float | None:
        estimates = [r["estimate"]["delta_x_m"] for r in runs(table, label, case) if r.get("estimate")]
        return 100.0 * statistics.mean(estimates) if estimates else None

    def dagger(table: int, label: str, case: str) -> str:
        return " †" if any(r["exit"] != 0 for r in runs(table, label, case)) else ""

    calibration_cm = _stats(values(1, "+0", "none+gt"))[0] or float("nan")
    lines = ["| table | row | paper column | paper (cm) | ours (cm) | ratio | ×1.5 | run code | reason for a miss |",
             "|---|---|---|---|---|---|---|---|---|"]
    best = ["| table | row | best+gt (cm) | best+vo (cm) | best+vo floor: tracker in-plane at contacts (cm) | "
            "paper+vo (cm) | best+vo < paper+vo | run code: best+gt / best+vo |", "|---|---|---|---|---|---|---|---|"]
    hits = 0
    for table, key, label, paper_values in _paper_rows():
        for case, paper in zip(PAPER_CASES, paper_values):
            mean, text = _stats(values(table, label, case))
            if mean is None:
                lines.append(f"| {table} | {label} | {case} | {paper} | n/a | | ✗ | | no finished run |")
                continue
            ratio = mean / paper
            ok = within(ratio)
            hits += ok
            lines.append(f"| {table} | {label} | {case} | {paper} | {text}{dagger(table, label, case)} | {ratio:.2f} | "
                         f"{'✓' if ok else '✗'} | {run_code(runs(table, label, case), behaviour)} | "
                         f"{'' if ok else reason(table, key, case, paper, calibration_cm, delta_x(table, label, case))} |")
        best_gt, best_vo = _stats(values(table, label, "best+gt")), _stats(values(table, label, "best+vo"))
        floor = _stats(values(table, label, "best+vo", "localizer_in_wall_plane_rmse_cm"))[1]
        paper_vo = _stats(values(table, label, "paper+vo"))
        lead = ("n/a" if best_vo[0] is None or paper_vo[0] is None else "✓" if best_vo[0] < paper_vo[0] else "✗")
        codes = " / ".join(run_code(runs(table, label, case), behaviour) or "n/a" for case in ("best+gt", "best+vo"))
        best.append(f"| {table} | {label} | {best_gt[1]} | {best_vo[1]} | {floor} | {paper_vo[1]} | {lead} | {codes} |")
    everything = results[1] + results[2]
    head = ["# Scorecard: the paper's 27 cells (Tables 1 and 2) against ours", "",
            "Made by `python -m tools.lab.scorecard`. " + campaign.provenance_line(everything, behaviour), "",
            f"**{hits} of 27 cells within ×{WITHIN}** (ratio = ours / paper). The world: the rough one of "
            "`flat.toml` (`[disturbances]`, one calibrated number: results/calibration.md). Columns: paper+vo = "
            "the paper's estimation + PTAM, paper+gt = estimation + GT, none+gt = no estimation + GT.", ""]
    failed = [r for r in everything if r["exit"] != 0]
    tail = ["", "## best beside each row", "", *best, "",
            "† Runs that did not paint every dot exactly once (counted: they measure their other dots): " + (", ".join(
                f"table {1 if r in results[1] else 2} row {r['row']} {r['case']} seed {r['seed']} "
                f"({r.get('dots_painted')}/{r.get('dots_planned')} dots, {r.get('stray_marks')} stray)"
                for r in failed) or "none") + "."]
    return "\n".join(head + lines + tail) + "\n"


def paper_layout(table: int, runs: list[dict], seeds: list[int], behaviour: str) -> str:
    """A table's runs as the paper lays it out: every case's mean ± std per row beside the paper's numbers."""
    args = campaign.parse_args(["--table", str(table), "--seeds", *map(str, seeds)])
    rows = campaign.table_rows(table, list(published.TABLE_1), None, [])
    return campaign.render(args, rows, runs, behaviour)


def run_key(result: dict) -> tuple[str, str, int]:
    """What a run is a sample of: (row, case, seed); a later run of the same key replaces it."""
    return result["row"], result["case"], result["seed"]


def restore_kept_runs(kept: Path, out: Path) -> int:
    """Put the kept runs of ``kept`` into the campaign folder ``out`` where it has none of that name: the
    campaign decides from each report.json whether it is still valid.  Returns how many were put there."""
    count = 0
    for run in sorted(p for p in kept.iterdir() if p.is_dir()) if kept.is_dir() else []:
        if not (out / run.name).exists():
            shutil.copytree(run, out / run.name)
            count += 1
    return count


def keep(table: int, results: list[dict], sources: dict[tuple, Path], kept: Path) -> None:
    """Write the scored runs' summaries and each run's :data:`KEPT_FILES` (where its folder is at hand) to ``kept``."""
    kept.mkdir(parents=True, exist_ok=True)
    (kept / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    rows = {row.label: row for row in campaign.table_rows(table, list(published.TABLE_1), None, [])}
    for r in results:
        name = campaign.run_name(rows[r["row"]], r["case"], r["seed"])
        source, target = sources[run_key(r)] / name, kept / name
        if not source.is_dir() or (target.exists() and target.samefile(source)):
            continue
        target.mkdir(exist_ok=True)
        for file in KEPT_FILES:
            if (source / file).exists():
                shutil.copyfile(source / file, target / file)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    out = Path(args.out)
    codes, results = [], {}
    for table in (1, 2):
        folder = out / f"table{table}"
        if not args.render_only:
            for kept in args.resume_from:
                print(f"{restore_kept_runs(Path(kept) / f'table{table}', folder)} kept runs put into {folder}",
                      flush=True)
            codes.append(campaign.main(["--table", str(table), "--seeds", *map(str, args.seeds), "--jobs",
                                        str(args.jobs), "--out", str(folder), "--no-plots", "--golden", args.golden]))
        results[table] = json.loads((folder / "results.json").read_text())
        sources = {run_key(r): folder for r in results[table]}
        for other in args.also:
            path = Path(other) / f"table{table}" / "results.json"
            newer = json.loads(path.read_text()) if path.exists() else []
            keys = {run_key(r) for r in newer}
            results[table] = [r for r in results[table] if run_key(r) not in keys] + newer
            sources.update({key: path.parent for key in keys})
        keep(table, results[table], sources, Path(args.keep_runs) / f"table{table}")
    behaviour = golden.behaviour_by(args.golden)
    md = render(results, behaviour)
    Path(args.result).parent.mkdir(parents=True, exist_ok=True)
    Path(args.result).write_text(md)
    tables = Path(args.tables) if args.tables else Path(args.result).parent
    tables.mkdir(parents=True, exist_ok=True)
    for table, runs in results.items():
        (tables / f"table{table}.md").write_text(paper_layout(table, runs, args.seeds, behaviour))
    print(md)
    return max(codes, default=0)


if __name__ == "__main__":
    sys.exit(main())
