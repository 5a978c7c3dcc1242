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


def registration_dots(drawing: list[Dot], sides: tuple[str, ...]) -> list[Dot]:
    """At the height of the first dot (top right), ``REGISTRATION_MARGIN_M`` beyond the
    drawing's "left" or "right" end, in the order given.

    The flat-wall fit is 2-D (x, y), so what makes the first estimate good is
    distance *along* the wall between contacts: far left, far from the first
    dot.  On a segmented wall the right one shares the first dot's segment.
    """
    first = drawing[paint_order(drawing)[0]]
    ends = {"left": min(d.x_m for d in drawing) - REGISTRATION_MARGIN_M,
            "right": max(d.x_m for d in drawing) + REGISTRATION_MARGIN_M}
    return [Dot(ends[side], first.z_m) for side in sides]


def build_plan(drawing: list[Dot], registration_sides: tuple[str, ...] = ("left",)) -> list[PlannedDot]:
    plan = [PlannedDot(i, "registration", np.array([reg.x_m, 0.0, reg.z_m]), None)
            for i, reg in enumerate(registration_dots(drawing, registration_sides))]
    for seq in paint_order(drawing):
        dot = drawing[seq]
        plan.append(PlannedDot(len(plan), "drawing", np.array([dot.x_m, 0.0, dot.z_m]), seq))
    return plan
