"""The drawing file format and the paint order.

A drawing is a CSV file with the header ``x_m,z_m``: one dot per line, wall
frame R_w coordinates in metres (x along the wall, z up; y is the wall
surface and is not given).  Blank lines and lines starting with ``#`` are
ignored.  The paint order is the paper's: right to left, then top to bottom
(columns of equal x, within 1 cm, from the largest x; each column from the
top).
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

HEADER = ("x_m", "z_m")
COLUMN_TOLERANCE_M = 0.01


class DrawingError(ValueError):
    """A drawing file that cannot be used, with the place that is wrong."""


@dataclass(frozen=True)
class Dot:
    x_m: float
    z_m: float
    line: int = field(default=0, compare=False)  # where it was read (0: not from a file)


def default_drawing_path() -> Path:
    return Path(str(resources.files("dotpaint") / "data" / "drawing.csv"))


def load_drawing(path: str | Path) -> list[Dot]:
    """Read a drawing; raise DrawingError naming file, line and field."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise DrawingError(f"{path}: cannot read drawing: {exc.strerror}") from exc
    except UnicodeDecodeError as exc:
        raise DrawingError(f"{path}: not a text drawing (byte {exc.start} is not UTF-8)") from None
    if "\x00" in text:
        raise DrawingError(f"{path}: not a text drawing (it holds NUL bytes)")
    rows = [(n, line) for n, line in enumerate(text.splitlines(), start=1)
            if line.strip() and not line.lstrip().startswith("#")]
    if not rows:
        raise DrawingError(f"{path}: empty drawing, expected header {','.join(HEADER)}")
    header_line, header = rows[0]
    if tuple(c.strip() for c in header.split(",")) != HEADER:
        raise DrawingError(f"{path}:{header_line}: header must be '{','.join(HEADER)}', got '{header.strip()}'")
    dots = []
    for line_no, line in rows[1:]:
        cells = next(csv.reader([line]))
        if len(cells) != len(HEADER):
            raise DrawingError(f"{path}:{line_no}: expected {len(HEADER)} fields, got {len(cells)}")
        values = []
        for name, cell in zip(HEADER, cells):
            try:
                value = float(cell)
            except ValueError:
                raise DrawingError(f"{path}:{line_no}: field {name}: '{cell.strip()}' is not a number") from None
            if not math.isfinite(value):
                raise DrawingError(f"{path}:{line_no}: field {name}: '{cell.strip()}' is not finite")
            values.append(value)
        if values[1] < 0.0:
            raise DrawingError(f"{path}:{line_no}: field z_m: {values[1]} is below the floor")
        dots.append(Dot(values[0], values[1], line=line_no))
    if not dots:
        raise DrawingError(f"{path}: drawing has a header but no dots")
    return dots


def save_drawing(path: str | Path, dots: list[Dot]) -> None:
    with open(path, "w", encoding="utf-8", newline="") as f:
        f.write("# dotpaint drawing: wall-frame x (along the wall) and z (up), metres\n")
        f.write(",".join(HEADER) + "\n")
        for dot in dots:
            f.write(f"{dot.x_m:.4f},{dot.z_m:.4f}\n")


def paint_order(dots: list[Dot]) -> list[int]:
    """Indices of ``dots`` right to left, then top to bottom (paper section 4.1)."""
    def key(i: int) -> tuple[int, float]:
        return (-round(dots[i].x_m / COLUMN_TOLERANCE_M), -dots[i].z_m)
    return sorted(range(len(dots)), key=key)
