"""Paint marks: one per touch of the pad on a wall surface (ground truth).

A touch is a run of pad-wall contact; gaps shorter than ``merge_gap_s`` (a
sponge skidding on the surface) belong to the same touch.  The mark is where
the pad first touched, or (``at_centroid``, the rough world) the centre of the
paint it left: the contact points of the whole touch weighted by the normal
force, so a pad that slides or bounces smears its dot where it really went.  A
rebound whose blot overlaps the wet one (centres within two pad radii, within
a second) is the same mark: one connected patch of paint is one dot.  In the
rough world a touch often bounces once, 0.1-0.2 s after the first contact and
2-4 cm from it (seen in every stray mark of the seed-1 scorecard at 1f048f8).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class PaintEvents:
    """What one step did to the paint: marks begun (at their first touch) and marks made final."""

    opened: list["Mark"] = field(default_factory=list)
    final: list["Mark"] = field(default_factory=list)


@dataclass
class Mark:
    mark: int
    pos_w: np.ndarray
    time_s: float
    surface: str
    drone_rho: np.ndarray | None = None  # filled by the host: truth in the current odometry frame


class PaintRecorder:
    def __init__(self, merge_gap_s: float = 0.05, at_centroid: bool = False, blot_radius_m: float = 0.02,
                 rebound_window_s: float = 1.0):
        self.merge_gap_s = merge_gap_s
        self.blot_radius_m = blot_radius_m  # the pad's radius (sim_bridge/world.py)
        self.rebound_window_s = rebound_window_s
        self.at_centroid = at_centroid
        self.marks: list[Mark] = []
        self._last_contact_s: float | None = None
        self._open: Mark | None = None  # the touch going on (at_centroid: its mark is not final yet)
        self._weighted_sum = np.zeros(3)
        self._weight = 0.0

    def observe(self, time_s: float, contact_pos_w: np.ndarray | None, surface: str = "",
                normal_force_n: float = 1.0, events: PaintEvents | None = None) -> PaintEvents:
        """Feed the current pad-wall contact (or None).  A new touch is an ``opened`` mark; without
        ``at_centroid`` it is final at once, with it when the touch is over (:meth:`finished`) or
        when a touch elsewhere begins."""
        events = events if events is not None else PaintEvents()
        if contact_pos_w is None:
            return events
        touching = self._last_contact_s is not None and time_s - self._last_contact_s <= self.merge_gap_s
        if not touching and self.at_centroid:
            touching = self._rebounds(time_s, contact_pos_w)
        self._last_contact_s = time_s
        if not touching:
            if self._open is not None and self.at_centroid:
                events.final.append(self._open)
            self._open = Mark(len(self.marks), np.array(contact_pos_w, float), time_s, surface)
            self.marks.append(self._open)
            self._weighted_sum[:], self._weight = 0.0, 0.0
            events.opened.append(self._open)
            if not self.at_centroid:
                events.final.append(self._open)
        if self.at_centroid:
            weight = max(normal_force_n, 1e-9)
            self._weighted_sum += weight * np.asarray(contact_pos_w, float)
            self._weight += weight
            self._open.pos_w = self._weighted_sum / self._weight
        return events

    def _rebounds(self, time_s: float, contact_pos_w: np.ndarray) -> bool:
        """A sponge bouncing back so that its blot overlaps the wet one, soon after: the same mark."""
        last = self._open
        return (last is not None and time_s - self._last_contact_s <= self.rebound_window_s
                and float(np.linalg.norm(np.asarray(contact_pos_w, float) - last.pos_w)) <= 2.0 * self.blot_radius_m)

    def finished(self, time_s: float, events: PaintEvents | None = None) -> PaintEvents:
        """With ``at_centroid``: the mark of a touch that ended (no contact, not even a rebound, for
        ``rebound_window_s``) is made final, once."""
        events = events if events is not None else PaintEvents()
        if self._open is not None and self.at_centroid and time_s - self._last_contact_s > self.rebound_window_s:
            events.final.append(self._open)
            self._open = None
        return events
