"""``paper`` on a segmented wall: the line set of eqs. (13)-(15) as printed (see
:class:`PaperSegmentsEstimator`); the shared line model is :mod:`mission.segments`."""
from __future__ import annotations

import math

import numpy as np

from mission.estimators import RigidEstimate
from mission.segments import MIN_SLOPE_BASE_M, Line, SegmentsEstimatorBase, line_through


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
