"""The error budget's scenarios (tools/lab/error_budget.py): each switches off exactly its source."""
from dataclasses import asdict

from dotpaint.scenario import load_scenario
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
