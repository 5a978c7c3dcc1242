"""The segmented-wall estimators on contacts computed from a known wall (no simulator)."""
import math

import numpy as np
import pytest

from dotpaint.drawing import default_drawing_path, load_drawing
from dotpaint.scenario import load_scenario
from dotpaint.wall import WallGeometry, random_wall
from mission.estimator_choice import make_estimator
from mission.estimators import RigidEstimate
from mission.plan import build_plan
from mission.segments_paper import PaperSegmentsEstimator

pytestmark = pytest.mark.xdist_group("test_segments")  # its module fixture runs once, on one worker

DELTA = np.array([0.0, -1.1, 0.04])
NOMINAL = RigidEstimate(DELTA, 0.0, 0)
REACH_M = 0.30
STANDOFF_M = 1.0


def touch(wall: WallGeometry, start_rho: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Where the ray from ``start_rho`` along ``direction`` meets the wall (R_rho = R_w - delta)."""
    p0, d = start_rho[:2] + DELTA[:2], direction[:2]
    best = math.inf
    v = wall.vertices_xy()
    for a, b in zip(v, v[1:]):
        m = np.array([d, a - b]).T
        if abs(np.linalg.det(m)) < 1e-12:
            continue
        t, s = np.linalg.solve(m, a - p0)
        if t > 0 and -1e-9 <= s <= 1 + 1e-9:
            best = min(best, t)
    return start_rho + best * direction


def paint(estimator, wall: WallGeometry, drawing, noise_m: float = 0.0, seed: int = 0):
    """Fly the plan on contacts only: returns (ref_w, pad touch point in R_w) per drawing dot."""
    rng = np.random.default_rng(seed)
    hits = []
    for dot in build_plan(drawing, estimator.registration_sides):
        target = estimator.target_rho(dot.ref_w)
        d = estimator.approach_direction_rho(dot.ref_w)
        psi = estimator.yaw_reference_rad(dot.ref_w)
        body_y = np.array([-math.sin(psi), math.cos(psi), 0.0])
        pad = touch(wall, target - STANDOFF_M * d + REACH_M * body_y, d)
        centre = pad - REACH_M * body_y
        centre[2] = target[2]
        measured = centre + np.append(rng.normal(0.0, noise_m, 2), 0.0)
        estimator.add_contact(dot.ref_w, measured, psi)
        if dot.kind == "drawing":
            hits.append((dot.ref_w, pad + DELTA))
    return hits


def rmse_cm(hits, wall, projection):
    return 100 * math.sqrt(np.mean([np.sum((wall.desired_point(r[0], r[2], projection)[:2] - h[:2]) ** 2)
                                    for r, h in hits]))


@pytest.fixture(scope="module")
def drawing():
    return load_drawing(default_drawing_path())


@pytest.mark.parametrize("name", ["wall3-m10-0-p10", "wall3-m15-0-p15", "wall3-p10-0-p10", "wall3-m10-0-m10"])
@pytest.mark.parametrize("projection", ["viewer", "fresco"])
def test_best_paints_and_models_the_papers_walls(drawing, name, projection):
    wall = load_scenario(name).wall_geometry()
    est = make_estimator("best", NOMINAL, "segments", projection, REACH_M)
    hits = paint(est, wall, drawing)
    # fresco: the first columns are painted before the corners between them and O_w are known (1-4 cm)
    assert rmse_cm(hits, wall, projection) < (0.5 if projection == "viewer" else 1.5)
    model = est.wall_model(0.0)
    assert [round(s.angle_deg, 1) for s in model.segments] == [s.angle_deg for s in wall.segments]
    corners = [np.array(s.end_w) for s in model.segments[:-1]]
    assert np.allclose(corners, wall.corners_xy(), atol=0.01)


def test_best_copes_with_centimetre_noise_on_random_walls(drawing):
    for seed in range(4):
        wall = random_wall(np.random.default_rng(seed))
        est = make_estimator("best", NOMINAL, "segments", "viewer", REACH_M, contact_sigma_m=0.01)
        hits = paint(est, wall, drawing, noise_m=0.01, seed=seed)
        assert rmse_cm(hits, wall, "viewer") < 2.0


def test_paper_lines_follow_eqs_13_to_15():
    est = PaperSegmentsEstimator(NOMINAL, "viewer", REACH_M)
    ref = lambda x: np.array([x, 0.0, 1.0])  # noqa: E731
    est.add_contact(ref(1.0), np.array([1.0, 0.80, 1.0]))
    assert est.lines == []  # one contact: no line yet, the nominal target
    est.add_contact(ref(0.8), np.array([0.8, 0.78, 1.0]))
    (line,) = est.lines  # eq. 13: the first line goes through the first two contacts
    assert line.y_at(1.0) == pytest.approx(0.80) and line.y_at(0.8) == pytest.approx(0.78)
    est.add_contact(ref(0.6), np.array([0.6, 0.765, 1.0]))  # eps = 0.005 < eps-bar: regression
    assert len(est.lines) == 1 and len(est.lines[0].contacts) == 3
    est.add_contact(ref(0.4), np.array([0.4, 0.85, 1.0]))  # eps ~ 0.10 > eps-bar: a new line through i-1, i
    assert len(est.lines) == 2
    new = est.lines[-1]
    assert new.y_at(0.6) == pytest.approx(0.765) and new.y_at(0.4) == pytest.approx(0.85)
    target = est.target_rho(ref(0.2))  # eq. 15: only y* moves
    nominal = est._nominal_rho(ref(0.2))
    assert target[0] == pytest.approx(nominal[0]) and target[2] == pytest.approx(nominal[2])
    assert target[1] == pytest.approx(new.y_at(0.2))
    assert est.approach_direction_rho(ref(0.2)).tolist() == [0.0, 1.0, 0.0]


def test_paper_contacts_in_one_column_fix_no_slope():
    est = PaperSegmentsEstimator(NOMINAL, "viewer", REACH_M)
    est.add_contact(np.array([1.0, 0, 2.0]), np.array([1.0, 0.80, 2.0]))
    est.add_contact(np.array([1.0, 0, 1.0]), np.array([1.0, 0.81, 1.0]))
    assert est.lines[0].angle_rad == 0.0 and est.lines[0].y_at(3.0) == pytest.approx(0.81)
