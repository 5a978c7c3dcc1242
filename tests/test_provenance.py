"""Provenance: a finished run stays valid across commits that leave its code alone, and only those."""
import pytest

from tools.provenance import code_tree_sha256, same_code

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
