"""``dotpaint monitor`` follows a real mission: redrawn in place on a terminal, one line per change when piped."""
import os
import pty
import re
import subprocess
import sys
import time

from conftest import FIXTURES

INSTANCE = 16


def _follow(run: subprocess.Popen) -> tuple[int, str]:
    """The monitor on a terminal (the dashboard mode) until it exits.  Started again while it finds no
    mission computer (exit 2: at start-up, or its first query unanswered on a loaded machine) and the
    mission still runs: a slow start is waited for, not a wall-clock window."""
    while True:
        main, terminal = pty.openpty()
        monitor = subprocess.Popen([sys.executable, "-m", "tools.cli", "monitor", "--instance", str(INSTANCE)],
                                   stdout=terminal, stderr=subprocess.PIPE)
        os.close(terminal)
        output = b""
        while True:
            try:
                chunk = os.read(main, 65536)
            except OSError:  # the monitor closed its end
                break
            if not chunk:
                break
            output += chunk
        os.close(main)
        code = monitor.wait(60)
        if code != 2 or run.poll() is not None:
            return code, output.decode()
        time.sleep(0.2)


def test_monitor_redraws_a_dashboard_until_the_mission_completes(tmp_path):
    run = subprocess.Popen([sys.executable, "-m", "tools.cli", "run", "--drawing", str(FIXTURES / "three_dots.csv"),
                            "--instance", str(INSTANCE), "--out", str(tmp_path / "run"), "--quiet", "--no-plots", "--ideal"],
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    code, text = _follow(run)
    assert code == 0
    assert run.wait(120) == 0, run.stderr.read()
    assert "\x1b[2K" in text and "\x1b[" in text.split("\x1b[2K", 2)[-1]  # lines cleared and redrawn in place
    final = text.rsplit("dotpaint v16", 1)[-1]
    assert "phase    complete" in final and "4/4" in final and "#" * 40 in final
    assert "battery " in final and "painted at" in final
    gamma_deg = float(re.search(r"gamma = ([+-][0-9.]+) deg", final).group(1))
    assert abs(gamma_deg - 10.0) < 0.5  # the placement's angle, estimated
