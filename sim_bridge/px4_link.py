"""PX4's simulator interface (``simulator_mavlink``) as the world serves it: one TCP connection, MAVLink 2.

PX4 connects as the client to 127.0.0.1:``LinkPorts.px4_simulator``; every HIL_SENSOR's ``time_usec`` sets
PX4's clock (lockstep) and PX4 answers with HIL_ACTUATOR_CONTROLS once its controllers ran on it.
The world also sends HIL_STATE_QUATERNION (ground truth, for PX4's log) and, in gt, ODOMETRY (the true
pose as external vision, as a motion-capture lab feeds a flight controller).
"""
from __future__ import annotations

import math
import select
import socket


from pymavlink.dialects.v20 import common as mavlink

from dotpaint.px4 import AUTOPILOT_SYSID

SIMULATOR_COMPID = 51  # what PX4's Gazebo bridge uses as its component id (an otherwise unused one)
ACCEPT_TIMEOUT_S = 60.0  # PX4 boots in ~1 s; a loaded machine at start-up takes longer
# HIL_SENSOR.fields_updated bits (PX4 SimulatorMavlink's SensorSource)
FIELDS_ACCEL, FIELDS_GYRO, FIELDS_BARO = 0b111, 0b111000, 0b1101000000000
MODE_FLAG_ARMED = 128  # HIL_ACTUATOR_CONTROLS.mode: MAV_MODE_FLAG_SAFETY_ARMED


class Px4Gone(ConnectionError):
    """PX4 closed the simulator connection (it stopped or died)."""


class Px4SimulatorLink:
    def __init__(self, port: int):
        self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._listener.bind(("127.0.0.1", port))
        self._listener.listen(1)
        self.sock: socket.socket | None = None
        self.mav = mavlink.MAVLink(None, srcSystem=AUTOPILOT_SYSID, srcComponent=SIMULATOR_COMPID)
        self.mav.robust_parsing = True
        self.controls: tuple[float, ...] = (0.0,) * 16
        self.armed = False
        self.controls_time_us = -1  # PX4's time of the last HIL_ACTUATOR_CONTROLS (-1: none yet)

    def accept(self, alive, timeout_s: float = ACCEPT_TIMEOUT_S) -> None:
        """Wait for PX4 to connect; ``alive()`` False (PX4 exited) or the timeout raise :class:`Px4Gone`."""
        waited = 0.0
        while waited < timeout_s:
            ready, _, _ = select.select([self._listener], [], [], 0.2)
            if ready:
                self.sock, _ = self._listener.accept()
                self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                self._listener.close()
                return
            if not alive():
                raise Px4Gone("PX4 exited before it connected to the simulator (see px4.log)")
            waited += 0.2
        raise Px4Gone(f"PX4 did not connect to the simulator within {timeout_s:.0f} s (see px4.log)")

    def send(self, msg: mavlink.MAVLink_message) -> None:
        try:
            self.sock.sendall(msg.pack(self.mav))
        except OSError as exc:
            raise Px4Gone(f"PX4's simulator connection broke: {exc}") from None

    def sensors(self, time_us: int, accel_frd, gyro_frd, pressure_hpa: float | None, temperature_degc: float) -> None:
        fields = FIELDS_ACCEL | FIELDS_GYRO
        if pressure_hpa is not None:
            fields |= FIELDS_BARO
        pressure_alt = math.nan if pressure_hpa is None else 44330.0 * (1.0 - (pressure_hpa / 1013.25) ** 0.190295)
        self.send(self.mav.hil_sensor_encode(
            time_us, *map(float, accel_frd), *map(float, gyro_frd), 0.0, 0.0, 0.0,
            float(pressure_hpa or 0.0), 0.0, float(pressure_alt), float(temperature_degc), fields, 0))

    def receive(self, timeout_s: float) -> bool:
        """Read what PX4 sent within ``timeout_s``; True if a HIL_ACTUATOR_CONTROLS arrived."""
        ready, _, _ = select.select([self.sock], [], [], timeout_s)
        if not ready:
            return False
        try:
            data = self.sock.recv(65536)
        except OSError as exc:
            raise Px4Gone(f"PX4's simulator connection broke: {exc}") from None
        if not data:
            raise Px4Gone("PX4 closed the simulator connection")
        got = False
        for msg in self.mav.parse_buffer(data) or []:
            if msg.get_type() == "HIL_ACTUATOR_CONTROLS":
                self.controls = tuple(msg.controls)
                self.armed = bool(msg.mode & MODE_FLAG_ARMED)
                self.controls_time_us = msg.time_usec
                got = True
        return got

    def close(self) -> None:
        for sock in (self.sock, self._listener):
            if sock is not None:
                sock.close()
