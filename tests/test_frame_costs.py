"""tools.lab.frame_costs times the per-frame calls inside the real processes of a real run: its counts must be
the lockstep's own (5 control periods and 5 autopilot ticks in every 20 ms frame), and its shares a part
of their loop."""
import json
import re

from conftest import FIXTURES
from tools.lab.frame_costs import COLLECTOR, PER_PERIOD, TIMED, TRANSPORT, budget_ms_per_sim_s, main


def test_frame_costs_counts_the_lockstep_frame_in_both_processes(tmp_path):
    out = tmp_path / "costs.md"
    assert main(["--drawing", str(FIXTURES / "three_dots.csv"), "--instance", "21", "--out", str(out)]) == 0
    text = out.read_text()
    matches = list(re.finditer(
        r"^\| ([^|]+?) \| ([\d.]+) \| ([\d.]+) \| ([\d.]+) \| ([\d.]+) % \| ([\d.]+) \|$", text, re.M))
    rows = {m[1]: (float(m[2]), float(m[5])) for m in matches}
    per_frame = {label: count for label, (count, _) in rows.items()}
    assert all(float(m[6]) <= float(m[3]) + 0.2 for m in matches)  # a thread's CPU within its wall time
    assert per_frame["frame: 5 control periods"] == 1.0
    assert per_frame["autopilot tick (250 Hz)"] == 5.0 and per_frame["vehicle step (2 mj_step + forces, IMU, pose)"] == 5.0
    assert per_frame["wait for the mission computer's answer"] == 1.0 and per_frame["answer the frame: mission tick"] == 1.0
    assert "vision attitude filter (vo)" not in rows and "EKF: IMU sample (vo)" not in rows  # gt: never called
    assert all(0 < share <= 100 for _, share in rows.values())
    labels = {label.strip() for process in TIMED.values() for *_, label in process[1:]} | {COLLECTOR}
    assert set(rows) - {"the whole loop"} <= labels
    assert text.count("| the whole loop | 1 |") == 2
    budget = re.search(r"may spend \*\*([\d.]+) ms of CPU per simulated second", text)
    assert budget and float(budget[1]) == round(budget_ms_per_sim_s()[1], 1)
    shares = re.findall(r"\*\*([\d.]+) ms\*\* per simulated second, (\d+) % of it", text)
    assert len(shares) == 3 and all(0 < float(ms) for ms, _ in shares)
    periods, transport, loops = (float(ms) for ms, _ in shares)
    assert periods < loops and transport < loops  # parts of the two loops
    assert "(autopilot tick (250 Hz), vehicle step (2 mj_step + forces, IMU, pose))" in text  # gt: no tracker


def test_the_budgets_parts_name_timed_calls():
    """A renamed timer would drop out of the sums silently."""
    timed = {process: {label.strip() for *_, label in calls} for process, calls in TIMED.items()}
    assert set(PER_PERIOD) <= timed["sim_bridge"]
    assert all(set(labels) <= timed[process] for process, labels in TRANSPORT.items())


def test_the_budget_is_the_bar_over_the_tables_simulated_time(tmp_path):
    files = []
    for name, times in (("a.json", [600.0, 300.0]), ("b.json", [900.0])):
        (tmp_path / name).write_text(json.dumps([{"sim_time_s": t} for t in times]))
        files.append(tmp_path / name)
    assert budget_ms_per_sim_s(files, minutes=30, cores=2) == (1800.0, 2000.0)  # 2 cores x 1800 s over 1800 s
