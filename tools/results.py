"""Scoring a run: paint marks matched to planned dots, dots.csv, report.json.

A dot's ``ref`` is its desired position on the real wall's surface (R_w):
the drawing point the mission computer planned, placed on the true wall by
the run's projection (:mod:`dotpaint.wall`: viewer or fresco; the point
itself on a flat wall).  ``hit`` is the ground-truth paint mark the
simulator recorded for the touch that the mission computer detected.  A mark is matched to a dot when it began within
``MATCH_WINDOW_S`` before the dot's contact detection; a mark matched to no
dot is a stray (painted where no dot was planned, or twice).
"""
from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from dotpaint import bus
from dotpaint.wall import WallGeometry

MATCH_BEFORE_S = 0.3
MATCH_AFTER_S = 0.3
CSV_HEADER = ["index", "kind", "ref_x_m", "ref_y_m", "ref_z_m", "hit_x_m", "hit_y_m", "hit_z_m", "painted"]


def rms_cm(errors_m) -> float:
    """Root mean square of lengths in metres, in centimetres (NaN when there are none)."""
    errors = list(errors_m)
    return float(100.0 * math.sqrt(np.mean(np.square(errors)))) if errors else math.nan


@dataclass
class ScoredDot:
    index: int
    kind: str
    ref_w: np.ndarray
    hit_w: np.ndarray | None
    localizer_error_m: float | None = None  # |contact point - true centre| in the sortie's odometry frame
    contact_time_s: float | None = None
    localizer_error_rho: np.ndarray | None = None  # the same, as a vector in R_rho


@dataclass
class Score:
    dots: list[ScoredDot]
    stray_marks: list[bus.PaintMark]

    @property
    def painted(self) -> int:
        return sum(d.hit_w is not None for d in self.dots)

    @property
    def exactly_once(self) -> bool:
        return self.painted == len(self.dots) and not self.stray_marks

    def localizer_rmse_cm(self) -> float:
        return rms_cm(d.localizer_error_m for d in self.dots if d.localizer_error_m is not None)

    def rmse_cm(self) -> float:
        return rms_cm(np.linalg.norm(d.hit_w - d.ref_w) for d in self.dots if d.kind == "drawing" and d.hit_w is not None)


def match_marks(dots: list[bus.DotState], marks: list[bus.PaintMark],
                place: Callable[[np.ndarray], np.ndarray] = lambda design_w: design_w) -> Score:
    """``place`` maps a planned drawing point to its desired point on the real surface."""
    free = sorted(marks, key=lambda m: m.time_s)
    scored = []
    for dot in sorted(dots, key=lambda d: d.index):
        hit, loc_error, loc_vec = None, None, None
        if dot.painted and dot.contact_time_s is not None:
            candidates = [m for m in free if dot.contact_time_s - MATCH_BEFORE_S <= m.time_s <= dot.contact_time_s + MATCH_AFTER_S]
            if candidates:
                mark = min(candidates, key=lambda m: abs(m.time_s - dot.contact_time_s))
                free.remove(mark)
                hit = np.array(mark.pos_w)
                if mark.drone_rho is not None and dot.contact_rho is not None:
                    loc_vec = np.array(dot.contact_rho) - np.array(mark.drone_rho)
                    loc_error = float(np.linalg.norm(loc_vec))
        scored.append(ScoredDot(dot.index, dot.kind, place(np.array(dot.ref_w)), hit, loc_error, dot.contact_time_s,
                                loc_vec if loc_error is not None else None))
    return Score(scored, free)


