"""``python -m tools.lab.calibrate_tracker``: the tracker model's drift, fitted on both tables' PTAM cells.

The tracker model (``sim_bridge/vo.py``) takes every number from the literature but one: how fast
its position bias wanders (``[vo] drift_m_per_sqrt_s``), which the paper does not give and which
sets how far its frame has moved by the time a dot is painted.  That number is fitted here on the
nine cells of the paper's estimation + PTAM column (Table 1: the flat wall at five angles; Table 2:
the four three-segment walls) together, in the rough world, with one value for all walls.

Each cell is run (through :mod:`tools.lab.campaign`, case paper+vo) at a few drift values.  The drift is
a random walk added to everything else, so each cell's RMSE² = a_c + b_c s² (least squares over its
runs); the drift s* minimises the sum over the nine cells of ln(ours / paper)², the error measure of
the scorecard's ×1.5 test.  ``results/tracker_calibration.md`` gets every run, each cell's fit and
its prediction at s*; ``flat.toml`` holds the value.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

from dotpaint.bus import MissionPhase
from dotpaint.scenario import builtin_path, load_scenario
from tools.lab import campaign, golden
from tools.lab.calibrate import fit, write_result
from dotpaint import paper as published
from tools.lab.scorecard import WITHIN, within


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m tools.lab.calibrate_tracker", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--drifts", type=float, nargs="+", default=[0.0025, 0.0008],
                   help="drift_m_per_sqrt_s values tried")
    p.add_argument("--seeds", type=int, nargs="+", default=[1])
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    p.add_argument("--out", default="runs/tracker_calibration")
    p.add_argument("--result", default="results/tracker_calibration.md")
    p.add_argument("--render-only", action="store_true",
                   help="fit and write from the runs in --out as they are (their commit is named), running none")
    golden.add_golden_argument(p)
    return p.parse_args(argv)


def cells() -> dict[str, tuple[str, str, float]]:
    """Each PTAM cell: name -> (its label, the scenario text that makes it, the paper's cm)."""
    out = {f"g{g:+d}": (f"table 1, γ {g:+d}°", f"[placement]\ngamma_deg = {float(g)!r}\n", paper[0])
           for g, paper in published.TABLE_1.items()}
    for name, paper in published.TABLE_2.items():
        out[name] = (f"table 2, {published.TABLE_2_ANGLES[name]}", builtin_path(name).read_text() + "\n", paper[0])
    return out


def scenario_files(out: Path, drift: float) -> dict[str, tuple[str, float]]:
    """One scenario file per cell at this drift: file stem -> (cell name, drift)."""
    files = {}
    for name, (_, text, _) in cells().items():
        stem = f"d{drift:.5f}_{name}"
        (out / f"{stem}.toml").write_text(f"# {name} with the tracker's drift at {drift!r} m/sqrt(s) "
                                          f"(tools.lab.calibrate_tracker)\n{text}\n[vo]\ndrift_m_per_sqrt_s = {drift!r}\n")
        files[stem] = (name, drift)
    return files


def cost(fits: dict[str, tuple[float, float]], papers: dict[str, float], drift: np.ndarray | float):
    """sum over the cells of ln(predicted / paper)^2 at ``drift``."""
    return sum(np.log(np.sqrt(np.maximum(a + b * np.square(drift), 1e-6)) / papers[c]) ** 2
               for c, (a, b) in fits.items())


def best_drift(fits: dict[str, tuple[float, float]], papers: dict[str, float], top: float) -> float:
    """The drift in [0, top] that minimises :func:`cost` (a fine grid: one unknown)."""
    grid = np.linspace(0.0, top, 2001)
    return float(grid[int(np.argmin(cost(fits, papers, grid)))])


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    files = {stem: v for d in args.drifts for stem, v in scenario_files(out, d).items()}
    code = 0 if args.render_only else campaign.main(
        ["--scenarios", *(str(out / f"{stem}.toml") for stem in files), "--cases", "paper+vo",
         "--seeds", *map(str, args.seeds), "--jobs", str(args.jobs), "--out", str(out), "--no-plots", "--golden", args.golden])
    results = [r for r in json.loads((out / "results.json").read_text()) if r["row"] in files]
    good = [r for r in results if r.get("phase") == MissionPhase.COMPLETE and r.get("rmse_cm") is not None]
    table = cells()
    papers = {name: paper for name, (_, _, paper) in table.items()}
    fits = {}
    for name in table:
        mine = [r for r in good if files[r["row"]][0] == name]
        fits[name] = fit([files[r["row"]][1] for r in mine], [r["rmse_cm"] for r in mine])
    drift_star = best_drift(fits, papers, max(args.drifts))
    in_use = load_scenario("flat").vo.drift_m_per_sqrt_s
    lines = ["# Calibration of the tracker model's drift on both tables' PTAM cells", "",
             f"Made by `python -m tools.lab.calibrate_tracker` ({campaign.provenance_line(results, golden.behaviour_by(args.golden))})", "",
             "Case: the paper's estimation + PTAM (paper+vo), in the rough world. Per cell, RMSE² = a + b s² "
             "(s = `[vo] drift_m_per_sqrt_s`); s* minimises Σ ln(ours / paper)² over the nine cells.", "",
             "| cell | paper (cm) | " + " | ".join(f"s = {d:g}" for d in args.drifts)
             + " | fit a (cm²), b (cm² per (m/√s)²) | at s* (cm) | ratio at s* |",
             "|---|---|" + "---|" * len(args.drifts) + "---|---|---|"]
    hits = 0
    for name, (label, _, paper) in table.items():
        measured = []
        for d in args.drifts:
            values = [r["rmse_cm"] for r in good if files[r["row"]] == (name, d)]
            measured.append(campaign.cell(values))
        a, b = fits[name]
        predicted = math.sqrt(max(a + b * drift_star ** 2, 0.0))
        ratio = predicted / paper
        hits += within(ratio)
        lines.append(f"| {label} | {paper:.2f} | " + " | ".join(measured)
                     + f" | {a:.2f}, {b:.3g} | {predicted:.2f} | {ratio:.2f} |")
    bound = " (the lower bound of the range: no drift fits the cells better than any)" if drift_star == 0.0 else ""
    costs = ", ".join(f"{cost(fits, papers, d):.2f} at {d:g}" for d in [0.0, *args.drifts])
    lines += ["", f"**s* = {drift_star:.5f} m/√s**{bound}: {hits} of {len(table)} cells within ×{WITHIN} by the fit. "
              f"In use (flat.toml): {in_use:g} m/√s. Σ ln² by the fit: {costs}.", "",
              f"Runs not complete (left out of the fit): {len(results) - len(good)} of {len(results)}."]
    write_result(Path(args.result), lines)
    return code


if __name__ == "__main__":
    sys.exit(main())
