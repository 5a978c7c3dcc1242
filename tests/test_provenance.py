"""Provenance: what a run computed (its inputs), apart from which code made it (its behaviour decides that)."""
from dotpaint.scenario import builtin_path, load_scenario
from tools.provenance import same_inputs, scenario_sha256


def record(commit: str, **run_args) -> dict:
    return {"commit": commit, "dirty": False, "diff_sha256": None, "scenario_sha256": "s", "drawing_sha256": "d",
            "packages": {"numpy": "2.0"}, "run_args": {"seed": 1, "instance": 3, "out": "a", **run_args}}


def test_the_same_inputs_whatever_the_code_or_where_the_run_was_watched():
    assert same_inputs(record("abc"), record("def", instance=9, out="b", quiet=True))  # code: its behaviour's part
    assert not same_inputs(record("abc"), record("abc", seed=2))
    assert not same_inputs({**record("abc"), "drawing_sha256": "other"}, record("abc"))
    assert not same_inputs({**record("abc"), "packages": {"numpy": "2.1"}}, record("abc"))
    assert not same_inputs(None, record("abc"))


def test_a_scenario_is_its_values_not_the_path_of_its_file(tmp_path):
    """A campaign resumed from another clone (or a worker on another host) reads the same scenario elsewhere."""
    text = builtin_path("wall3-m10-0-p10").read_text()
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "wall.toml").write_text(text)
    a, b = (load_scenario(str(tmp_path / name / "wall.toml")) for name in ("a", "b"))
    assert a.source != b.source and scenario_sha256(a) == scenario_sha256(b)
    (tmp_path / "b" / "wall.toml").write_text(text + "\n[battery]\ncapacity_mah = 900.0\n")
    assert scenario_sha256(load_scenario(str(tmp_path / "b" / "wall.toml"))) != scenario_sha256(a)
