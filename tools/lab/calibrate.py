"""``python -m tools.lab.calibrate``: the rough world's one calibrated number, the turbulence intensity.

The calibration cell is the paper's flat wall at gamma = 0 without estimation and with ground-truth
localisation (Table 1: 4.81 cm): no placement error to correct, perfect localisation, so the cell
measures the vehicle in its air alone.  The cell is run (through :mod:`tools.lab.campaign`) at a few
Dryden intensities sigma_w and seeds, RMSE^2 = a + b sigma_w^2 is fitted by least squares (the
dots' error is the still-air floor plus a part that grows with the gusts), and the sigma_w that gives
the paper's value is solved for.  ``results/calibration.md`` gets the runs, the fit and the value;
``flat.toml`` holds it (``[disturbances] turbulence_sigma_w_mps``).  Every other cell is a prediction.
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
from dotpaint.scenario import load_scenario
from tools.lab import golden
from tools.lab import campaign
from dotpaint import paper as published

TARGET_CM = published.TABLE_1[0][2]  # flat, gamma = 0, no estimation + GT


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m tools.lab.calibrate", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sigmas", type=float, nargs="+", default=[0.6, 1.2], help="sigma_w values tried, m/s")
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    p.add_argument("--out", default="runs/calibration")
    p.add_argument("--result", default="results/calibration.md")
    golden.add_golden_argument(p)
    return p.parse_args(argv)


def scenario_file(out: Path, sigma_w_mps: float) -> Path:
    path = out / f"sigma_w-{sigma_w_mps:.3f}.toml"
    path.write_text("# the calibration cell at one turbulence intensity (tools.lab.calibrate)\n"
                    "[placement]\ngamma_deg = 0.0\n\n"
                    f"[disturbances]\nturbulence_sigma_w_mps = {sigma_w_mps!r}\n")
    return path


def fit(sigmas: list[float], rmse_cm: list[float]) -> tuple[float, float]:
    """(a, b) of RMSE^2 = a + b sigma^2, least squares over every run."""
    design = np.column_stack([np.ones(len(sigmas)), np.square(sigmas)])
    (a, b), *_ = np.linalg.lstsq(design, np.square(rmse_cm), rcond=None)
    return float(a), float(b)


def write_result(path: Path, lines: list[str]) -> None:
    """A calibration's page: written (its folder made) and shown."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    files = {scenario_file(out, s).stem: s for s in args.sigmas}
    code = campaign.main(["--scenarios", *(str(out / f"{stem}.toml") for stem in files), "--cases", "none+gt",
                          "--seeds", *map(str, args.seeds), "--jobs", str(args.jobs), "--out", str(out), "--no-plots", "--golden", args.golden])
    results = [r for r in json.loads((out / "results.json").read_text()) if r["row"] in files]
    # a run that lost or doubled a dot still measures the others: it counts, and is named below
    good = [r for r in results if r.get("phase") == MissionPhase.COMPLETE and r.get("rmse_cm") is not None]
    not_once = [r for r in results if r["exit"] != 0]
    a, b = fit([files[r["row"]] for r in good], [r["rmse_cm"] for r in good])
    sigma_star = math.sqrt(max(0.0, TARGET_CM ** 2 - a) / b)
    in_use = load_scenario("flat").disturbances.turbulence_sigma_w_mps
    lines = ["# Calibration of the rough world's one number: the turbulence intensity", "",
             f"Made by `python -m tools.lab.calibrate` ({campaign.provenance_line(results, golden.behaviour_by(args.golden))})", "",
             "Cell: flat wall, γ = 0, no estimation, ground-truth localisation (the paper's Table 1: "
             f"{TARGET_CM} cm). Fit over every run: RMSE² = a + b σ_w².", "",
             "| σ_w (m/s) | RMSE per seed (cm) | mean ± std (cm) |", "|---|---|---|"]
    for stem, sigma in files.items():
        values = [r["rmse_cm"] for r in good if r["row"] == stem]
        lines.append(f"| {sigma:.3f} | {', '.join(f'{v:.2f}' for v in values)} | {campaign.cell(values)} |")
    lines += ["", f"Fit: a = {a:.3f} cm² (still-air floor {math.sqrt(max(a, 0.0)):.2f} cm), b = {b:.3f} cm² per (m/s)².",
              f"**σ_w = {sigma_star:.3f} m/s** gives {TARGET_CM} cm. In use (flat.toml): {in_use:.3f} m/s.", "",
              f"Runs not complete (left out of the fit): {len(results) - len(good)} of {len(results)}. "
              "Runs that did not paint every dot exactly once: " + (", ".join(
                  f"σ_w {files[r['row']]:.3f} seed {r['seed']} ({r.get('dots_painted')}/{r.get('dots_planned')} "
                  f"dots, {r.get('stray_marks')} stray)" for r in not_once) or "none") + "."]
    write_result(Path(args.result), lines)
    return code


if __name__ == "__main__":
    sys.exit(main())
