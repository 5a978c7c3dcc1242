"""The golden runs fly the committed dots: the check that says every flown result in results/ still holds.

A failure here is not a bug by itself: it says the code's behaviour moved.  Then the results it names are
stale: fly them again and commit ``python -m tools.lab.golden --update`` with them (tools/lab/golden.py)."""
import pytest

from conftest import on_golden_worker
from tools.lab import golden


@on_golden_worker
def test_the_golden_runs_paint_the_committed_dots(golden_runs):
    then = {name: run["dots_sha256"] for name, run in golden.committed()["runs"].items()}
    _, now = golden_runs  # flown: every golden run completed, whatever the host
    made_on = golden.committed()["host"]
    if golden.host_class() != made_on:
        pytest.skip(f"fingerprints made on {made_on}, this host is {golden.host_class()}: its floats may differ in "
                    "the last bit, so its dots are not compared (flown to completion only)")
    assert golden.moved(now, then) == [], (
        "behaviour moved: stale until flown again: " + "; ".join(golden.FLOWN_RESULTS))
    assert golden.behaviour(now) == golden.committed()["behaviour"]


def test_a_moved_or_missing_golden_run_is_named():
    assert golden.moved({"a": "1", "b": "2"}, {"a": "1", "b": "3", "c": "4"}) == ["b", "c"]
