"""Campaigns on Dask distributed: a local cluster of 2 workers with a worker killed mid-run, and a
running cluster (scheduler and worker of the test's own) that sends the runs back."""
import fcntl
import json
import os
import signal
import subprocess
import sys
import time

from conftest import FIXTURES
from dotpaint.ports import check_free, instance_ports
from tools.lab.instances import LOCK_DIR
from dotpaint.bus import MissionPhase

FIRST_INSTANCE = 190  # this test's instances: 190 and up


def _held_instance() -> tuple[int, int] | None:
    """(pid, instance) of a worker holding one of this test's instances (running a run there), if any."""
    for instance in range(FIRST_INSTANCE, FIRST_INSTANCE + 4):
        path = LOCK_DIR / f"{instance}.lock"
        if not path.exists():
            continue
        with open(path, "r+") as f:
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
                fcntl.flock(f, fcntl.LOCK_UN)
            except BlockingIOError:
                text = f.read().strip()
                if text:
                    return int(text), instance
    return None


def _a_run_has_painted(out) -> bool:
    """Evidence, not a wait: a run staged in ``out`` (tools/lab/engine.py) has journaled a dot."""
    return any('"type": "dot"' in path.read_text() for path in out.glob(".*.partial-*/*/journal.jsonl"))


def test_campaign_on_a_local_cluster_survives_a_killed_worker(tmp_path):
    out = tmp_path / "campaign"
    proc = subprocess.Popen([sys.executable, "-m", "tools.lab.campaign", "--golden", "committed", "--table", "1", "--gammas", "10",
                             "--cases", "paper+gt", "none+gt", "--drawing", str(FIXTURES / "three_dots.csv"), "--ideal",
                             "--jobs", "2", "--no-plots", "--first-instance", str(FIRST_INSTANCE), "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    killed = None
    deadline = time.monotonic() + 60
    while killed is None and time.monotonic() < deadline and proc.poll() is None:
        # a run is underway once its journal holds a painted dot; the worker holding an instance now is mid-run
        killed = _held_instance() if _a_run_has_painted(out) else None
        if killed is None:
            time.sleep(0.05)
    assert killed is not None, "no worker was ever seen mid-run"
    os.kill(killed[0], signal.SIGKILL)
    output, _ = proc.communicate(timeout=240)
    assert proc.returncode == 0, output
    # the killed run's simulator and mission computer died with it: its instance's ports are free again
    check_free(list(instance_ports(killed[1]).values()), killed[1])
    results = json.loads((out / "results.json").read_text())
    assert len(results) == 2 and all(r["exit"] == 0 and r["exactly_once"] for r in results), output
    assert sorted((r["row"], r["case"]) for r in results) == [("+10", "none+gt"), ("+10", "paper+gt")]
    assert "[done 2/2, running 0, failed 0" in output
    assert sorted(p.name for p in out.iterdir()) == ["g+10_none_gt_s1", "g+10_paper_gt_s1", "report.html",
                                                     "results.json", "table1.md"]
    for r in results:  # every run folder complete, made by the code of this tree
        report = json.loads((out / f"g{r['row']}_{r['case'].replace('+', '_')}_s1" / "report.json").read_text())
        assert report["phase"] == MissionPhase.COMPLETE and report["dots_painted"] == 4
    rerun = subprocess.run([sys.executable, "-m", "tools.lab.campaign", "--golden", "committed", "--table", "1", "--gammas", "10",
                            "--cases", "paper+gt", "none+gt", "--drawing", str(FIXTURES / "three_dots.csv"), "--ideal",
                            "--no-plots", "--first-instance", str(FIRST_INSTANCE), "--out", str(out)],
                           capture_output=True, text=True, timeout=60)
    assert rerun.returncode == 0 and "2 runs already done" in rerun.stdout and "0 to run" in rerun.stdout


def check_campaign_report(out, tmp_path, runs: int) -> None:
    """The campaign's report.html in headless Chromium: its figure decoded, the table, a link to each
    run's own report.html, every one there."""
    import re

    from conftest import open_in_chromium
    dom = open_in_chromium(out / "report.html", tmp_path / "campaign.png", height_px=1500)
    assert 'data-loaded="1/1"' in dom and "paper: none+GT" in dom
    links = re.findall(r"href=\"([^\"]+)\"", dom)
    assert len(links) == runs and all(link.endswith("/report.html") and (out / link).exists() for link in links)


def test_campaign_on_a_running_cluster_gets_its_runs_back_as_archives(tmp_path):
    """--scheduler: a scheduler and a worker of their own (loopback); the worker runs in its own folder
    and the drawing travels with the task; the run folders come back through Dask, complete."""
    scheduler_file = tmp_path / "scheduler.json"
    worker_dir = tmp_path / "worker"
    worker_dir.mkdir()
    drawing = tmp_path / "mine.csv"
    drawing.write_text((FIXTURES / "three_dots.csv").read_text())
    scheduler = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                  "--scheduler-file", str(scheduler_file)],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    worker = None
    try:
        deadline = time.monotonic() + 30
        while not scheduler_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(0.2)
        address = json.loads(scheduler_file.read_text())["address"]
        worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--host", "127.0.0.1", "--nthreads", "1",
                                   "--nworkers", "1", "--no-dashboard", "--local-directory", str(worker_dir)],
                                  cwd=worker_dir, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        out = tmp_path / "campaign"
        proc = subprocess.run([sys.executable, "-m", "tools.lab.campaign", "--golden", "committed", "--table", "1", "--gammas", "0",
                               "--cases", "none+gt", "--drawing", str(drawing), "--scheduler", address,
                               "--first-instance", str(FIRST_INSTANCE + 20), "--out", str(out)],
                              capture_output=True, text=True, timeout=180)
        drawing.unlink()  # the drawing's content is in the provenance, not its path
        rerun = subprocess.run([sys.executable, "-m", "tools.lab.campaign", "--golden", "committed", "--table", "1", "--gammas", "0",
                                "--cases", "none+gt", "--drawing", str(FIXTURES / "three_dots.csv"), "--render-only",
                                "--out", str(out)], capture_output=True, text=True, timeout=60)
    finally:
        for p in (worker, scheduler):
            if p is not None:
                p.terminate()
                p.wait(20)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert f"to run on {address}" in proc.stdout and "[done 1/1, running 0, failed 0" in proc.stdout
    report = json.loads((out / "g+0_none_gt_s1" / "report.json").read_text())
    assert report["phase"] == MissionPhase.COMPLETE and report["exactly_once"] and report["dots_planned"] == 4
    assert (out / "g+0_none_gt_s1" / "dots.csv").exists() and not list(out.glob(".*"))
    assert not list(worker_dir.rglob("report.json"))  # nothing left on the worker's side
    assert "1 runs already done" in rerun.stdout  # the same drawing elsewhere: the same run
    check_campaign_report(out, tmp_path, 1)
