"""The error budget (tools/lab/error_budget.py): its scenarios each switch off exactly their source; its steering
errors are read from the journal as the mission computer wrote it."""
from dataclasses import asdict, replace

from dotpaint import bus
from dotpaint.scenario import load_scenario
from mission.journal import Journal
from tools.lab import error_budget


def test_each_budget_scenario_switches_off_its_source_and_nothing_else(tmp_path):
    files = error_budget.scenario_files(tmp_path)
    assert len(files) == len(error_budget.WALLS) * (len(error_budget.SOURCES) + 1)
    for (wall, source), path in files.items():
        base, flown = asdict(load_scenario(error_budget.WALLS[wall])), asdict(load_scenario(str(path)))
        off = error_budget.SOURCES.get(source)
        changed = {(section, key) for section in base if isinstance(base[section], dict)
                   for key in base[section] if base[section][key] != flown[section][key]}
        if off is None:  # all of them
            off = {s: v for o in error_budget.SOURCES.values() for s, v in o.items()}
            expected = {(s, k) for o in error_budget.SOURCES.values() for s, v in o.items() for k in v}
        else:
            expected = {(s, k) for s, v in off.items() for k in v}
        assert changed <= expected, (wall, source, changed - expected)
        for section, values in off.items():
            assert all(flown[section][key] == value for key, value in values.items()), (wall, source)


def test_steering_errors_are_each_drawing_touch_against_its_aim_as_the_journal_has_them(tmp_path):
    """Read from a journal the mission computer's own writer made: contact minus target, x and height, cm."""
    dots = [bus.DotState(0, "registration", [0.0, 0.0, 1.0], [0.0, 1.1, 1.0]),
            bus.DotState(1, "drawing", [0.5, 0.0, 1.2], [0.5, 1.1, 1.2]),
            bus.DotState(2, "drawing", [-0.5, 0.0, 1.0], [-0.5, 1.1, 1.0])]
    journal = Journal(tmp_path / "journal.jsonl")
    journal.write_plan(dots, [None] * 3)
    for dot, contact in zip(dots, ([0.01, 1.1, 1.0], [0.53, 1.12, 1.19], [-0.52, 1.09, 1.04])):
        journal.write_dot(replace(dot, painted=True, contact_rho=contact, contact_time_s=1.0, sortie=1))
    steering = error_budget.steering_errors_cm(tmp_path)
    assert [tuple(round(v, 6) for v in s) for s in steering] == [(3.0, -1.0), (-2.0, 4.0)]
