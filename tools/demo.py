"""``dotpaint demo``: the paper's estimator and the project's own on the same wall and seed, flown at once, and a
page that puts them side by side with the paper's published number for that wall.

Two whole ``dotpaint run`` missions, identical but for ``--estimator``: ``paper`` (the paper's method as printed)
in ``OUT/paper`` and ``best`` in ``OUT/best``, on instances N and N + 1; any other ``dotpaint run`` option is
passed to both (by default the embedded scenario: the flat wall at γ = +10°, ground truth, the rough world).
``OUT/index.html`` shows both paintings beside each other; each run folder keeps its own ``report.html``.
Exit status: 0 when both missions painted every dot exactly once, else the first non-zero exit of the two.
"""
from __future__ import annotations

import argparse
import html
import signal
import subprocess
import sys
from pathlib import Path

from dotpaint import paper as published
from dotpaint.choices import Estimator, Localization
from tools import run_report

ESTIMATORS = (Estimator.PAPER, Estimator.BEST)


def parse_args(argv: list[str] | None = None) -> tuple[argparse.Namespace, list[str]]:
    p = argparse.ArgumentParser(prog="dotpaint demo", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="runs/demo", help="the demo's folder: paper/, best/ and index.html")
    p.add_argument("--instance", type=int, default=0, help="the paper's run on instance N, best's on N + 1")
    args, run_options = p.parse_known_args(argv)
    if any(option.split("=")[0] in ("--estimator", "--out", "--instance") for option in run_options):
        p.error("--estimator, --out and --instance are the demo's to set (one run per estimator)")
    return args, run_options


def published_cm(report: dict) -> tuple[str, float] | None:
    """The paper's own RMSE for this run's wall and localisation, if the paper flew it: (what it is, cm)."""
    column = published.ESTIMATION_GT if report.get("localization") == Localization.GT else published.ESTIMATION_PTAM
    what = "estimation + GT" if column == published.ESTIMATION_GT else "estimation + PTAM"
    scenario, gamma = report.get("scenario"), report.get("gamma_deg")
    if scenario == "flat" and gamma is not None and float(gamma).is_integer() and int(gamma) in published.TABLE_1:
        return f"Table 1, γ = {int(gamma):+d}°, {what}", published.TABLE_1[int(gamma)][column]
    if scenario in published.TABLE_2:
        return f"Table 2, walls {published.TABLE_2_ANGLES[scenario]}, {what}", published.TABLE_2[scenario][column]
    return None


def write_page(out: Path) -> Path:
    """``index.html``: the two paintings side by side, their numbers, and the paper's."""
    runs = {e: run_report.load_run(out / e.value) for e in ESTIMATORS}
    reference = published_cm(runs[Estimator.PAPER].report)
    rows = []
    for estimator, run in runs.items():
        r, estimate = run.report, run.report.get("estimate") or {}
        rows.append(f"<tr><th>{estimator.value}</th><td>{r['rmse_cm']:.2f} cm</td>"
                    f"<td>{r['dots_painted']}/{r['dots_planned']}{'' if r.get('exactly_once') else ' (not exactly once)'}"
                    f"</td><td>{estimate.get('gamma_deg', float('nan')):+.2f}°</td>"
                    f"<td>{estimate.get('delta_x_m', float('nan')):+.3f} m</td>"
                    f'<td><a href="{estimator.value}/report.html">report</a></td></tr>')
    if reference is not None:
        rows.append(f"<tr><th>the paper</th><td>{reference[1]:.2f} cm</td><td colspan=4>{html.escape(reference[0])}, "
                    "as published (real flights)</td></tr>")
    figures = "".join(f"<figure style='flex:1'>{run_report.img_tag(run_report.figure_png(run_report.drawing_figure(run)), e.value)}"
                      f"<figcaption>{html.escape(e.value)}: desired (circles) and painted (dots)</figcaption></figure>"
                      for e, run in runs.items())
    title = runs[Estimator.PAPER].title.replace(f"{Estimator.PAPER.value}+", "")
    page = (f"<!doctype html><html><head><meta charset='utf-8'><title>dotpaint demo: {html.escape(title)}</title>"
            f"<style>{run_report.PAGE_STYLE}body{{max-width:1600px}}</style></head><body>"
            f"<h1>dotpaint demo</h1><h2>the paper's estimator and best: {html.escape(title)}</h2>"
            "<table><tr><th>estimator</th><th>RMSE of dots</th><th>painted</th><th>γ̂</th><th>δ̂_x</th><th></th></tr>"
            + "".join(rows) + "</table>"
            "<p>The same wall, placement, air and seed. The paper's flat-wall equations as printed (eqs. 3-12) turn the "
            "first contacts into a translation along the wall as well as an angle: at γ ≠ 0 its δ̂_x carries a bias and "
            "the whole drawing lands shifted along the wall. <code>best</code> fits only what contacts observe, the "
            "wall's plane (γ and δ_y), keeps the nominal δ_x, and aims the pad through the drone's lean. "
            "docs/results.md has both estimators on every row of the paper's tables.</p>"
            f"<div style='display:flex;gap:1em'>{figures}</div>"
            + run_report.IMAGE_CHECK + "</body></html>\n")
    path = out / "index.html"
    path.write_text(page, encoding="utf-8")
    return path


def main(argv: list[str] | None = None) -> int:
    args, run_options = parse_args(argv)
    out = Path(args.out)
    procs = [subprocess.Popen([sys.executable, "-m", "tools.run", *run_options, "--estimator", e.value,
                               "--instance", str(args.instance + k), "--out", str(out / e.value)])
             for k, e in enumerate(ESTIMATORS)]
    for signum in (signal.SIGINT, signal.SIGTERM):  # each run stops cleanly and writes what it painted
        signal.signal(signum, lambda received, _: [proc.send_signal(received) for proc in procs])
    codes = [proc.wait() for proc in procs]
    failed = next((code for code in codes if code != 0), 0)
    if all((out / e.value / "report.json").exists() for e in ESTIMATORS):  # a stopped run's, too
        print(write_page(out))
    if failed:
        print(f"dotpaint demo: the runs exited {codes[0]} (paper) and {codes[1]} (best); see their folders in {out}",
              file=sys.stderr)
    return failed


if __name__ == "__main__":
    sys.exit(main())
