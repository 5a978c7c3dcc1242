"""``dotpaint report RUN``: a run folder's ``report.html`` and figures, drawn from its files alone.

Inputs (all written by ``dotpaint run``): report.json (numbers, provenance),
dots.csv (desired and painted dots), bus.jsonl (the mission's zenoh traffic:
estimates, wall models, dot states with contact times), flight.csv (the
simulator's truth, the autopilot's position, battery, mode), and
wall_3d.png (MuJoCo's off-screen picture, :mod:`sim_bridge.render`).  The
page is one self-contained file (images inlined): it opens from a disk, a
mail or a CI artifact with no server.  drawing.png, estimates.png and
errors.png are the same figures as files.
"""
from __future__ import annotations

import base64
import csv
import html
import io
import json
import math
from dataclasses import dataclass
from typing import Callable
from pathlib import Path

import numpy as np

from dotpaint import airframe, bus, frames
from dotpaint.bus import MissionPhase
from dotpaint.flight_log import read_flight_log
from dotpaint.scenario import load_scenario
from dotpaint.wall import WallGeometry
from tools.recording import read_recording

FIGURE_DPI = 100


@dataclass
class RunRecord:
    """Everything a report shows, loaded from one run folder."""

    folder: Path
    report: dict
    dots: list[dict]  # dots.csv rows with floats: index, kind, ref (3), hit (3 or None)
    contact_time_s: dict[int, float]  # dot index -> detected contact time
    estimates: list[bus.WallEstimate]
    wall_models: list[bus.WallModel]
    statuses: list[bus.MissionStatus]
    marks: list[dict]  # the simulator's paint marks (ground truth): mark, pos_w, time_s, surface
    flight: dict[str, np.ndarray] | None
    wall: WallGeometry
    placement: dict[str, float]  # the true delta_x_m, delta_y_m, gamma_deg

    @property
    def title(self) -> str:
        r = self.report
        return (f"{r.get('scenario', '?')}, γ = {r.get('gamma_deg', 0):+g}°, {r.get('estimator', '?')}+"
                f"{r.get('localization', '?')}, seed {r.get('seed', '?')}")


def _read_dots(path: Path) -> list[dict]:
    dots = []
    with open(path, newline="", encoding="utf-8") as f:
        for row in csv.DictReader(f):
            hit = None if row["painted"] != "1" else np.array([float(row[f"hit_{a}_m"]) for a in "xyz"])
            dots.append({"index": int(row["index"]), "kind": row["kind"], "hit": hit,
                         "ref": np.array([float(row[f"ref_{a}_m"]) for a in "xyz"])})
    return dots


def load_run(folder: Path) -> RunRecord:
    """Raises FileNotFoundError naming the first missing file a report needs."""
    report = json.loads((folder / "report.json").read_text())
    run_args = (report.get("provenance") or {}).get("run_args", {})
    placement = {"delta_x_m": run_args.get("delta_x", 0.0), "delta_y_m": run_args.get("delta_y", -frames.NOMINAL_DISTANCE_M),
                 "gamma_deg": report.get("gamma_deg", run_args.get("gamma", 0.0))}
    estimates, models, statuses, marks, contact = [], [], [], [], {}
    if (folder / "bus.jsonl").exists():
        for key, value in read_recording(folder / "bus.jsonl"):
            topic = key.split("/", 2)[-1]
            if topic == "mission/estimate":
                estimates.append(bus.from_dict(bus.WallEstimate, value))
            elif topic == "mission/wall_model":
                models.append(bus.from_dict(bus.WallModel, value))
            elif topic == "mission/status":
                statuses.append(bus.from_dict(bus.MissionStatus, value))
            elif topic.startswith("mission/dot/") and value.get("contact_time_s") is not None:
                contact[int(value["index"])] = float(value["contact_time_s"])
            elif topic.startswith("sim/paint/"):
                marks.append(value)
    flight = read_flight_log(folder / "flight.csv") if (folder / "flight.csv").exists() else None
    scenario = load_scenario(run_args.get("scenario", report.get("scenario", "flat")))
    return RunRecord(folder, report, _read_dots(folder / "dots.csv"), contact, estimates, models, statuses, marks, flight,
                     scenario.wall_geometry(), placement)


