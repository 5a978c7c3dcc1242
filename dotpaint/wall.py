"""Wall geometry: a facade of flat segments, and where a drawing's dot goes on it.

A wall is a polyline in the x-y plane of R_w (extruded vertically), its
segments listed left to right (increasing x_w).  Segment ``k`` has a width
along its own surface and an angle ``gamma_k`` to the drone's assumed
heading, in the sense of the flat wall's gamma: a one-segment wall at angle
``g`` looks to the drone exactly as a flat wall with placement error ``g``.
Its direction is ``R(-g) x_w = (cos g, -sin g)``, its normal into the wall
``(sin g, cos g)``.  For example (-10, 0, +10) recedes in the middle (an
alcove: two concave corners), (+10, 0, -10) bulges in the middle (two convex
corners), (+10, 0, +10) steps back to the right.

The polyline is placed so that the middle of its length is the origin of
R_w: the point straight ahead of the drone's assumed position, where the
drawing is centred.

Desired position of a drawing dot (x_d, z_d) on the real surface:

* ``viewer`` (paper eq. 15): the point of the wall straight behind (x_d, z_d)
  along y_w: seen from in front, the drawing is not deformed;
* ``fresco``: the drawing unrolled on the surface: the point at arc length
  x_d from the origin, height z_d.

A flat wall (one segment at angle 0) gives (x_d, 0, z_d) in both modes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

PROJECTIONS = ("viewer", "fresco")
MAX_SEGMENTS = 6
MAX_ANGLE_DEG = 30.0
HEIGHT_M = 3.5  # every wall stands this high from the floor (z = 0)


@dataclass(frozen=True)
class WallSegment:
    width_m: float
    angle_deg: float

    @property
    def direction(self) -> np.ndarray:
        g = math.radians(self.angle_deg)
        return np.array([math.cos(g), -math.sin(g)])

    @property
    def normal(self) -> np.ndarray:
        """Unit normal into the wall, in the x-y plane of R_w."""
        g = math.radians(self.angle_deg)
        return np.array([math.sin(g), math.cos(g)])


@dataclass(frozen=True)
class WallGeometry:
    segments: tuple[WallSegment, ...]

    def __post_init__(self):
        if not 1 <= len(self.segments) <= MAX_SEGMENTS:
            raise ValueError(f"a wall has 1 to {MAX_SEGMENTS} segments, got {len(self.segments)}")
        for k, s in enumerate(self.segments):
            if not s.width_m > 0:
                raise ValueError(f"segment {k}: width_m must be > 0, got {s.width_m}")
            if abs(s.angle_deg) > MAX_ANGLE_DEG:
                raise ValueError(f"segment {k}: angle_deg must be within +-{MAX_ANGLE_DEG:g}, got {s.angle_deg}")

    @classmethod
    def from_lists(cls, widths_m, angles_deg) -> WallGeometry:
        if len(widths_m) != len(angles_deg):
            raise ValueError(f"{len(widths_m)} segment widths but {len(angles_deg)} angles")
        return cls(tuple(WallSegment(float(w), float(a)) for w, a in zip(widths_m, angles_deg)))

    @property
    def length_m(self) -> float:
        return sum(s.width_m for s in self.segments)

    def vertices_xy(self) -> np.ndarray:
        """(N+1) x 2 end points and corners, left to right, in R_w."""
        points = [np.zeros(2)]
        for s in self.segments:
            points.append(points[-1] + s.width_m * s.direction)
        corners = np.array(points)
        return corners - self._point_at_arc(corners, self.length_m / 2.0)

    def drawing_x_range_m(self, projection: str) -> tuple[float, float]:
        """The drawing's x values that land on this wall: R_w x for viewer, arc from O_w for fresco."""
        if projection == "fresco":
            return -self.length_m / 2.0, self.length_m / 2.0
        vx = self.vertices_xy()[:, 0]
        return float(vx[0]), float(vx[-1])

    def corners_xy(self) -> np.ndarray:
        return self.vertices_xy()[1:-1]

    def _point_at_arc(self, vertices: np.ndarray, arc_m: float) -> np.ndarray:
        k, along = self._segment_at_arc(arc_m)
        return vertices[k] + along * self.segments[k].direction

    def _segment_at_arc(self, arc_m: float) -> tuple[int, float]:
        """Segment index and distance along it of the point at arc length ``arc_m`` from the left
        end; beyond either end the end segment is extended."""
        start = 0.0
        for k, s in enumerate(self.segments):
            if arc_m < start + s.width_m or k == len(self.segments) - 1:
                return k, arc_m - start
            start += s.width_m
        raise AssertionError("unreachable")

    def segment_at_x(self, x_m: float) -> int:
        vx = self.vertices_xy()[:, 0]
        return int(np.clip(np.searchsorted(vx, x_m) - 1, 0, len(self.segments) - 1))

    def viewer_point(self, x_m: float, z_m: float) -> np.ndarray:
        vertices = self.vertices_xy()
        k = self.segment_at_x(x_m)
        d = self.segments[k].direction
        along = (x_m - vertices[k][0]) / d[0]
        p = vertices[k] + along * d
        return np.array([x_m, p[1], z_m])

    def fresco_point(self, arc_from_origin_m: float, z_m: float) -> np.ndarray:
        p = self._point_at_arc(self.vertices_xy(), self.length_m / 2.0 + arc_from_origin_m)
        return np.array([p[0], p[1], z_m])

    def desired_point(self, x_m: float, z_m: float, projection: str) -> np.ndarray:
        """Where the dot (x_m, z_m) of the drawing belongs on this wall's surface, in R_w."""
        if projection == "viewer":
            return self.viewer_point(x_m, z_m)
        if projection == "fresco":
            return self.fresco_point(x_m, z_m)
        raise ValueError(f"unknown projection {projection!r}, choose from {PROJECTIONS}")


def random_wall(rng: np.random.Generator, min_segments: int = 2, max_segments: int = 4,
                drawing_width_m: float = 3.5) -> WallGeometry:
    """A seeded random facade covering a drawing of ``drawing_width_m`` with margin:
    segment widths 0.8-2.0 m (end segments long enough to reach past the drawing),
    angles within +-20 deg, corners turning 5 deg (a visible corner) to 25 deg."""
    n = int(rng.integers(min_segments, max_segments + 1))
    angles = [float(rng.uniform(-20.0, 20.0))]
    while len(angles) < n:
        a = float(rng.uniform(-20.0, 20.0))
        if 5.0 <= abs(a - angles[-1]) <= 25.0:
            angles.append(a)
    widths = [float(rng.uniform(0.8, 2.0)) for _ in range(n)]
    end_extra = max(0.0, (drawing_width_m + 2.0 - sum(widths)) / 2.0)
    widths[0] += end_extra
    widths[-1] += end_extra
    return WallGeometry.from_lists([round(w, 3) for w in widths], [round(a, 2) for a in angles])
