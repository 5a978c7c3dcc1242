"""Generate the default 140-dot drawing (a house, a tree and the sun).

The paper's Figure 3 is not available; this drawing has its size (3.5 m wide,
2.1 m high) and dot count.  Run: ``python -m tools.make_drawing OUT.csv``.
"""
from __future__ import annotations

import argparse
import math

import numpy as np

from dotpaint.drawing import Dot, save_drawing

WIDTH_M = 3.5
HEIGHT_M = 2.1
BOTTOM_M = 0.5
DOT_COUNT = 140


def _circle(cx: float, cy: float, r: float, n: int = 64) -> np.ndarray:
    a = np.linspace(0.0, 2.0 * math.pi, n + 1)
    return np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])


def _shapes() -> list[np.ndarray]:
    house = np.array([[-1.75, 0.0], [-0.15, 0.0], [-0.15, 1.2], [-0.95, 2.1], [-1.75, 1.2], [-1.75, 0.0]])
    door = np.array([[-1.15, 0.1], [-1.15, 0.7], [-0.75, 0.7], [-0.75, 0.1]])
    trunk = np.array([[0.4, 0.0], [0.4, 0.45]])
    crown = _circle(0.4, 0.9, 0.35)
    sun = _circle(1.25, 1.6, 0.5)
    return [house, door, trunk, crown, sun]


def _resample(poly: np.ndarray, n: int) -> np.ndarray:
    seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    closed = np.allclose(poly[0], poly[-1])
    t = np.linspace(0.0, s[-1], n, endpoint=not closed)
    return np.column_stack([np.interp(t, s, poly[:, 0]), np.interp(t, s, poly[:, 1])])


def make_drawing() -> list[Dot]:
    shapes = _shapes()
    lengths = np.array([np.linalg.norm(np.diff(p, axis=0), axis=1).sum() for p in shapes])
    counts = np.floor(DOT_COUNT * lengths / lengths.sum()).astype(int)
    counts[np.argmax(lengths)] += DOT_COUNT - counts.sum()
    pts = np.vstack([_resample(p, int(n)) for p, n in zip(shapes, counts)])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    x = -WIDTH_M / 2 + (pts[:, 0] - lo[0]) * WIDTH_M / (hi[0] - lo[0])
    z = BOTTOM_M + (pts[:, 1] - lo[1]) * HEIGHT_M / (hi[1] - lo[1])
    return [Dot(round(float(a), 4), round(float(b), 4)) for a, b in zip(x, z)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("out")
    save_drawing(parser.parse_args().out, make_drawing())


if __name__ == "__main__":
    main()