# -- figures ------------------------------------------------------------------
def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _finish(fig, ax, xlabel: str, ylabel: str, legend: dict | None = None):
    """Axis labels, the legend (``legend``: its keyword arguments; None: no legend), a tight layout."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if legend is not None:
        ax.legend(**legend)
    fig.tight_layout()
    return fig


def drawing_figure(run: RunRecord):
    """Desired and obtained dots on the wall (paper Figs. 5, 15)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 5.4))
    ref = np.array([d["ref"] for d in run.dots])
    ax.scatter(ref[:, 0], ref[:, 2], s=30, facecolors="none", edgecolors="tab:blue", label="desired")
    hits = [(d["ref"], d["hit"]) for d in run.dots if d["hit"] is not None]
    if hits:
        h = np.array([hw for _, hw in hits])
        ax.scatter(h[:, 0], h[:, 2], s=12, color="goldenrod", label="obtained")
        for rw, hw in hits:
            ax.plot([rw[0], hw[0]], [rw[2], hw[2]], color="grey", lw=0.6)
    strays = run.report.get("stray_marks_at") or []
    if strays:
        s = np.array([m["pos_w"] for m in strays])
        ax.scatter(s[:, 0], s[:, 2], marker="x", color="red", label="stray marks")
    ax.set_aspect("equal")
    ax.set_title(f"{run.title}: RMSE {run.report.get('rmse_cm', math.nan):.2f} cm")
    return _finish(fig, ax, "x_w (m)", "z_w (m)", dict(loc="lower right"))


def estimates_figure(run: RunRecord):
    """delta and gamma estimates over time against the placement (paper Figs. 8, 9).  The paper's
    estimator converges to delta_y plus the pad's lever arm; delta_x is unobservable on a flat wall."""
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    t = [e.time_s for e in run.estimates]
    for ax, key, label in zip(axes, ("delta_x_m", "delta_y_m", "gamma_deg"), ("δx (m)", "δy (m)", "γ (deg)")):
        if t:
            ax.step(t, [getattr(e, key) for e in run.estimates], where="post", label="estimate")
        ax.axhline(run.placement[key], color="grey", ls="--", label="placement")
        ax.set_ylabel(label)
    axes[0].legend(loc="best")
    axes[-1].set_xlabel("simulated time (s)")
    fig.tight_layout()
    return fig


def errors_figure(run: RunRecord):
    """Each drawing dot's error against its contact time (paper Fig. 11)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.5))
    pts = sorted((run.contact_time_s[d["index"]], 100 * float(np.linalg.norm(d["hit"] - d["ref"])))
                 for d in run.dots if d["kind"] == "drawing" and d["hit"] is not None and d["index"] in run.contact_time_s)
    if pts:
        ax.plot(*zip(*pts), ".-", lw=0.6)
    return _finish(fig, ax, "simulated time (s)", "dot error (cm)", None)


def yaw_figure(run: RunRecord):
    """The drone's true heading in R_w over the flight (paper Fig. 10), contacts marked."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.2))
    if run.flight is not None:
        ax.plot(run.flight["time_s"], np.degrees(run.flight["yaw_w_rad"]), lw=0.8, label="true yaw in R_w")
    for t in run.contact_time_s.values():
        ax.axvline(t, color="goldenrod", lw=0.3)
    return _finish(fig, ax, "simulated time (s)", "yaw (deg)", dict(loc="best"))


def estimated_flat_wall_w(run: RunRecord, estimate: bus.WallEstimate, xs: np.ndarray) -> np.ndarray:
    """Where the paper's estimate puts the wall surface, seen in the true R_w.  Its contacts are
    centres of gravity, so its delta_y holds the pad's reach: the surface is that far beyond."""
    g_hat, g = math.radians(estimate.gamma_deg), math.radians(run.placement["gamma_deg"])
    d_hat = np.array([estimate.delta_x_m, estimate.delta_y_m])
    d = np.array([run.placement["delta_x_m"], run.placement["delta_y_m"]])
    def rot(a):
        return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    surface = np.stack([xs, np.full_like(xs, airframe.PAD_REACH_M)], axis=1)
    rho = (surface - d_hat) @ rot(g_hat)  # the estimated surface in R_rho
    return rho @ rot(g).T + d


