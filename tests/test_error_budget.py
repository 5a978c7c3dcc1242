"""The error budget (tools/lab/error_budget.py): its scenarios each switch off exactly their source; its steering
errors are read from the journal as the mission computer wrote it."""
import math
from dataclasses import asdict, replace

import pytest

from dotpaint import bus
from dotpaint.scenario import load_scenario, scenario_toml
from mission.journal import Journal
from tools.lab import error_budget


def test_each_budget_scenario_switches_off_its_source_and_nothing_else(tmp_path):
    """Off in turn: only that source's knobs at their off values; all off: every one; alone: every one but its."""
    files = error_budget.scenario_files(tmp_path)
    sources_on = [s for s, off in error_budget.SOURCES.items() if off]
    assert len(files) == len(error_budget.WALLS) * (len(error_budget.SOURCES) + 1 + len(sources_on))
    every_key = {(s, k) for o in error_budget.SOURCES.values() for s, v in o.items() for k in v}
    for (wall, row), path in files.items():
        base, flown = asdict(load_scenario(error_budget.WALLS[wall])), asdict(load_scenario(str(path)))
        changed = {(section, key) for section in base if isinstance(base[section], dict)
                   for key in base[section] if base[section][key] != flown[section][key]}
        if row in error_budget.SOURCES:
            off = {(s, k) for s, v in error_budget.SOURCES[row].items() for k in v}
        elif row == error_budget.ALL_OFF:
            off = every_key
        else:
            source = next(s for s in sources_on if error_budget.alone(s) == row)
            off = every_key - {(s, k) for s, v in error_budget.SOURCES[source].items() for k in v}
        assert changed <= off, (wall, row, changed - off)
        values = {(s, k): v for o in error_budget.SOURCES.values() for s, d in o.items() for k, v in d.items()}
        assert all(flown[s][k] == values[(s, k)] for s, k in off), (wall, row)


def _run_folder(path, gamma_deg, contacts, sorties, hits_x):
    """A run folder as a run leaves it: the effective scenario, the mission's own journal, the scored dots."""
    (path / "scenario.toml").write_text(scenario_toml(load_scenario("flat").overridden("placement", gamma_deg=gamma_deg)))
    dots = [bus.DotState(0, "registration", [0.0, 0.0, 1.0], [0.0, 1.1, 1.0])] + [
        bus.DotState(i + 1, "drawing", [0.5 * i, 0.0, 1.2], [0.5 * i, 1.1, 1.2]) for i in range(len(contacts) - 1)]
    journal = Journal(path / "journal.jsonl")
    journal.write_plan(dots, [None] * len(dots))
    for dot, contact, sortie in zip(dots, contacts, sorties):
        journal.write_dot(replace(dot, painted=True, contact_rho=contact, contact_time_s=1.0, sortie=sortie))
    (path / "localizer.csv").write_text("index,contact_time_s,err_along_wall_m,err_normal_m,err_vertical_m\n"
                                        + "".join(f"{d.index},1.0,0.001,0.0,0.0\n" for d in dots))
    (path / "dots.csv").write_text("index,kind,ref_x_m,ref_y_m,ref_z_m,hit_x_m,hit_y_m,hit_z_m,painted\n" + "".join(
        f"{d.index},{d.kind},{d.ref_w[0]},0,{d.ref_w[2]},{d.ref_w[0] + hit},0,{d.ref_w[2]},1\n"
        for d, hit in zip(dots, hits_x)))


def test_steering_errors_are_each_drawing_touch_against_its_aim_as_the_journal_has_them(tmp_path):
    """Read from a journal the mission computer's own writer made: contact minus target, along the wall and in
    height, cm; at gamma 0 the wall's axis is x."""
    _run_folder(tmp_path, 0.0, ([0.01, 1.1, 1.0], [0.03, 1.12, 1.19], [0.48, 1.09, 1.24]), (1, 1, 1), (0, 0, 0))
    steering = error_budget.steering_errors_cm(tmp_path)
    assert [(round(along, 6), round(height, 6)) for _, along, height in steering] == [(3.0, -1.0), (-2.0, 4.0)]


def test_steering_is_taken_along_the_wall_as_it_lies_in_the_tracker_frame(tmp_path):
    """At gamma 30 deg a miss purely along the wall (2 cm) has x 1.73 and y -1 cm in R_rho."""
    g = math.radians(30.0)
    _run_folder(tmp_path, 30.0, ([0.0, 1.1, 1.0], [0.02 * math.cos(g), 1.1 - 0.02 * math.sin(g), 1.2]), (1, 1),
                (0, 0))
    assert error_budget.steering_errors_cm(tmp_path)[0][1] == pytest.approx(2.0)


def test_the_along_wall_spread_splits_into_steering_sortie_frames_and_the_rest_in_squares(tmp_path):
    """Two sorties whose frames are 2 cm apart, steering 1 cm either way, and 0.5 cm of scatter within them."""
    steer_x = [0.01, -0.01, 0.01, -0.01]
    hits = [0.0] + [s + f + w for s, f, w in zip(steer_x, [0.01, 0.01, -0.01, -0.01], [0.005, -0.005, -0.005, 0.005])]
    contacts = [[0.0, 1.1, 1.0]] + [[0.5 * i + s, 1.1, 1.2] for i, s in enumerate(steer_x)]
    _run_folder(tmp_path, 0.0, contacts, (1, 1, 1, 2, 2), hits)
    parts = error_budget.run_errors(tmp_path)
    assert parts["steering_cm"] == pytest.approx(1.0)
    assert parts["frames_cm"] == pytest.approx(1.0)
    assert parts["within_cm"] == pytest.approx(0.5)
    assert parts["sorties"] == 2
    assert parts["along_sd_cm"] ** 2 == pytest.approx(
        parts["steering_cm"] ** 2 + parts["frames_cm"] ** 2 + parts["within_cm"] ** 2 + parts["cross_cm2"])
