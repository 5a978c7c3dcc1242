import pytest

from dotpaint.drawing import Dot, DrawingError, default_drawing_path, load_drawing, paint_order
from mission.plan import build_plan


def test_default_drawing_is_140_dots_3_5_by_2_1_m():
    dots = load_drawing(default_drawing_path())
    xs, zs = [d.x_m for d in dots], [d.z_m for d in dots]
    assert len(dots) == 140
    assert max(xs) - min(xs) == pytest.approx(3.5)
    assert max(zs) - min(zs) == pytest.approx(2.1)


@pytest.mark.parametrize("text, where", [
    ("x,z\n1,2\n", ":1: header"),
    ("x_m,z_m\n1.0,abc\n", ":2: field z_m: 'abc' is not a number"),
    ("x_m,z_m\n# c\n1.0\n", ":3: expected 2 fields"),
    ("x_m,z_m\n1.0,-0.5\n", ":2: field z_m"),
    ("x_m,z_m\nnan,1\n", ":2: field x_m"),
    ("x_m,z_m\n", "no dots"),
])
def test_bad_drawings_name_file_line_and_field(tmp_path, text, where):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(DrawingError) as err:
        load_drawing(path)
    assert str(path) in str(err.value) and where in str(err.value)


def test_missing_file():
    with pytest.raises(DrawingError, match="cannot read"):
        load_drawing("/nonexistent/drawing.csv")


def test_paint_order_right_to_left_then_top_to_bottom():
    dots = [Dot(0.0, 1.0), Dot(1.0, 0.5), Dot(1.0, 2.0), Dot(-1.0, 3.0)]
    assert paint_order(dots) == [2, 1, 0, 3]


def test_plan_starts_with_a_far_registration_dot():
    dots = load_drawing(default_drawing_path())
    plan = build_plan(dots)
    assert plan[0].kind == "registration" and plan[0].item_seq is None
    assert len(plan) == 141 and all(p.kind == "drawing" for p in plan[1:])
    assert abs(plan[0].ref_w[0] - plan[1].ref_w[0]) > 3.5  # far along the wall from the first dot
    assert sorted(p.item_seq for p in plan[1:]) == list(range(140))


def test_registration_dots_sit_beyond_the_ends_asked_for():
    dots = load_drawing(default_drawing_path())
    first = build_plan(dots, ())[0]
    assert first.kind == "drawing"  # the paper's segmented-wall method starts on the drawing itself
    left, right = build_plan(dots, ("left", "right"))[:2]
    assert left.ref_w[0] == pytest.approx(-2.0) and right.ref_w[0] == pytest.approx(2.0)
    assert left.ref_w[2] == right.ref_w[2] == first.ref_w[2]
