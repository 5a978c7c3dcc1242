import pytest

from dotpaint import bus
from mission.journal import Journal


def dots():
    return [bus.DotState(0, "registration", [-2.0, 0, 1], [0, 0, 0]), bus.DotState(1, "drawing", [1.0, 0, 1], [0, 0, 0])]


def test_round_trip_and_painting_order(tmp_path):
    j = Journal(tmp_path / "j.jsonl")
    j.write_plan(dots(), [None, 0])
    j.write_sortie(1)
    painted = bus.DotState(1, "drawing", [1.0, 0, 1], [0.9, 1.1, 0.96], True, [0.9, 0.8, 0.96], 12.5, 1)
    j.write_dot(painted)
    j.close()
    state = Journal(tmp_path / "j.jsonl").load()
    assert state.item_seqs == [None, 0] and state.sortie == 1
    assert state.dots[1].painted and state.dots[1].contact_rho == [0.9, 0.8, 0.96]
    assert state.painted_order == [1]


def test_a_line_cut_by_a_kill_is_ignored_but_corruption_is_refused(tmp_path):
    path = tmp_path / "j.jsonl"
    j = Journal(path)
    j.write_plan(dots(), [None, 0])
    j.close()
    with open(path, "a") as f:
        f.write('{"type": "dot", "index": 1, "pai')  # no newline: the write never finished
    assert not Journal(path).load().dots[1].painted
    size = path.stat().st_size
    resumed = Journal(path)  # the torn line is cut off: the next line starts clean
    resumed.load()
    resumed.write_sortie(2)
    resumed.close()
    assert path.stat().st_size < size + 40 and Journal(path).load().sortie == 2
    path.write_text(path.read_text() + '\n{"type": "sortie"\n')
    with pytest.raises(ValueError, match=r"j.jsonl:\d+: corrupt journal line"):
        Journal(path).load()


def test_missing_journal_means_a_new_mission(tmp_path):
    assert Journal(tmp_path / "none.jsonl").load() is None


@pytest.mark.parametrize("line,field", [
    ('{"type": "dot", "index": 7, "kind": "drawing", "ref_w": [0, 0, 1], "target_rho": [0, 0, 0], "painted": true}',
     "index: 7 is not a dot of the plan (0..1)"),
    ('{"type": "dot", "index": -1, "kind": "drawing", "ref_w": [0, 0, 1], "target_rho": [0, 0, 0], "painted": true}',
     "index: -1 is not a dot of the plan"),
    ('{"type": "dot", "index": 1, "kind": "drawing", "ref_w": [0, 0, 1], "target_rho": [0, 0, 0], "painted": "yes"}',
     "painted: expected true or false, got 'yes'"),
    ('{"type": "plan", "dots": [], "item_seqs": []}', "a second plan"),
    ('{"type": "sortie", "sortie": "two"}', "sortie: expected a count"),
    ('[1, 2]', "a journal line is a JSON object"),
], ids=["out-of-range", "negative", "painted-yes", "second-plan", "sortie-text", "not-an-object"])
def test_a_foreign_or_hand_edited_line_is_refused_with_its_line_and_field(tmp_path, line, field):
    path = tmp_path / "j.jsonl"
    j = Journal(path)
    j.write_plan(dots(), [None, 0])
    j.close()
    with open(path, "a") as f:
        f.write(line + "\n")
    with pytest.raises(ValueError, match=f"j.jsonl:2: .*{__import__('re').escape(field)}"):
        Journal(path).load()
