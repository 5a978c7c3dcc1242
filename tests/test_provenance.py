"""Provenance: a finished run stays valid across commits that leave its code alone, and only those."""
import pytest

from dotpaint.scenario import builtin_path, load_scenario
from tools.provenance import code_tree_sha256, same_code, scenario_sha256

TESTS_ONLY = "7fa1dce"  # changed tests/ only, over:
RESULTS_ONLY = "cc9279f"  # results/, README
TOOLS_RUN = "135a6bc"  # tools/run.py (the hostile flood's rate): code a run executes
SCORECARD = "74acee6"  # tools/scorecard.py and its test: a tool that tabulates runs, not run code


def record(commit: str, dirty: bool = False, diff: str | None = None) -> dict:
    return {"commit": commit, "dirty": dirty, "diff_sha256": diff}


def test_code_identity_follows_the_code_not_the_commit():
    if code_tree_sha256(RESULTS_ONLY) is None or code_tree_sha256(TOOLS_RUN) is None:
        pytest.skip("a shallow clone: the history these commits name is not here")
    assert same_code(record(RESULTS_ONLY), record(TESTS_ONLY))  # results and tests moved, the code did not
    assert not same_code(record(TOOLS_RUN + "^"), record(TOOLS_RUN))  # one constant of tools/run.py moved
    assert same_code(record(SCORECARD + "^"), record(SCORECARD))  # the scorecard tool moved, no run changes


def test_a_dirty_tree_or_an_unknown_commit_matches_only_itself():
    assert same_code(record("0" * 40), record("0" * 40))
    assert not same_code(record("0" * 40), record("1" * 40))  # git knows neither: the commits decide
    assert not same_code(record(RESULTS_ONLY, True, "ab"), record(TESTS_ONLY, True, "ab"))  # a diff is relative to its commit
    assert same_code(record(RESULTS_ONLY, True, "ab"), record(RESULTS_ONLY, True, "ab"))
    assert not same_code(record(RESULTS_ONLY, True, "ab"), record(RESULTS_ONLY))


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
