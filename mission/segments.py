"""Estimators for walls of several flat segments (paper section 5).

Both keep a set of lines in the x-y plane of R_rho.  A line is stored as a unit
normal ``n`` pointing into the wall and an offset ``c`` (n . p = c); its
angle follows :mod:`dotpaint.wall` (n = (sin g, cos g)).  ``paper`` fits
lines to the drone's centre of gravity at contact (the paper's contact
point): the wall surface is that line moved ``pad_reach_m`` further along
``n``, where the pad touches when the drone faces the segment.  ``best``
fits lines to the touch points themselves.

``paper`` is eqs. (13)-(15) as printed; ``best`` is the project's own, see
:class:`BestSegmentsEstimator`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from dotpaint import bus, frames
from dotpaint.wall import MAX_ANGLE_DEG
from mission.estimators import NoEstimator, RigidEstimate, fit_line_tls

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


class PaperSegmentsEstimator(SegmentsEstimatorBase):
    """Eqs. (13)-(15): a line through the first two contacts; for each later contact i the
    discrepancy eps_i = |a x_i^ref + b - y_i^c| against the current line (eq. 14); above
    ``threshold_m`` (the paper's eps-bar, not given: ours) a new line through contacts i-1 and i,
    otherwise an ordinary least-squares regression y = a x + b over the current segment's
    contacts.  Only y* of later targets moves (eq. 15: y* = a x* + b with the *current* line);
    the yaw faces that line ("orthogonal to the surface model"), the approach stays along
    +y_rho.  No registration dot: the first two drawing dots start the model.

    Degenerate case the paper does not meet: contacts in one column of the drawing share x and
    fix no slope; the line then keeps the previous slope (0 at first) through the newest contact.
    """

    name = "paper"
    registration_sides: tuple[str, ...] = ()
    threshold_m = 0.04

    @property
    def surface_shift_m(self) -> float:  # the paper's lines are of contact points (centres)
        return self.pad_reach_m

    def __init__(self, initial: RigidEstimate, projection: str, pad_reach_m: float):
        super().__init__(initial, projection, pad_reach_m)
        self._previous: np.ndarray | None = None  # the last contact

    def _add(self, ref_w: np.ndarray, c: np.ndarray, psi_rad: float) -> None:
        x_ref = float(self.target_rho(ref_w)[0])
        previous, self._previous = self._previous, c
        if previous is None:
            return
        current = self.lines[-1] if self.lines else None
        fallback = current.angle_rad if current is not None else self._estimate.gamma_rad
        if current is None or abs(current.y_at(x_ref) - c[1]) > self.threshold_m:
            line = line_through(previous, c, fallback)
            line.contacts = [previous, c]
            self.lines.append(line)
            return
        pts = current.contacts + [c]
        xs, ys = np.array([p[0] for p in pts]), np.array([p[1] for p in pts])
        if np.ptp(xs) < MIN_SLOPE_BASE_M:
            line = Line.through(np.array([xs.mean(), ys.mean()]), fallback)
        else:
            a, b = np.polyfit(xs, ys, 1)
            line = Line.through(np.array([0.0, b]), -math.atan(a))
        line.contacts = pts
        self.lines[-1] = line

    def line_at_x(self, x_m: float) -> Line:
        """Eq. (15): the current segment for every later dot (as a surface line)."""
        return self._surface_line(self.lines[-1])

    def target_rho(self, ref_w: np.ndarray) -> np.ndarray:
        """Eq. (15) on the contact line itself (the paper's model is of contact points)."""
        nominal = self._nominal_rho(ref_w)
        if not self.lines:
            return nominal
        if self.projection == "fresco":
            return super().target_rho(ref_w)
        return np.array([nominal[0], self.lines[-1].y_at(nominal[0]), nominal[2]])


class BestSegmentsEstimator(SegmentsEstimatorBase):
    """``best`` on a segmented wall.

    * one registration dot beyond the drawing's right end (where painting starts), so the
      first column is aimed with a line of 0.25 m base;
    * lines by total least squares over each segment's contacts, once they span
      ``min_span_m`` in x; before that a segment keeps the angle it was opened with;
    * a new segment when a contact is more than ``threshold_m`` off the current line (only once
      that line's angle is known), through it and the corner guessed midway from the previous
      contact, so the next dot already faces the new segment (a 30 deg turn still facing the
      old one puts a rotor guard into the wall); it stays tentative until the next contact:
      back on the old line (and closer to it than to the new one), it was a localisation jump
      and folds back; once both lines are fitted the corner is their
      intersection and the contacts are re-partitioned by it (a column just past a corner
      first joins the old segment: its residual is small);
    * a new segment that turns out within ``merge_deg`` of its neighbour is merged back;
    * the drone yaws to face the segment of its target and its centre aims at the surface
      point minus the pad reach along that segment's normal (no lever-arm shift); viewer
      targets are approached along +y_rho (a depth error then moves nothing sideways),
      fresco targets along the segment's normal;
    * after an odometry reset the lines are kept; the first contact of the new frame
      re-anchors the current line's offset and the fit then uses this frame's contacts only.
    """

    name = "best"
    registration_sides = ("right",)
    min_span_m = 0.2
    min_corner_base_m = 0.1
    surface_shift_m = 0.0  # lines through touch points: the surface itself

    def __init__(self, initial: RigidEstimate, projection: str, pad_reach_m: float, contact_sigma_m: float = 0.002):
        """``contact_sigma_m``: the localisation's noise at contacts, which sets the split
        threshold (4 sigma, >= 1.5 cm) and how alike two fitted neighbours may be before they are
        taken for one segment (>= 1.5 deg)."""
        super().__init__(initial, projection, pad_reach_m)
        self.threshold_m = max(0.015, 4.0 * contact_sigma_m)
        self.merge_deg = max(1.5, 200.0 * contact_sigma_m)
        self._fresh_frame = False
        self._tentative = False  # the last segment rests on one contact off its neighbour's line

    def _add(self, ref_w: np.ndarray, contact_xy: np.ndarray, psi_rad: float) -> None:
        """Lines are fitted to where the pad touched (the centre plus the pad reach along +y_b at
        the contact's yaw), so a contact made before the drone faced a new segment is not off."""
        c = contact_xy + self.pad_reach_m * np.array([-math.sin(psi_rad), math.cos(psi_rad)])
        if not self.lines or self._fresh_frame:  # the first line, or the current one re-anchored
            angle = self.lines[-1].angle_rad if self.lines else self._estimate.gamma_rad
            line = Line.through(c, angle)
            line.contacts = [c]
            self.lines[-1:] = [line]
            self._fresh_frame = False
            return
        current = self.lines[-1]
        if self._tentative:
            self._tentative = False
            old_line = self.lines[-2]
            r_old, r_new = abs(old_line.residual_m(c)), abs(current.residual_m(c))
            if r_old <= self.threshold_m and r_old < r_new:  # one jump, not a corner: fold it back
                old_line.contacts.extend(current.contacts + [c])
                del self.lines[-1]
                self._refit(len(self.lines) - 1)
                return
        elif current.x_span_m() >= self.min_span_m and abs(current.residual_m(c)) > self.threshold_m:
            self._open_segment(current, c)
            self._tentative = True
            return
        current.contacts.append(c)
        self._refit(len(self.lines) - 1)
        if len(self.lines) >= 2:
            self._settle_corner()

    def _open_segment(self, current: Line, c: np.ndarray) -> None:
        """Through the contact and the corner guessed midway from the previous contact; when that
        guess is too close to tell a slope (< ``min_corner_base_m``), parallel to the current line."""
        corner_x = (current.contacts[-1][0] + c[0]) / 2.0
        if abs(c[0] - corner_x) >= self.min_corner_base_m:
            line = line_through(np.array([corner_x, current.y_at(corner_x)]), c, current.angle_rad)
        else:
            line = Line.through(c, current.angle_rad)
        line.contacts = [c]
        self.lines.append(line)

    def _refit(self, k: int) -> None:
        """TLS once the contacts span ``min_span_m`` (its angle held within the +-30 deg a segment
        may have), else the same angle through the contacts' mean."""
        line = self.lines[k]
        if line.x_span_m() >= self.min_span_m:
            fitted = Line(*fit_line_tls(line.contacts))
            angle = self._within_wall_range(fitted.angle_rad)
            if angle != fitted.angle_rad:
                fitted = Line.through(np.mean(line.contacts, axis=0), angle)
        else:
            fitted = Line.through(np.mean(line.contacts, axis=0), line.angle_rad)
        fitted.contacts = line.contacts
        self.lines[k] = fitted

    def _settle_corner(self) -> None:
        """Re-partition the last two segments' contacts at their corner; merge them if they are one."""
        old, new = self.lines[-2], self.lines[-1]
        if new.x_span_m() < self.min_span_m:
            return
        if abs(math.degrees(old.angle_rad - new.angle_rad)) < self.merge_deg:
            merged = Line(old.normal, old.offset_m, old.contacts + new.contacts)
            self.lines[-2:] = [merged]
            self._refit(len(self.lines) - 1)
            return
        side = 1.0 if new.mean_x_m() > old.mean_x_m() else -1.0
        for _ in range(2):
            corner_x = intersect_x(old, new)
            if corner_x is None:
                return
            pool = old.contacts + new.contacts
            old_side = [p for p in pool if (p[0] - corner_x) * side < 0]
            new_side = [p for p in pool if (p[0] - corner_x) * side >= 0]
            if len(old_side) < 2 or not new_side:
                return
            old.contacts, new.contacts = old_side, new_side
            self._refit(len(self.lines) - 2)
            self._refit(len(self.lines) - 1)
            old, new = self.lines[-2], self.lines[-1]

    def approach_direction_rho(self, ref_w: np.ndarray) -> np.ndarray:
        line = self._line_for(ref_w)
        if self.projection == "viewer" or line is None:
            return np.array([0.0, 1.0, 0.0])
        return np.array([line.normal[0], line.normal[1], 0.0])

    def new_frame(self) -> None:
        self._tentative = False
        self._fresh_frame = bool(self.lines)
