"""The mission computer's MAVLink link to its autopilot (PX4 or ours).

Plain pymavlink over UDP: listens where PX4 SITL's API link sends (14540),
answers the autopilot's address, identifies as sysid 1 / compid 191.
"""
from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink.mavutil is imported

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from dotpaint.px4 import AUTOPILOT_SYSID, MISSION_COMPUTER_COMPID  # noqa: E402


class VehicleLink:
    def __init__(self, url: str):
        self.conn = mavutil.mavlink_connection(url, source_system=AUTOPILOT_SYSID,
                                               source_component=MISSION_COMPUTER_COMPID, dialect="common")
        self.mav: mavlink.MAVLink = self.conn.mav
        self.mav.robust_parsing = True

    def receive(self) -> list[mavlink.MAVLink_message]:
        """Every message waiting on the socket (non-blocking)."""
        messages = []
        while True:
            data = self.conn.recv()
            if not data:
                return messages
            messages.extend(m for m in self.mav.parse_buffer(data) or [] if m.get_type() != "BAD_DATA")

    def send(self, msg: mavlink.MAVLink_message) -> None:
        if not self.conn.clients:
            return  # nobody heard yet: nowhere to answer
        self.conn.write(msg.pack(self.mav))

    def fileno(self) -> int:
        return self.conn.port.fileno()

    def close(self) -> None:
        self.conn.close()
