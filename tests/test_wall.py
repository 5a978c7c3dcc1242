"""Wall geometry: desired dot positions on segmented walls, the MuJoCo wall that matches them."""
import math

import mujoco
import numpy as np
import pytest

from dotpaint.scenario import load_scenario
from dotpaint.wall import WallGeometry, random_wall
from sim_bridge import world

ALCOVE = WallGeometry.from_lists([2.0, 1.2, 2.0], [-10.0, 0.0, 10.0])


def test_a_flat_wall_puts_a_dot_on_itself_in_both_projections():
    flat = load_scenario("flat").wall_geometry()
    for mode in ("viewer", "fresco"):
        assert np.allclose(flat.desired_point(1.2, 1.5, mode), [1.2, 0.0, 1.5])


def test_the_wall_is_centred_on_the_origin_with_corners_where_the_widths_say():
    v = ALCOVE.vertices_xy()
    assert np.allclose(v[1], [-0.6, 0.0]) and np.allclose(v[2], [0.6, 0.0])
    # -10 deg on the left: the segment comes towards the drone (y < 0) away from the corner.
    assert v[0][1] < 0 and v[3][1] < 0 and math.isclose(np.linalg.norm(v[3] - v[2]), 2.0)


def test_viewer_keeps_x_and_z_and_fresco_keeps_arc_length():
    viewer = ALCOVE.desired_point(1.6, 2.0, "viewer")
    assert viewer[0] == 1.6 and viewer[2] == 2.0
    assert math.isclose(viewer[1], -(1.6 - 0.6) * math.tan(math.radians(10)))
    fresco = ALCOVE.desired_point(1.6, 2.0, "fresco")
    arc = 0.6 + np.linalg.norm(fresco[:2] - ALCOVE.vertices_xy()[2])
    assert math.isclose(arc, 1.6) and fresco[0] < 1.6
    assert np.allclose(ALCOVE.desired_point(-0.3, 1.0, "fresco"), [-0.3, 0.0, 1.0])


def test_mujoco_wall_surface_is_the_geometry():
    """A ray cast along +y from in front of the wall meets the MuJoCo boxes at the viewer point."""
    for name in ("wall3-m15-0-p15", "wall3-p10-0-p10"):
        wall = load_scenario(name).wall_geometry()
        model = mujoco.MjModel.from_xml_string(world.build_mjcf(world.Placement(0.0, -1.1, 0.0), wall))
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        geom_id = np.zeros(1, np.int32)
        for x in (-2.0, -1.0, -0.61, 0.0, 0.59, 1.3, 2.2):
            start = np.array([x, -1.5, 1.0])
            dist = mujoco.mj_ray(model, data, start, np.array([0.0, 1.0, 0.0]), None, 1, -1, geom_id)
            assert model.geom(geom_id[0]).name.startswith("wall")
            assert start[1] + dist == pytest.approx(wall.viewer_point(x, 1.0)[1], abs=1e-6)


def test_random_walls_are_seeded_and_within_the_supported_range():
    a, b = random_wall(np.random.default_rng(5)), random_wall(np.random.default_rng(5))
    assert a == b
    for seed in range(30):
        wall = random_wall(np.random.default_rng(seed))
        angles = [s.angle_deg for s in wall.segments]
        assert 2 <= len(angles) <= 4 and all(abs(g) <= 20 for g in angles)
        assert all(5 <= abs(p - q) <= 25 for p, q in zip(angles, angles[1:]))
        v = wall.vertices_xy()
        assert v[0][0] < -2.0 and v[-1][0] > 2.0  # the drawing and its registration dots are on the wall


def test_random_walls_have_convex_and_concave_corners():
    turns = [b.angle_deg - a.angle_deg for seed in range(10)
             for wall in [random_wall(np.random.default_rng(seed))] for a, b in zip(wall.segments, wall.segments[1:])]
    assert min(turns) < 0 < max(turns)
