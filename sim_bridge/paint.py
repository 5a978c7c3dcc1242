"""Paint marks: one per touch of the pad on a wall surface (ground truth).

A touch is a run of pad-wall contact; gaps shorter than ``merge_gap_s`` (a
sponge skidding on the surface) belong to the same touch.  The mark is where
the pad first touched.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Mark:
    mark: int
    pos_w: np.ndarray
    time_s: float
    surface: str
    drone_rho: np.ndarray | None = None  # filled by the host: truth in the current odometry frame


class PaintRecorder:
    def __init__(self, merge_gap_s: float = 0.05):
        self.merge_gap_s = merge_gap_s
        self.marks: list[Mark] = []
        self._last_contact_s: float | None = None

    def observe(self, time_s: float, contact_pos_w: np.ndarray | None, surface: str = "") -> Mark | None:
        """Feed the current pad-wall contact (or None); returns a new mark."""
        if contact_pos_w is None:
            return None
        touching = self._last_contact_s is not None and time_s - self._last_contact_s <= self.merge_gap_s
        self._last_contact_s = time_s
        if touching:
            return None
        mark = Mark(len(self.marks), np.array(contact_pos_w, float), time_s, surface)
        self.marks.append(mark)
        return mark