def write_dots_csv(path: Path, score: Score) -> None:
    with open(path, "w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        writer.writerow(CSV_HEADER)
        for d in score.dots:
            hit = ["", "", ""] if d.hit_w is None else [f"{v:.5f}" for v in d.hit_w]
            writer.writerow([d.index, d.kind, *(f"{v:.5f}" for v in d.ref_w), *hit, int(d.hit_w is not None)])


def rmse_cm_from_csv(path: Path) -> float:
    """Recompute the report's RMSE from dots.csv alone (used by tests and users)."""
    errors = []
    with open(path, newline="", encoding="utf-8") as f:
        for row in csv.DictReader(f):
            if row["kind"] == "drawing" and row["painted"] == "1":
                ref = np.array([float(row[f"ref_{a}_m"]) for a in "xyz"])
                hit = np.array([float(row[f"hit_{a}_m"]) for a in "xyz"])
                errors.append(np.linalg.norm(hit - ref))
    return rms_cm(errors)


def wall_axes_rho(wall: WallGeometry, ref_w: np.ndarray, gamma_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """(along, normal) of the wall segment behind ``ref_w``, in R_rho of a drone placed at gamma."""
    seg = wall.segments[wall.segment_at_x(ref_w[0])]
    g = math.radians(seg.angle_deg) + gamma_rad
    return np.array([math.cos(g), -math.sin(g), 0.0]), np.array([math.sin(g), math.cos(g), 0.0])


def localizer_in_wall_plane_rmse_cm(score: Score, wall: WallGeometry, gamma_rad: float) -> float:
    """The localiser's error at contacts along the wall and vertically: what no contact with
    that segment can reveal, hence a floor for any estimator on that localisation."""
    errors = []
    for d in score.dots:
        if d.localizer_error_rho is not None:
            _, normal = wall_axes_rho(wall, d.ref_w, gamma_rad)
            errors.append(np.linalg.norm(d.localizer_error_rho - (d.localizer_error_rho @ normal) * normal))
    return rms_cm(errors)


def write_localizer_csv(path: Path, score: Score, wall: WallGeometry, gamma_rad: float) -> None:
    with open(path, "w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        writer.writerow(["index", "contact_time_s", "err_along_wall_m", "err_normal_m", "err_vertical_m"])
        for d in score.dots:
            if d.localizer_error_rho is not None:
                v = d.localizer_error_rho
                along, normal = wall_axes_rho(wall, d.ref_w, gamma_rad)
                writer.writerow([d.index, f"{d.contact_time_s:.3f}", f"{v @ along:.5f}", f"{v @ normal:.5f}",
                                 f"{v[2]:.5f}"])


def score_wall_model(model: bus.WallModel, wall: WallGeometry, x_range_m: tuple[float, float]) -> dict:
    """The estimated segments against the true wall, over the x range the dots cover: for each
    true segment there (>= 0.1 m of it) the angle error of the estimated segment overlapping it
    most; for each true corner there the distance to the nearest estimated corner."""
    lo, hi = x_range_m
    vertices = wall.vertices_xy()
    est_corners = [np.array(s.end_w) for s in model.segments[:-1]]
    angle_errors, corner_errors = [], []
    for k, seg in enumerate(wall.segments):
        a, b = max(vertices[k][0], lo), min(vertices[k + 1][0], hi)
        if b - a < 0.1:
            continue
        overlap = [min(b, s.end_w[0]) - max(a, s.start_w[0]) for s in model.segments]
        best = int(np.argmax(overlap))
        angle_errors.append(model.segments[best].angle_deg - seg.angle_deg if overlap[best] > 0 else math.nan)
    for corner in wall.corners_xy():
        if lo <= corner[0] <= hi:
            corner_errors.append(min((float(np.linalg.norm(c - corner)) for c in est_corners), default=math.nan))
    return {
        "segments_true": len(angle_errors), "segments_estimated": len(model.segments),
        "angle_error_deg": angle_errors, "corner_error_m": corner_errors,
        "max_abs_angle_error_deg": float(np.max(np.abs(angle_errors))) if angle_errors else math.nan,
        "max_corner_error_m": float(np.max(corner_errors)) if corner_errors else math.nan,
    }


def write_report(path: Path, score: Score, estimate: bus.WallEstimate | None, meta: dict) -> dict:
    report = {
        "rmse_cm": score.rmse_cm(),
        "localizer_rmse_cm": score.localizer_rmse_cm(),
        "dots_planned": len(score.dots),
        "dots_painted": score.painted,
        "stray_marks": len(score.stray_marks),
        "stray_marks_at": [{"time_s": m.time_s, "pos_w": m.pos_w, "surface": m.surface} for m in score.stray_marks],
        "exactly_once": score.exactly_once,
        "estimate": None if estimate is None else {
            "delta_x_m": estimate.delta_x_m, "delta_y_m": estimate.delta_y_m, "gamma_deg": estimate.gamma_deg},
        **meta,
    }
    path.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    return report
