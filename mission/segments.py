"""Estimators for walls of several flat segments (paper section 5).

Both keep a set of lines in the x-y plane of R_rho.  A line is stored as a unit
normal ``n`` pointing into the wall and an offset ``c`` (n . p = c); its
angle follows :mod:`dotpaint.wall` (n = (sin g, cos g)).  ``paper`` fits
lines to the drone's centre of gravity at contact (the paper's contact
point): the wall surface is that line moved ``pad_reach_m`` further along
``n``, where the pad touches when the drone faces the segment.  ``best``
fits lines to the touch points themselves.

``paper`` is eqs. (13)-(15) as printed (:mod:`mission.segments_paper`); ``best`` is the project's own
(:mod:`mission.segments_best`).  This module holds what both share: the line model and the surface.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from dotpaint import bus, frames
from dotpaint.wall import MAX_ANGLE_DEG
from mission.estimators import NoEstimator, RigidEstimate

MIN_SLOPE_BASE_M = 0.05  # two contacts closer than this in x say nothing about a slope


@dataclass
class Line:
    normal: np.ndarray  # unit, into the wall (+y side)
    offset_m: float
    contacts: list[np.ndarray] = field(default_factory=list)  # (x, y) in R_rho, this frame

    @classmethod
    def through(cls, point: np.ndarray, angle_rad: float) -> Line:
        n = np.array([math.sin(angle_rad), math.cos(angle_rad)])
        return cls(n, float(n @ point))

    @property
    def angle_rad(self) -> float:
        return math.atan2(self.normal[0], self.normal[1])

    def residual_m(self, point: np.ndarray) -> float:
        return float(self.normal @ point - self.offset_m)

    def y_at(self, x_m: float) -> float:
        return (self.offset_m - self.normal[0] * x_m) / self.normal[1]

    def x_span_m(self) -> float:
        return float(np.ptp([c[0] for c in self.contacts])) if len(self.contacts) > 1 else 0.0

    def mean_x_m(self) -> float:
        return float(np.mean([c[0] for c in self.contacts]))


def line_through(p: np.ndarray, q: np.ndarray, fallback_angle_rad: float) -> Line:
    """The line through two contacts; when they share x (same column of the drawing) they fix no
    slope and the line keeps ``fallback_angle_rad`` through the newer one."""
    if abs(q[0] - p[0]) < MIN_SLOPE_BASE_M:
        return Line.through(q, fallback_angle_rad)
    a = (q[1] - p[1]) / (q[0] - p[0])
    return Line.through(q, -math.atan(a))


def intersect_x(a: Line, b: Line) -> float | None:
    m = np.array([a.normal, b.normal])
    if abs(np.linalg.det(m)) < 1e-6:
        return None
    return float(np.linalg.solve(m, [a.offset_m, b.offset_m])[0])


class SegmentsEstimatorBase(NoEstimator):
    """Shared geometry: lines ordered by x, corners, viewer and fresco targets, the published model."""

    surface_shift_m: float  # the wall surface is each line moved this far along its normal

    def __init__(self, initial: RigidEstimate, projection: str, pad_reach_m: float):
        super().__init__(initial)
        self.projection = projection
        self.pad_reach_m = pad_reach_m
        self.lines: list[Line] = []  # in the order they were found
        self.contacts_used = 0
        self._geometry: tuple[list[Line], list[float]] | None = None  # surface lines and corners, until lines change

    def add_contact(self, ref_w: np.ndarray, contact_rho: np.ndarray, psi_rad: float = 0.0) -> RigidEstimate:
        self.contacts_used += 1
        self._add(ref_w, np.asarray(contact_rho, float)[:2], psi_rad)
        self._geometry = None
        return self._estimate

    def _add(self, ref_w: np.ndarray, contact_xy: np.ndarray, psi_rad: float) -> None:
        raise NotImplementedError

    # -- geometry -------------------------------------------------------------
    def _surface_line(self, line: Line) -> Line:
        return Line(line.normal, line.offset_m + self.surface_shift_m, line.contacts)

    def _surface(self) -> tuple[list[Line], list[float]]:
        """The modelled surface: the lines moved by ``surface_shift_m`` ordered by x, and their
        corners (cached: painting asks for it several times a tick)."""
        if self._geometry is None:
            lines = sorted((self._surface_line(line) for line in self.lines),
                           key=lambda line: line.mean_x_m() if line.contacts else 0.0)
            self._geometry = lines, self._corners_x(lines)
        return self._geometry

    def _corners_x(self, lines: list[Line]) -> list[float]:
        """x of the corner between each pair of neighbours (midway between their contacts if parallel)."""
        corners = []
        for left, right in zip(lines, lines[1:]):
            x = intersect_x(left, right)
            lo, hi = max(c[0] for c in left.contacts), min(c[0] for c in right.contacts)
            corners.append(x if x is not None and lo - 0.5 <= x <= hi + 0.5 else (lo + hi) / 2.0)
        return corners

    def line_at_x(self, x_m: float) -> Line:
        lines, corners = self._surface()
        for line, corner in zip(lines, corners):
            if x_m < corner:
                return line
        return lines[-1]

    def _nominal_rho(self, ref_w: np.ndarray) -> np.ndarray:
        e = self._estimate
        return frames.wall_to_rho(ref_w, e.delta_w, e.gamma_rad)

    def _surface_point_viewer(self, x_m: float) -> tuple[np.ndarray, Line]:
        line = self.line_at_x(x_m)
        return np.array([x_m, line.y_at(x_m)]), line

    def _surface_point_fresco(self, arc_m: float, origin_x_m: float) -> tuple[np.ndarray, Line]:
        """Walk ``arc_m`` along the modelled surface from its point at ``origin_x_m`` (left if < 0)."""
        lines, corners = self._surface()
        k = next((i for i, cx in enumerate(corners) if origin_x_m < cx), len(lines) - 1)
        point = np.array([origin_x_m, lines[k].y_at(origin_x_m)])
        left = arc_m < 0
        remaining = abs(arc_m)
        while True:
            line = lines[k]
            d = np.array([line.normal[1], -line.normal[0]]) * (-1.0 if left else 1.0)  # along, left or right
            end_k = k - 1 if left else k
            if (0 <= end_k < len(corners)) and remaining > 0:
                cx = corners[end_k]
                corner = np.array([cx, line.y_at(cx)])
                to_corner = float(np.linalg.norm(corner - point))
                if to_corner < remaining and (corner - point) @ d >= 0:
                    remaining -= to_corner
                    point = corner
                    k = k - 1 if left else k + 1
                    continue
            return point + remaining * d, line

    # -- estimator interface --------------------------------------------------
    def _line_for(self, ref_w: np.ndarray) -> Line | None:
        return self.line_at_x(self._nominal_rho(ref_w)[0]) if self.lines else None

    def target_rho(self, ref_w: np.ndarray) -> np.ndarray:
        nominal = self._nominal_rho(ref_w)
        if not self.lines:
            return nominal
        surface, line = self._surface_point(ref_w, nominal)
        centre = surface - self.pad_reach_m * line.normal
        return np.array([centre[0], centre[1], nominal[2]])

    def _surface_point(self, ref_w: np.ndarray, nominal: np.ndarray) -> tuple[np.ndarray, Line]:
        if self.projection == "fresco":
            origin_x = self._nominal_rho(np.array([0.0, 0.0, ref_w[2]]))[0]
            return self._surface_point_fresco(nominal[0] - origin_x, origin_x)
        return self._surface_point_viewer(nominal[0])

    def yaw_reference_rad(self, ref_w: np.ndarray) -> float:
        """Facing the target's segment; never beyond the +-30 deg a segment may have (dotpaint.wall):
        a line fitted to two noisy contacts can be steeper, and yawing that far puts a rotor guard
        into the wall."""
        line = self._line_for(ref_w)
        return -(self._estimate.gamma_rad if line is None else self._within_wall_range(line.angle_rad))

    def _within_wall_range(self, angle_rad: float) -> float:
        """``angle_rad`` held within the +-30 deg of the assumed heading a segment may have."""
        limit, g = math.radians(MAX_ANGLE_DEG), self._estimate.gamma_rad
        return float(np.clip(angle_rad, g - limit, g + limit))

    def wall_model(self, time_s: float) -> bus.WallModel | None:
        """The modelled surface in R_w: segments left to right, ends at the corners or at the
        outermost contacts."""
        lines, corners = self._surface()
        if not lines:
            return None
        e = self._estimate
        segments = []
        for k, line in enumerate(lines):
            xs = [c[0] for c in line.contacts]
            x0 = corners[k - 1] if k > 0 else min(xs)
            x1 = corners[k] if k < len(corners) else max(xs)
            ends = [frames.rho_to_wall(np.array([x, line.y_at(x), 0.0]), e.delta_w, e.gamma_rad)
                    for x in (x0, x1)]
            angle = math.degrees(line.angle_rad - e.gamma_rad)
            segments.append(bus.WallSegmentModel([float(v) for v in ends[0][:2]], [float(v) for v in ends[1][:2]],
                                                 angle, len(line.contacts)))
        return bus.WallModel(segments, self.contacts_used, time_s)
