"""Shared helpers: real processes on loopback, each test on its own ports."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from tools.lab import golden

FIXTURES = Path(__file__).parent / "fixtures"
# the golden runs are flown once, on one worker: the tests that read them go to that worker, the others anywhere
on_golden_worker = pytest.mark.xdist_group("golden")
GOLDEN_WITH_PLOTS = "paper-ideal"  # the golden run flown with its report's figures and replay (the report tests')


def pytest_configure(config):
    """Before any test (in pytest-xdist's controller, or alone): the numba kernels (the simulator's, and the
    vo mission computer's EKF step) compiled into their cache, once.  On a fresh checkout the first import
    compiles them (~10 s of CPU); in every simulator the first tests start at once on 2 cores, that delayed
    the vehicle's first heartbeat past its clients' patience (seen on a clean clone: the mission computer
    took the link for lost).  The tests' pymavlink clients speak MAVLink 2 (mavutil reads MAVLINK20 when it
    picks a dialect module)."""
    os.environ["MAVLINK20"] = "1"
    if not hasattr(config, "workerinput"):
        subprocess.run([sys.executable, "-c", "import sim_bridge.main, mission.localizer"], check=True)


def pytest_xdist_auto_num_workers(config) -> int:
    """``-n auto``: one worker more than the cores.  A worker waits much of its time (a mission computer
    frozen for 3 s on purpose, processes starting, a vehicle at a real-time speed), and the spare one fills
    those gaps.  Measured on 2 cores: the suite in 190 s with 2 workers, 162 s with 3, 170 s with 4."""
    return len(os.sched_getaffinity(0)) + 1


class Processes:
    def __init__(self, log_dir: Path):
        self.log_dir = log_dir
        self.procs: list[subprocess.Popen] = []

    def start(self, name: str, *args: str) -> subprocess.Popen:
        log = open(self.log_dir / f"{name}.log", "w")
        proc = subprocess.Popen([sys.executable, "-m", *args], stdout=log, stderr=subprocess.STDOUT)
        self.procs.append(proc)
        return proc

    def stop(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in self.procs:
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                p.kill()


@pytest.fixture
def processes(tmp_path):
    procs = Processes(tmp_path)
    yield procs
    procs.stop()


@pytest.fixture(scope="session")
def golden_runs(tmp_path_factory) -> tuple[Path, dict[str, str]]:
    """The golden runs (tools/lab/golden.py), flown once: (their folder, a run folder each by name; {name: sha256
    of its dots.csv}).  Besides deciding what is stale, they are the suite's short missions: the report, replay
    and estimate tests read them instead of flying their own."""
    root = tmp_path_factory.mktemp("golden")
    return root, golden.fly(root, plots=frozenset({GOLDEN_WITH_PLOTS}))


def run_dotpaint(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tools.cli", *args], capture_output=True, text=True, timeout=timeout)


def run_dotpaint_all(arg_lists: list[list[str]], timeout: float = 300) -> list[subprocess.CompletedProcess]:
    """Several ``dotpaint`` commands at once (each on its own instance): a module's missions in
    parallel, the way a campaign runs them."""
    procs = [subprocess.Popen([sys.executable, "-m", "tools.cli", *args], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for args in arg_lists]
    done = []
    for args, p in zip(arg_lists, procs):
        out, err = p.communicate(timeout=timeout)
        done.append(subprocess.CompletedProcess([sys.executable, "-m", "tools.cli", *args], p.returncode, out, err))
    return done


def headless_chromium() -> str:
    """The Chromium binary for report checks; the test is skipped where none is installed
    (.ci/run installs Debian's)."""
    import shutil
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    pytest.skip("no headless Chromium here (apt-get install chromium)")


def open_in_chromium(page: Path, screenshot: Path, height_px: int = 6000) -> str:
    """Load ``page`` in headless Chromium: its DOM after load, and a screenshot of it."""
    browser = headless_chromium()
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", "--virtual-time-budget=5000"]
    subprocess.run([browser, *flags, f"--window-size=1100,{height_px}", f"--screenshot={screenshot}", page.as_uri()],
                   capture_output=True, timeout=120, check=True)
    return subprocess.run([browser, *flags, "--dump-dom", page.as_uri()], capture_output=True, text=True,
                          timeout=120, check=True).stdout
