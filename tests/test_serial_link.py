"""The mission computer on a serial line (``--url serial:DEVICE:BAUD``), a pseudo-terminal pair standing in for
the wire between a companion computer and a flight controller's TELEM port.

The far end of the pty is bridged to the own autopilot's API link (UDP) frame by frame, as a telemetry radio
or a router would; the whole mission runs through it, signed."""
from __future__ import annotations

import os
import select
import socket
import subprocess
import sys
import threading
import tty

import pytest
from pymavlink.dialects.v20 import common as mavlink

from conftest import FIXTURES
from dotpaint.px4 import LinkPorts

INSTANCE = 25


class PtyBridge(threading.Thread):
    """pty master <-> UDP: bytes from the wire cut into frames by pymavlink's stream parser, a datagram each."""

    def __init__(self, master_fd: int, local_port: int, remote_port: int):
        super().__init__(daemon=True)
        self.master_fd = master_fd
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", local_port))
        self.remote = ("127.0.0.1", remote_port)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.stop = threading.Event()
        self.frames_from_wire = 0

    def run(self) -> None:
        while not self.stop.is_set():
            ready, _, _ = select.select([self.master_fd, self.sock], [], [], 0.1)
            if self.sock in ready:
                data, _ = self.sock.recvfrom(65535)
                os.write(self.master_fd, data)
            if self.master_fd in ready:
                for msg in self.parser.parse_buffer(os.read(self.master_fd, 65536)) or []:
                    if msg.get_type() != "BAD_DATA":
                        self.frames_from_wire += 1
                        self.sock.sendto(bytes(msg.get_msgbuf()), self.remote)


def test_mission_over_a_serial_line_paints_every_dot(processes, tmp_path):
    ports = LinkPorts.for_instance(INSTANCE)
    key = tmp_path / "signing.key"
    key.write_bytes(os.urandom(32))
    master, slave = os.openpty()
    tty.setraw(master)
    bridge = PtyBridge(master, ports.api_remote, ports.api_local)
    bridge.start()
    try:
        processes.start("sim", "sim_bridge", "--lockstep", "--instance", str(INSTANCE), "--state-dir",
                        str(tmp_path / "vehicle"), "--signing-key", str(key), "--signed-links", "gcs,api")
        mission = processes.start("mission", "mission", "--lockstep", "--instance", str(INSTANCE), "--estimator",
                                  "best", "--url", f"serial:{os.ttyname(slave)}:921600", "--signing-key", str(key),
                                  "--journal", str(tmp_path / "journal.jsonl"), "--exit-when-done")
        gcs = subprocess.run([sys.executable, "-m", "tools.gcs", "--instance", str(INSTANCE), "--drawing",
                              str(FIXTURES / "three_dots.csv"), "--signing-key", str(key)],
                             capture_output=True, text=True, timeout=60)
        assert gcs.returncode == 0, gcs.stderr
        assert mission.wait(timeout=240) == 0, (tmp_path / "mission.log").read_text()[-2000:]
    finally:
        bridge.stop.set()
        bridge.join(2)
        os.close(slave)
    assert bridge.frames_from_wire > 1000  # every setpoint of the flight crossed the wire


def test_serial_device_missing_is_refused_in_one_line(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "mission", "--instance", str(INSTANCE + 1), "--url",
                           f"serial:{tmp_path / 'ttyNONE'}:921600"], capture_output=True, text=True, timeout=30)
    assert proc.returncode == 2 and "ttyNONE" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.parametrize("url", ["serial:/dev/ttyUSB0", "tcp:127.0.0.1:5760"])
def test_bad_url_is_refused(url):
    proc = subprocess.run([sys.executable, "-m", "mission", "--url", url], capture_output=True, text=True, timeout=30)
    assert proc.returncode == 2 and "--url" in proc.stderr
