"""``best`` on a segmented wall: the project's own line set (see :class:`BestSegmentsEstimator`);
the shared line model is :mod:`mission.segments`."""
from __future__ import annotations

import math

import numpy as np

from mission.estimators import RigidEstimate, fit_line_tls
from mission.segments import Line, SegmentsEstimatorBase, intersect_x, line_through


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
