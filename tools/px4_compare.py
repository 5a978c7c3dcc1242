"""Lab: ``results/px4.md`` from run folders of both autopilots (``python -m tools.px4_compare RUN_ROOT --out F``).

``RUN_ROOT`` holds ``{px4,own}_{gt,vo}_s<seed>/report.json`` as ``dotpaint run`` leaves them; each cell names
the command that made it (from the report's provenance) and the table the commit.
"""
from __future__ import annotations

import argparse
import json
import re
import statistics
from pathlib import Path

RUN = re.compile(r"^(px4|own)_(gt|vo)_s(\d+)$")


def load_runs(root: Path) -> dict[tuple[str, str], list[dict]]:
    runs: dict[tuple[str, str], list[dict]] = {}
    for folder in sorted(root.iterdir()):
        match = RUN.match(folder.name)
        if match and (folder / "report.json").is_file():
            report = json.loads((folder / "report.json").read_text())
            report["seed"] = int(match.group(3))
            runs.setdefault((match.group(1), match.group(2)), []).append(report)
    return runs


def command(report: dict) -> str:
    a = report["provenance"]["run_args"]
    px4 = ["--autopilot px4 --px4-dir ../shared/px4-sitl", f"--speed {a['speed']:g}"] if a.get("autopilot") == "px4" else []
    drawing = Path(a["drawing"]).name
    return " ".join(["dotpaint run", *px4, f"--drawing tests/fixtures/{drawing}", f"--localization {a['localization']}",
                     f"--estimator {a['estimator']}", f"--seed {a['seed']}", "--no-plots"])


def render(runs: dict[tuple[str, str], list[dict]]) -> str:
    commits = sorted({r["provenance"]["commit"][:9] + ("+dirty" if r["provenance"]["dirty"] else "")
                      for reports in runs.values() for r in reports})
    lines = ["# Real PX4 beside the own autopilot", "",
             f"Made by `python -m tools.px4_compare runs/cmp --out results/px4.md` from runs at {', '.join(commits)}; "
             "flat wall, gamma = +10 deg, the rough world, `tests/fixtures/short_drawing.csv` (12 dots + 2 "
             "registration dots), `--estimator best`. PX4 runs are single, not repeatable bit for bit (docs/px4.md, "
             "Time); the own autopilot's are deterministic.", "",
             "| autopilot | localisation | seed | RMSE cm | dots painted / planned | stray | sorties | sim s | exit |",
             "|---|---|---|---|---|---|---|---|---|"]
    for key in sorted(runs):
        for r in sorted(runs[key], key=lambda r: r["seed"]):
            lines.append(f"| {key[0]} | {key[1]} | {r['seed']} | {r['rmse_cm']:.2f} | {r['dots_painted']}/"
                         f"{r['dots_planned']} | {r['stray_marks']} | {r['sorties']} | {r['sim_time_s']:.0f} | "
                         f"{r['phase']} |")
    lines += ["", "| localisation | mean RMSE own cm | mean RMSE PX4 cm | PX4 / own |", "|---|---|---|---|"]
    for loc in ("gt", "vo"):
        own, px4 = runs.get(("own", loc), []), runs.get(("px4", loc), [])
        if own and px4:
            mean_own = statistics.mean(r["rmse_cm"] for r in own)
            mean_px4 = statistics.mean(r["rmse_cm"] for r in px4)
            lines.append(f"| {loc} | {mean_own:.2f} | {mean_px4:.2f} | {mean_px4 / mean_own:.2f} |")
    lines += ["", "Commands (one per row kind):", ""]
    for key in sorted(runs):
        lines.append(f"- {key[0]} {key[1]}: `{command(runs[key][0])}`")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tools.px4_compare", description=__doc__)
    p.add_argument("root", type=Path)
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    args.out.write_text(render(load_runs(args.root)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
