"""``dotpaint sim --viewer`` on a display (a virtual one, Xvfb): it runs, and stops cleanly."""
import os
import shutil
import subprocess
import sys

import pytest

from dotpaint.px4 import LinkPorts

INSTANCE = 18


@pytest.fixture
def display():
    if shutil.which("Xvfb") is None:
        pytest.skip("no Xvfb here (apt-get install xvfb)")
    xvfb = subprocess.Popen(["Xvfb", "-displayfd", "1", "-screen", "0", "1024x768x24", "-nolisten", "tcp"],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    number = xvfb.stdout.readline().strip()  # Xvfb picks a free display and says which
    yield f":{number}"
    xvfb.terminate()
    xvfb.wait(10)


def test_viewer_runs_on_a_display_and_stops_cleanly(tmp_path, display):
    from pymavlink import mavutil
    sim = subprocess.Popen([sys.executable, "-m", "sim_bridge", "--viewer", "--instance", str(INSTANCE), "--speed", "2",
                            "--state-dir", str(tmp_path / "state")], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                           text=True, env={**os.environ, "DISPLAY": display})
    try:
        conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{LinkPorts.for_instance(INSTANCE).gcs_remote}")
        assert conn.recv_match(type="ATTITUDE", blocking=True, timeout=20) is not None  # simulating, window open
        for _ in range(20):  # it goes on simulating with the window open (counted, not timed)
            assert conn.recv_match(type="ATTITUDE", blocking=True, timeout=10) is not None
        assert sim.poll() is None
    finally:
        sim.terminate()
        output = sim.communicate(timeout=20)[0]
    assert sim.returncode == 0, output
