"""``python -m tools.lab.error_budget``: where best+vo's error comes from, one error source switched off at a time.

For each wall (the flat wall at γ = +10° and the −10/0/+10 wall of Table 2) the same best+vo mission is flown in
the scenario as it is, with each source of error switched off in turn (the scenario's own knobs: the tracker's
noise, latency, map scale, tracking losses and yaw drift, the crew's re-placement between sorties, the
turbulence, the IMU's noise and biases, the rest of the rough world), and with all of them off (what is left is
the estimator's, the painter's and the EKF's own).  Every run through ``tools.lab.campaign`` (``--scenarios``,
case best+vo, the seeds given), then one table: the RMSE, the spread of the painted dots along the wall and in
height, and the mission computer's position error at the contacts split along the wall, normal to it and in
height (``localizer.csv``), and the painter's steering error: each touch against its aim as the mission computer
saw both (``journal.jsonl``).  A source whose removal lowers the spread along the wall by much is a large term; a
steering error that follows the spread says the dots go astray between the estimate and the touch.

Each source alone (every other one off) is a row too (``--rows alone``); ``--walls`` and ``--rows`` fly a part, the
table shows every row flown so far in ``--out`` under the code's behaviour.

What it cannot say: the terms do not add (they interact through the estimator), so "off in turn" ranks them;
it does not apportion the error exactly.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import statistics
import sys
from pathlib import Path

import numpy as np

from dotpaint.scenario import load_scenario, scenario_toml
from tools.lab import campaign, golden
from tools.provenance import REPO, code_provenance
from tools.results import wall_axes_rho

WALLS = {"flat+10": "flat", "wall3-m10-0-p10": "wall3-m10-0-p10"}  # label -> the scenario it starts from
# source -> {section: {key: the value that switches it off}}
SOURCES = {
    "as is": {},
    "tracker noise": {"vo": {"noise_m": 0.0, "noise_yaw_deg": 0.0}},
    "tracker latency": {"vo": {"latency_s": 0.0}},
    "map scale": {"vo": {"scale_sigma": 0.0}},
    "tracking losses": {"vo": {"loss_rate_per_s": 0.0}},
    "yaw drift": {"vo": {"drift_yaw_deg_per_sqrt_s": 0.0}},
    "crew re-placement": {"battery": {"placement_scatter_m": 0.0}},
    "turbulence": {"disturbances": {"turbulence_sigma_w_mps": 0.0}},
    "IMU noise and bias": {"imu": {"accel_noise_mps2": 0.0, "accel_bias_mps2": 0.0, "gyro_noise_radps": 0.0,
                                   "gyro_bias_radps": 0.0}},
    "rest of the rough world": {"disturbances": {"ground_effect": False, "wall_effect_coefficient": 0.0,
                                                 "motor_thrust_scatter": 0.0, "motor_thrust_noise": 0.0}},
}
ALL_OFF = "all of them"
CASE = "best+vo"


def slug(text: str) -> str:
    return text.replace(" ", "-").replace("+", "p")


def alone(source: str) -> str:
    """The row of ``source`` on alone: every other source off."""
    return f"{source} alone"


def scenario_files(folder: Path) -> dict[tuple[str, str], Path]:
    """One resolved scenario file per (wall, source off), all off, and (wall, source alone):
    {(wall, row): path}."""
    folder.mkdir(parents=True, exist_ok=True)
    files = {}
    everything: dict[str, dict] = {}
    for off in SOURCES.values():
        for section, values in off.items():
            everything.setdefault(section, {}).update(values)
    for wall, base in WALLS.items():
        rows = [*SOURCES.items(), (ALL_OFF, everything)]
        rows += [(alone(source), _all_but(everything, on)) for source, on in SOURCES.items() if on]
        for row, off in rows:
            scenario = load_scenario(base)
            for section, values in off.items():
                scenario = scenario.overridden(section, **values)
            path = folder / f"{slug(wall)}--{slug(row)}.toml"
            path.write_text(scenario_toml(scenario))
            files[(wall, row)] = path
    return files


def _all_but(everything: dict[str, dict], on: dict[str, dict]) -> dict[str, dict]:
    """Every source's switch-off values except those of ``on`` (which keep the scenario's own)."""
    return {section: {k: v for k, v in values.items() if k not in on.get(section, {})}
            for section, values in everything.items()}


def run_errors(run_dir: Path) -> dict[str, float]:
    """A run's painted-dot spread along the wall and in height (drawing dots, cm, 1 sigma), the painter's steering
    error (:func:`steering_errors_cm`), its localiser's RMS error at the contacts along the wall, normal to it and in
    height (cm), and the along-wall spread in parts (:func:`_along_wall_parts_cm`); each file read once."""
    rows = {int(r["index"]): r for r in csv.DictReader(open(run_dir / "dots.csv"))}
    dots = [r for r in rows.values() if r["kind"] == "drawing" and r["painted"] == "1"]
    along = [100 * (float(r["hit_x_m"]) - float(r["ref_x_m"])) for r in dots]
    height = [100 * (float(r["hit_z_m"]) - float(r["ref_z_m"])) for r in dots]
    contacts = list(csv.DictReader(open(run_dir / "localizer.csv")))
    steering = steering_errors_cm(run_dir)

    def rms(key: str) -> float:
        return 100 * math.sqrt(statistics.fmean(float(r[key]) ** 2 for r in contacts))

    return {"along_sd_cm": statistics.pstdev(along), "height_sd_cm": statistics.pstdev(height),
            "steer_along_sd_cm": statistics.pstdev(x for _, x, _ in steering),
            "steer_height_sd_cm": statistics.pstdev(z for _, _, z in steering),
            "loc_along_cm": rms("err_along_wall_m"), "loc_normal_cm": rms("err_normal_m"),
            "loc_height_cm": rms("err_vertical_m"), **_along_wall_parts_cm(rows, steering)}


def steering_errors_cm(run_dir: Path) -> list[tuple[dict, float, float]]:
    """Where each drawing dot's touch was against where the painter aimed it, as the mission computer itself saw
    both (the journal: contact minus target, R_rho), along the wall (the true wall's axis in R_rho at the run's
    gamma: the painter's frame is the tracker's) and in height, cm, in painting order: (journal line, along,
    height)."""
    scenario = load_scenario(str(run_dir / "scenario.toml"))
    wall, gamma_rad = scenario.wall_geometry(), math.radians(scenario.placement.gamma_deg)
    lines = [json.loads(line) for line in open(run_dir / "journal.jsonl")]
    out = []
    for d in lines:
        if d["type"] == "dot" and d["kind"] == "drawing":
            miss = np.subtract(d["contact_rho"], d["target_rho"])
            along, _ = wall_axes_rho(wall, np.array(d["ref_w"]), gamma_rad)
            out.append((d, 100 * float(miss @ along), 100 * float(miss[2])))
    return out


def _along_wall_parts_cm(rows: dict[int, dict], steering: list[tuple[dict, float, float]]) -> dict[str, float]:
    """The along-wall error of a run's drawing dots (painted minus desired, cm; ``rows``: dots.csv by index) split
    into the painter's steering (``steering``: :func:`steering_errors_cm`) and the rest, the mission computer's error of where
    the pad was; the rest into its mean in each sortie about the run's mean (the sortie's frame: the crew's
    placement, the first contacts' registration) and its scatter within a sortie (the localiser).  ``mean`` is the
    run's mean along-wall error, which the RMSE counts and the spread does not.  By construction the spread of
    those dots, squared, is steering**2 + frames**2 + within**2 + cross, cross the steering's covariance with the
    rest, twice (cm**2)."""
    true = np.array([100 * (float(rows[d["index"]]["hit_x_m"]) - float(rows[d["index"]]["ref_x_m"]))
                     for d, _, _ in steering])
    steer = np.array([along for _, along, _ in steering])
    sortie = np.array([d["sortie"] for d, _, _ in steering])
    rest = true - steer
    sortie_mean = np.array([rest[sortie == s].mean() for s in sortie])
    return {"steering_cm": float(steer.std()),
            "frames_cm": float(np.sqrt(np.mean((sortie_mean - rest.mean()) ** 2))),
            "within_cm": float((rest - sortie_mean).std()),
            "cross_cm2": float(2 * np.mean((steer - steer.mean()) * (rest - rest.mean()))),
            "mean_cm": float(true.mean()), "sorties": float(len(set(sortie.tolist())))}


def render(out: Path, files: dict[tuple[str, str], Path], seeds: list[int], command: str) -> str:
    results = json.loads((out / "results.json").read_text())
    by_row = {}
    for r in results:
        by_row.setdefault(r["row"], []).append(r)
    code = code_provenance()
    flown_at = sorted({r["provenance"]["commit"][:12] + (" (dirty)" if r["provenance"].get("dirty") else "")
                       for r in results if r.get("provenance")})
    behaviours = sorted({r["behaviour"][:12] for r in results if r.get("behaviour")})
    lines = ["# best+vo's error budget, one source off at a time", "",
             f"Made by `{command}`, rendered at {code['commit'][:12]}{' (dirty tree)' if code['dirty'] else ''}; "
             f"its runs flown at {', '.join(flown_at)} (behaviour {', '.join(behaviours)}: the golden runs' dots); "
             f"seeds {', '.join(map(str, seeds))}; every run's folder in the campaign's `--out`. Mean over seeds; "
             "spreads are 1 sigma of the drawing dots' painted-minus-desired position, cm; the localiser's error is "
             "its RMS at the contacts, cm (`localizer.csv`); the steering error is the touch against the painter's aim "
             "as the mission computer saw both (`journal.jsonl`: contact minus target; along the wall's axis), 1 "
             "sigma, cm.  The second table of each wall splits the spread along the wall: steering, the sorties' "
             "frames (the rest's mean in each sortie: crew placement, registration), the rest within a sortie, the "
             "steering's covariance with the rest (twice, cm²; the four add in squares to the spread), and the "
             "run's mean along the wall (in the RMSE, not in the spread).", ""]
    for wall in WALLS:
        table = ["| switched off | RMSE | along the wall (sd) | height (sd) | steering along (sd) | "
                 "steering height (sd) | localiser along | normal | height | every dot once |",
                 "|---|---|---|---|---|---|---|---|---|---|"]
        parts = ["| switched off | along the wall (sd) | steering | sorties' frames | within sorties | cross (cm²) | "
                 "mean along | sorties |", "|---|---|---|---|---|---|---|---|"]
        alone_rows = [alone(source) for source, on in SOURCES.items() if on]
        for source in (*SOURCES, ALL_OFF, *alone_rows):
            label = source if source != "as is" else "(nothing: as is)"
            if source == alone_rows[0]:
                table += ["", "Each source alone (every other one off):", "", *table[:2]]
                parts += ["", "Each source alone:", "", *parts[:2]]
            runs = by_row.get(files[(wall, source)].stem, [])
            if not runs:
                table.append(f"| {label} | not flown |||||||||")
                parts.append(f"| {label} | not flown |||||||")
                continue
            folders = [out / campaign.run_name(campaign.Row(r["row"], r["row"], (), None), CASE, r["seed"])
                       for r in runs]
            errors = [run_errors(f) for f in folders]

            def mean(key: str) -> str:
                return f"{statistics.fmean(e[key] for e in errors):.2f}"

            rmse = statistics.fmean(r["rmse_cm"] for r in runs)
            means = " / ".join(f"{e['mean_cm']:+.2f}" for e in errors)
            sorties = " / ".join(str(int(e["sorties"])) for e in errors)
            once = all(r.get("exactly_once") for r in runs)
            table.append(f"| {label} | {rmse:.2f} | {mean('along_sd_cm')} | {mean('height_sd_cm')} | "
                         f"{mean('steer_along_sd_cm')} | {mean('steer_height_sd_cm')} | {mean('loc_along_cm')} | "
                         f"{mean('loc_normal_cm')} | {mean('loc_height_cm')} | {'yes' if once else 'NO'} "
                         f"({len(runs)} runs) |")
            parts.append(f"| {label} | {mean('along_sd_cm')} | {mean('steering_cm')} | "
                         f"{mean('frames_cm')} | {mean('within_cm')} | {mean('cross_cm2')} | "
                         f"{means} | {sorties} |")
        lines += [f"## {wall}", "", *table, "", *parts, ""]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tools.lab.error_budget", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", default="runs/error_budget", help="the campaign's folder (its runs, results.json)")
    p.add_argument("--result", default=str(REPO / "results" / "error_budget.md"))
    p.add_argument("--render-only", action="store_true", help="fly nothing: tabulate what --out holds")
    p.add_argument("--drawing", help="drawing CSV for every run (default: the 140-dot house)")
    p.add_argument("--walls", nargs="+", choices=list(WALLS), default=list(WALLS), help="the walls to fly")
    p.add_argument("--rows", choices=["in-turn", "alone", "all"], default="all",
                   help="fly the rows with one source off in turn (and all off), those with one source alone, or both")
    golden.add_golden_argument(p)
    args = p.parse_args(argv)
    out = Path(args.out)
    files = scenario_files(out / "scenarios")
    flown = [path for (wall, row), path in files.items()
             if wall in args.walls and args.rows in ("all", "alone" if row.endswith(" alone") else "in-turn")]

    def run_campaign(paths: list[Path], *extra: str) -> int:
        return campaign.main(["--scenarios", *map(str, paths), "--cases", CASE, "--seeds", *map(str, args.seeds),
                              "--jobs", str(args.jobs), "--out", str(out), "--no-plots", "--golden", args.golden,
                              *(["--drawing", args.drawing] if args.drawing else []), *extra])

    if not args.render_only and run_campaign(flown) != 0:
        return 1
    run_campaign(list(files.values()), "--render-only")  # results.json of every row flown so far
    command = "python -m tools.lab.error_budget " + " ".join(argv if argv is not None else sys.argv[1:])
    Path(args.result).write_text(render(out, files, args.seeds, command.strip()))
    print(args.result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