def wall_model_figure(run: RunRecord):
    """The wall as the mission computer modelled it against the true wall, seen from above (Fig. 16)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4))
    v = run.wall.vertices_xy()
    ax.plot(v[:, 0], v[:, 1], color="black", lw=2, label="true wall")
    if run.wall_models:
        for k, seg in enumerate(run.wall_models[-1].segments):
            ax.plot([seg.start_w[0], seg.end_w[0]], [seg.start_w[1], seg.end_w[1]], color="tab:red", lw=1.5,
                    label="model" if k == 0 else None)
    elif run.estimates:
        xs = np.linspace(v[0, 0], v[-1, 0], 50)
        line = estimated_flat_wall_w(run, run.estimates[-1], xs)
        ax.plot(line[:, 0], line[:, 1], color="tab:red", lw=1.5, label="estimated wall")
    hits = np.array([d["hit"] for d in run.dots if d["hit"] is not None])
    if len(hits):
        ax.scatter(hits[:, 0], hits[:, 1], s=6, color="goldenrod", label="contacts")
    return _finish(fig, ax, "x_w (m)", "y_w (m)", dict(loc="best"))


def battery_figure(run: RunRecord):
    """Battery state of charge over time, armed periods shaded: the sorties."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.2))
    if run.flight is not None:
        t, armed = run.flight["time_s"], run.flight["armed"] > 0.5
        ax.plot(t, 100 * run.flight["battery_fraction"], color="tab:green", label="battery (%)")
        ax.fill_between(t, 0, 100, where=armed, color="tab:blue", alpha=0.12, label="armed")
    ax.set_ylim(0, 100)
    ax.set_title(f"{run.report.get('sorties', '?')} sorties")
    return _finish(fig, ax, "simulated time (s)", "state of charge (%)", dict(loc="lower left"))


