"""Every check made on user input before anything starts, in one place.

A refusal is an :class:`InputError` whose text names the file and line, or the
option, and what is wrong; the commands print it on one line and exit 2.
"""
from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dotpaint.airframe import PAD_DIAMETER_M
from dotpaint.drawing import Dot
from dotpaint.mission_items import MAX_ITEMS
from dotpaint.wall import HEIGHT_M, MAX_ANGLE_DEG, WallGeometry

EDGE_MARGIN_M = 0.5  # room at each end of the wall for a registration dot (0.25 m out) and the drone's half span
MIN_DOT_HEIGHT_M = 0.3  # lower, the rotors reach the floor's ground effect and the landing detector
MAX_DOT_HEIGHT_M = HEIGHT_M - 0.3  # the pad stays on the wall, not over its top edge


@dataclass(frozen=True)
class Range:
    """An option's accepted values: low..high, each end included unless said open."""

    low: float
    high: float
    low_open: bool = False
    high_open: bool = False

    def __contains__(self, value: float) -> bool:
        return (math.isfinite(value) and (self.low < value if self.low_open else self.low <= value)
                and (value < self.high if self.high_open else value <= self.high))

    def __str__(self) -> str:
        excluded = [f"{end:g}" for end, is_open in ((self.low, self.low_open), (self.high, self.high_open)) if is_open]
        return f"{self.low:g}..{self.high:g}" + (f", {' and '.join(excluded)} excluded" if excluded else "")


# The numeric options' accepted values, by flag: one table for every command that takes the option (run, sim,
# mission).  Placement: what the paper tests and more (gamma within
# the +-30 deg a wall segment may have; the drone starts 0.5-3 m from O_w).
RANGES = {
    "--gamma": Range(-MAX_ANGLE_DEG, MAX_ANGLE_DEG),
    "--delta-x": Range(-2.0, 2.0),
    "--delta-y": Range(-3.0, -0.5),
    "--battery-capacity": Range(20.0, 20000.0),
    "--battery-start": Range(0.0, 1.0),
    "--swap-time": Range(-1.0, 3600.0),
    "--seed": Range(0, 2**32 - 1),
    "--instance": Range(0, 3999),
    "--api-loss": Range(0.0, 1.0, high_open=True),
    "--api-dup": Range(0.0, 1.0, high_open=True),
    "--hostile": Range(0, 10**7),
    "--max-restarts": Range(0, 1000),
    "--timeout": Range(0.0, 10**6, low_open=True),
    "--return-battery": Range(0.0, 1.0, high_open=True),  # the reserve: below a fresh pack
    "--speed": Range(0.0, 100.0, low_open=True),
    "--lockstep-timeout": Range(0.0, 3600.0, low_open=True),
    "--standoff": Range(0.0, 3.0, low_open=True),
    "--approach-speed": Range(0.0, 1.0, low_open=True),  # the autopilot's horizontal speed limit
}


class InputError(ValueError):
    pass


def check_option(name: str, value: float | int | None) -> None:
    """``value`` within RANGES[name]; None means "the scenario's value" (or the default) and is checked there."""
    if value is None:
        return
    if value not in RANGES[name]:
        raise InputError(f"{name} {value}: must be within {RANGES[name]}")


def check_options(args: object, *names: str) -> None:
    """:func:`check_option` for each flag, read from the parsed ``args`` (``--api-loss`` is ``args.api_loss``)."""
    for name in names:
        check_option(name, getattr(args, name[2:].replace("-", "_")))


def check_drawing(path: str | Path, dots: list[Dot], wall: WallGeometry | None, projection: str) -> None:
    """A drawing the drone can paint on this wall: every dot on it, reachable, apart from the others."""
    if len(dots) > MAX_ITEMS:
        raise InputError(f"{path}: {len(dots)} dots, more than the {MAX_ITEMS} a mission upload carries here")
    for dot in dots:
        if not MIN_DOT_HEIGHT_M <= dot.z_m <= MAX_DOT_HEIGHT_M:
            raise InputError(f"{path}:{dot.line}: field z_m: {dot.z_m:g} is out of reach "
                             f"({MIN_DOT_HEIGHT_M:g}..{MAX_DOT_HEIGHT_M:g} m)")
    if wall is not None:
        low, high = wall.drawing_x_range_m(projection)
        for dot in dots:
            if not low + EDGE_MARGIN_M <= dot.x_m <= high - EDGE_MARGIN_M:
                raise InputError(f"{path}:{dot.line}: field x_m: {dot.x_m:g} is off the wall "
                                 f"({low + EDGE_MARGIN_M:g}..{high - EDGE_MARGIN_M:g} m leaves room at its ends)")
    xz = np.array([[d.x_m, d.z_m] for d in dots])
    order = np.argsort(xz[:, 0])
    for a_pos, a in enumerate(order):  # neighbours in x first: O(n log n + n k)
        for b in order[a_pos + 1:]:
            if xz[b, 0] - xz[a, 0] >= PAD_DIAMETER_M:
                break
            if np.hypot(*(xz[b] - xz[a])) < PAD_DIAMETER_M:
                first, second = sorted((dots[a], dots[b]), key=lambda d: d.line)
                raise InputError(f"{path}:{second.line}: dot {second.x_m:g},{second.z_m:g} overlaps the dot of line "
                                 f"{first.line} (closer than the {PAD_DIAMETER_M * 100:g} cm paint pad)")


RUN_RECORDS = ("journal.jsonl", "report.json", "dots.csv")  # what a run leaves that a second one must not wipe


def check_output_folder(out: Path, fresh: bool = False) -> None:
    """``out`` can be written (created if need be; a refusal removes only what it made) and holds no earlier
    run, unless ``fresh``: a run on a folder with a journal used to delete it and paint every dot again (on a
    real wall, the dots painted before twice) and to replace the earlier results."""
    earlier = [name for name in RUN_RECORDS if (out / name).exists()]
    if earlier and not fresh:
        raise InputError(f"--out {out}: holds an earlier run ({', '.join(earlier)}): choose another folder, or "
                         "give --fresh to start that mission again from its first dot")
    existed = out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".write-test-"):
            pass
    except OSError as exc:
        if not existed and out.exists():
            os.rmdir(out)
        raise InputError(f"--out {out}: cannot write there ({exc.strerror})") from None
