"""The list of dots to paint: a registration dot, then the drawing in paint order."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dotpaint.drawing import Dot, paint_order

REGISTRATION_MARGIN_M = 0.25


@dataclass
class PlannedDot:
    index: int
    kind: str  # "registration" or "drawing"
    ref_w: np.ndarray
    item_seq: int | None  # the dot's index in the uploaded drawing (None: registration)


def registration_dot(drawing: list[Dot]) -> Dot:
    """Far from the first dot (top right): beyond the drawing's left edge, same height.

    The flat-wall fit is 2-D (x, y), so what makes the first estimate good is
    distance *along* the wall from the first drawing dot.
    """
    first = drawing[paint_order(drawing)[0]]
    left = min(d.x_m for d in drawing)
    return Dot(left - REGISTRATION_MARGIN_M, first.z_m)


def build_plan(drawing: list[Dot]) -> list[PlannedDot]:
    reg = registration_dot(drawing)
    plan = [PlannedDot(0, "registration", np.array([reg.x_m, 0.0, reg.z_m]), None)]
    for seq in paint_order(drawing):
        dot = drawing[seq]
        plan.append(PlannedDot(len(plan), "drawing", np.array([dot.x_m, 0.0, dot.z_m]), seq))
    return plan
