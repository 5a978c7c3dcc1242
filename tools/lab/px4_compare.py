"""Lab: ``results/px4.md``, real PX4 beside the own autopilot, from the run folders ``dotpaint run`` left.

``--runs ROOT``: ``ROOT/<scenario>/{px4,own}_{gt,vo}_s<seed>/report.json``, one table per scenario;
``--speeds ROOT``: ``ROOT/gt_x<speed>/report.json``, PX4 at several speed factors.  Every row comes from a
report, and each kind of row names the command that made it (from the report's provenance).
"""
from __future__ import annotations

import argparse
import json
import re
import statistics
from pathlib import Path

RUN = re.compile(r"^(px4|own)_(gt|vo)_s(\d+)$")
SPEED_RUN = re.compile(r"^gt_x(\d+(?:\.\d+)?)$")


def _reports(root: Path, pattern: re.Pattern) -> list[tuple[re.Match, dict]]:
    found = []
    for folder in sorted(root.iterdir()):
        match = pattern.match(folder.name)
        if match and (folder / "report.json").is_file():
            found.append((match, json.loads((folder / "report.json").read_text())))
    return found


def command(report: dict) -> str:
    a = report["provenance"]["run_args"]
    px4 = ["--autopilot px4 --px4-dir ../shared/px4-sitl", f"--speed {a['speed']:g}"] if a.get("autopilot") == "px4" else []
    return " ".join(["dotpaint run", *px4, f"--scenario {a['scenario']}", f"--drawing tests/fixtures/{Path(a['drawing']).name}",
                     f"--localization {a['localization']}", f"--estimator {a['estimator']}", f"--seed {a['seed']}",
                     "--no-plots"])


def _commit(report: dict) -> str:
    p = report["provenance"]
    return p["commit"][:9] + ("+dirty" if p["dirty"] else "")


def _row(report: dict, *cells: str) -> str:
    return (f"| {' | '.join(cells)} | {report['rmse_cm']:.2f} | {report['dots_painted']}/{report['dots_planned']} | "
            f"{report['stray_marks']} | {report['sorties']} | {report['sim_time_s']:.0f} | {report['phase']} | "
            f"{_commit(report)} |")


def scenario_table(name: str, runs: list[tuple[re.Match, dict]]) -> list[str]:
    lines = [f"## {name}", "", "| autopilot | localisation | seed | RMSE cm | painted / planned | stray | sorties | "
             "sim s | phase | commit |", "|---|---|---|---|---|---|---|---|---|---|"]
    by_kind: dict[tuple[str, str], list[dict]] = {}
    for match, report in sorted(runs, key=lambda mr: (mr[0].group(1), mr[0].group(2), int(mr[0].group(3)))):
        by_kind.setdefault((match.group(1), match.group(2)), []).append(report)
        lines.append(_row(report, match.group(1), match.group(2), match.group(3)))
    lines += ["", "| localisation | mean RMSE own cm | mean RMSE PX4 cm | PX4 / own | every dot once (PX4, own) |",
              "|---|---|---|---|---|"]
    for loc in ("gt", "vo"):
        own, px4 = by_kind.get(("own", loc), []), by_kind.get(("px4", loc), [])
        if own and px4:
            mean_own, mean_px4 = (statistics.mean(r["rmse_cm"] for r in rs) for rs in (own, px4))
            once = [sum(r["exactly_once"] for r in rs) for rs in (px4, own)]
            lines.append(f"| {loc} | {mean_own:.2f} | {mean_px4:.2f} | {mean_px4 / mean_own:.2f} | "
                         f"{once[0]}/{len(px4)}, {once[1]}/{len(own)} |")
    lines += ["", "Commands:", ""] + [f"- `{command(reports[0])}` (and the other seeds)" for reports in by_kind.values()]
    return lines + [""]


def speed_table(runs: list[tuple[re.Match, dict]]) -> list[str]:
    lines = ["## PX4 at several speed factors", "",
             "One run each, gt, seed 1, flat wall; real time factor as measured (simulated s / wall s).", "",
             "| --speed | real-time factor | RMSE cm | painted / planned | stray | sorties | sim s | phase | commit |",
             "|---|---|---|---|---|---|---|---|---|"]
    for match, report in sorted(runs, key=lambda mr: float(mr[0].group(1))):
        lines.append(_row(report, match.group(1), f"{report['real_time_factor']:.2f}"))
    return lines + ["", f"Command: `{command(runs[0][1])}` with each --speed.", ""] if runs else []


def render(runs_root: Path | None, speeds_root: Path | None) -> str:
    lines = ["# Real PX4 beside the own autopilot", "",
             "Made by `python -m tools.lab.px4_compare --runs runs/cmp3 --speeds runs/speed --out results/px4.md`. "
             "The rough world, `tests/fixtures/short_drawing.csv` (12 dots and the estimator's registration dots), "
             "`--estimator best`, PX4 at `--speed 2` unless said. PX4 runs are single runs and not repeatable bit "
             "for bit (docs/px4.md, Time); the own autopilot's are deterministic. Where and why the two differ: docs/px4.md.", ""]
    if runs_root is not None:
        for scenario in sorted(p for p in runs_root.iterdir() if p.is_dir()):
            runs = _reports(scenario, RUN)
            if runs:
                lines += scenario_table(scenario.name, runs)
    if speeds_root is not None:
        lines += speed_table(_reports(speeds_root, SPEED_RUN))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tools.lab.px4_compare", description=__doc__)
    p.add_argument("--runs", type=Path)
    p.add_argument("--speeds", type=Path)
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    args.out.write_text(render(args.runs, args.speeds))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
