"""MAVLink 2 over UDP, one socket per link, PX4 SITL style.

A link binds a local port and sends to a remote port on 127.0.0.1 until a
peer writes to it; from then on it answers the peer's address, as PX4 does.
"""
from __future__ import annotations

import socket
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from dotpaint.px4 import AUTOPILOT_COMPID, AUTOPILOT_SYSID

MAX_DATAGRAM = 65535


@dataclass
class LinkConfig:
    name: str
    local_port: int
    remote_port: int
    host: str = "127.0.0.1"
    streams_hz: dict[str, float] = field(default_factory=dict)


class UdpLink:
    def __init__(self, config: LinkConfig):
        self.config = config
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sock.bind((config.host, config.local_port))
        self.sock.setblocking(False)
        self.peer: tuple[str, int] = (config.host, config.remote_port)
        self.mav = mavlink.MAVLink(None, srcSystem=AUTOPILOT_SYSID, srcComponent=AUTOPILOT_COMPID)
        self.mav.robust_parsing = True
        self.seen: set[tuple[int, int]] = set()  # (sysid, compid) heard on this link
        self._outbox: list[bytes] = []

    @property
    def name(self) -> str:
        return self.config.name

    def send(self, msg: mavlink.MAVLink_message) -> None:
        self.send_bytes(msg.pack(self.mav))

    def queue(self, msg: mavlink.MAVLink_message) -> None:
        """Hold a message for :meth:`flush`: one datagram carries many messages.

        MAVLink over UDP is a byte stream cut into datagrams; every parser
        (pymavlink, MAVSDK, QGC) takes several messages per datagram, and one
        sendto per frame instead of per message is most of a loopback
        simulator's I/O cost.
        """
        self._outbox.append(msg.pack(self.mav))

    def flush(self) -> None:
        if self._outbox:
            data, self._outbox = b"".join(self._outbox), []
            self.send_bytes(data)

    def send_bytes(self, data: bytes) -> None:
        try:
            self.sock.sendto(data, self.peer)
        except (ConnectionRefusedError, BlockingIOError):
            pass  # nobody listening yet / buffer full: UDP semantics

    def receive(self) -> list[mavlink.MAVLink_message]:
        messages = []
        while True:
            try:
                data, addr = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, ConnectionRefusedError):
                return messages
            self.peer = addr
            for msg in self.mav.parse_buffer(data) or []:
                if msg.get_type() == "BAD_DATA":
                    continue
                self.seen.add((msg.get_srcSystem(), msg.get_srcComponent()))
                messages.append(msg)

    def fileno(self) -> int:
        return self.sock.fileno()

    def close(self) -> None:
        self.sock.close()