def localizer_figure(run: RunRecord):
    """The position the autopilot flies on against the truth, in the sortie's frame (armed only)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.2))
    if run.flight is not None:
        f = run.flight
        err = np.stack([f[f"est_{a}_rho_m"] - f[f"{a}_rho_m"] for a in "xyz"], axis=1) * 100
        flying = (f["armed"] > 0.5) & (f["est_valid"] > 0.5)
        for k, a in enumerate("xyz"):
            ax.plot(f["time_s"][flying], err[flying, k], ".", ms=1, label=f"{a}_rho")
    return _finish(fig, ax, "simulated time (s)", "position error (cm)", dict(loc="best", markerscale=8))


FIGURES = [  # (file written beside the report or None, caption, function)
    ("drawing.png", "Desired and obtained dots (paper Figs. 5, 15). A shift of the whole drawing is what the estimate "
     "left of the placement error (the paper's printed flat-wall equations keep one along the wall at γ ≠ 0); a "
     "scatter of single dots is the air and the localisation at each touch", drawing_figure),
    ("estimates.png", "δ and γ estimates over time against the placement (paper Figs. 8, 9). The paper's δy "
     f"settles {airframe.PAD_REACH_M:.2f} m nearer the wall than the placement: its contacts are the drone's centre, the pad's "
     "reach short of the wall, so that gap is the reach, not an error; δx cannot be observed from contacts on a flat "
     "wall, so its gap there means nothing", estimates_figure),
    (None, "Yaw over time, contacts marked (paper Fig. 10). The drone faces the wall it expects: a gap to the true "
     "wall's angle is the estimate's γ error, and each contact is where it can close", yaw_figure),
    ("errors.png", "Per-dot error over time (paper Fig. 11). Errors that fall as the dots go on are the estimate "
     "converging; a step at a new sortie is the odometry's new frame (vo)", errors_figure),
    (None, "Wall model against the true wall, from above (paper Fig. 16). A corner away from the truth is a segment "
     "boundary no contact has bracketed yet; parts of the wall no dot reaches are never modelled", wall_model_figure),
    (None, "Battery and sorties. Each fall to the reserve is a return for a fresh pack; a sortie ends before a dot "
     "would take the pack below it", battery_figure),
    (None, "Localiser: the autopilot's position minus the truth, in the sortie's frame R_ρ. Zero with ground truth; "
     "with the tracker (vo) its drift, which contacts correct across the wall but not along it", localizer_figure),
]


def figure_png(fig) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=FIGURE_DPI)
    _pyplot().close(fig)
    return buffer.getvalue()


def img_tag(png: bytes, alt: str) -> str:
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{base64.b64encode(png).decode()}">'


# The page checks its own pictures: <body data-loaded="8/8"> once every image has decoded.
IMAGE_CHECK = ("<script>addEventListener('load',()=>{const i=[...document.images];"
               "document.body.dataset.loaded=i.filter(x=>x.complete&&x.naturalWidth>0).length+'/'+i.length})</script>")
PAGE_STYLE = ("body{font-family:sans-serif;margin:2em;max-width:1000px;color:#222}"
              "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:3px 8px;text-align:left}"
              "figure{margin:1.5em 0}img{max-width:100%}figcaption{color:#555;font-size:90%}"
              ".bad{color:#b00}.good{color:#070}")


def summary_rows(report: dict) -> list[tuple[str, str]]:
    prov = report.get("provenance") or {}
    ok = report.get("exactly_once") and report.get("phase") == MissionPhase.COMPLETE
    return [("result", f'<span class="{"good" if ok else "bad"}">{html.escape(str(report.get("phase")))}'
                       f'{", every dot exactly once" if report.get("exactly_once") else ", NOT every dot exactly once"}'
                       f'</span> {html.escape(report.get("message") or "")}'),
            ("RMSE of dots", f"{report.get('rmse_cm', math.nan):.2f} cm"),
            ("dots", f"{report.get('dots_painted')}/{report.get('dots_planned')} painted, "
                     f"{report.get('stray_marks')} stray marks"),
            ("localiser at contacts", f"{report.get('localizer_rmse_cm', math.nan):.2f} cm RMSE"),
            ("sorties", str(report.get("sorties"))),
            ("simulated / wall time", f"{report.get('sim_time_s', 0):.0f} s / {report.get('wall_time_s', 0):.1f} s "
                                      f"(RTF {report.get('real_time_factor', 0):.1f})"),
            ("commit", html.escape(f"{prov.get('commit', '?')[:12]}{' (dirty)' if prov.get('dirty') else ''}"))]


def write_report(folder: Path, picture_ready: Callable[[], object] = lambda: None) -> Path:
    """Write ``report.html`` (and drawing.png, estimates.png, errors.png) into the run folder.

    ``picture_ready``: called once the plots are made, before wall_3d.png is read (a launcher renders it
    in another process meanwhile)."""
    run = load_run(folder)
    figures = []
    for filename, caption, make in FIGURES:
        png = figure_png(make(run))
        if filename is not None:
            (folder / filename).write_bytes(png)
        figures.append(f"<figure>{img_tag(png, caption)}<figcaption>{html.escape(caption)}</figcaption></figure>")
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>dotpaint run: {html.escape(run.title)}"
             f"</title><style>{PAGE_STYLE}</style></head><body><h1>dotpaint run</h1><h2>{html.escape(run.title)}</h2>",
             "<table>" + "".join(f"<tr><th>{k}</th><td>{v}</td></tr>" for k, v in summary_rows(run.report))
             + "</table>"]
    picture_ready()
    picture = folder / "wall_3d.png"
    if picture.exists():
        parts.append(f"<figure>{img_tag(picture.read_bytes(), 'painted wall in 3D')}<figcaption>The painted wall, "
                     "rendered by MuJoCo off-screen (paper Figs. 12, 17)</figcaption></figure>")
    else:
        parts.append("<p class='bad'>No 3D picture: wall_3d.png is missing (see the run's render.log).</p>")
    parts += figures
    parts.append(IMAGE_CHECK + "</body></html>\n")
    path = folder / "report.html"
    path.write_text("".join(parts), encoding="utf-8")
    return path


def main(argv: list[str] | None = None) -> int:
    import argparse
    import sys

    p = argparse.ArgumentParser(prog="dotpaint report", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", type=Path, help="a run folder (dotpaint run --out)")
    args = p.parse_args(argv)
    try:
        print(write_report(args.run))
    except FileNotFoundError as exc:
        print(f"dotpaint report: error: {args.run}: {exc.filename} is missing", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
