"""MAVLink 2 over UDP, one socket per link, PX4 SITL style.

A link binds a local port and sends to a remote port on 127.0.0.1 until a
peer writes to it; from then on it answers the peer's address, as PX4 does.
Optional MAVLink 2 signing per link (pymavlink's implementation): once a
key is set, unsigned messages are dropped except HEARTBEAT and
RADIO_STATUS (PX4's exceptions), and the signing timestamp is persisted so
that it never goes backwards across restarts.
"""
from __future__ import annotations

import hashlib
import socket
import struct
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

from pymavlink.dialects.v20 import common as mavlink

from dotpaint.px4 import AUTOPILOT_COMPID, AUTOPILOT_SYSID

MAX_DATAGRAM = 65535
UNSIGNED_ALLOWED = {mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_RADIO_STATUS}
SIGNING_EPOCH_S = 1420070400  # 2015-01-01, MAVLink signing timestamps count 10 us from there


@dataclass
class LinkConfig:
    name: str
    local_port: int
    remote_port: int
    host: str = "127.0.0.1"
    streams_hz: dict[str, float] = field(default_factory=dict)
    signing_key: bytes | None = None
    signing_state: Path | None = None  # where the signing timestamp is kept


def read_key_file(path: Path) -> bytes:
    """A 32-byte key: 32 raw bytes, 64 hex digits, or a passphrase (sha256, as MAVProxy)."""
    data = path.read_bytes()
    if len(data) == 32:
        return data
    text = data.decode("utf-8").strip()
    try:
        if len(text) == 64:
            return bytes.fromhex(text)
    except ValueError:
        pass
    if not text:
        raise ValueError(f"{path}: empty signing key file")
    return hashlib.sha256(text.encode()).digest()


class TlogWriter:
    """MAVProxy's .tlog: each message preceded by its time, big-endian uint64 microseconds since 1970."""

    def __init__(self, file: BinaryIO, time_us):
        self.file = file
        self.time_us = time_us

    def write(self, packed: bytes) -> None:
        self.file.write(struct.pack(">Q", self.time_us()) + packed)

    def close(self) -> None:
        self.file.close()


class UdpLink:
    def __init__(self, config: LinkConfig, tlog: TlogWriter | None = None):
        self.config = config
        self.tlog = tlog
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sock.bind((config.host, config.local_port))
        self.sock.setblocking(False)
        self.peer: tuple[str, int] = (config.host, config.remote_port)
        self.mav = mavlink.MAVLink(None, srcSystem=AUTOPILOT_SYSID, srcComponent=AUTOPILOT_COMPID)
        self.mav.robust_parsing = True
        self.seen: set[tuple[int, int]] = set()  # (sysid, compid) heard on this link
        self.rejected = 0  # messages dropped by signing
        self._outbox: list[bytes] = []
        if config.signing_key is not None:
            self.set_signing_key(config.signing_key)

    @property
    def name(self) -> str:
        return self.config.name

    @property
    def signed(self) -> bool:
        return self.mav.signing.secret_key is not None

    def set_signing_key(self, key: bytes) -> None:
        s = self.mav.signing
        s.secret_key = key
        s.sign_outgoing = True
        s.link_id = 0
        s.allow_unsigned_callback = lambda _mav, msg_id: msg_id in UNSIGNED_ALLOWED
        now = int((time.time() - SIGNING_EPOCH_S) * 1e5)
        s.timestamp = max(now, self._stored_timestamp() + 1, s.timestamp)

    def _stored_timestamp(self) -> int:
        path = self.config.signing_state
        return int(path.read_text()) if path is not None and path.exists() else 0

    def save_signing_state(self) -> None:
        path = self.config.signing_state
        if self.signed and path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(str(self.mav.signing.timestamp))

    def send(self, msg: mavlink.MAVLink_message) -> None:
        self.send_bytes(self._pack(msg))

    def queue(self, msg: mavlink.MAVLink_message) -> None:
        """Hold a message for :meth:`flush`: one datagram carries many messages.

        MAVLink over UDP is a byte stream cut into datagrams; every parser
        (pymavlink, MAVSDK, QGC) takes several messages per datagram, and one
        sendto per frame instead of per message is most of a loopback
        simulator's I/O cost.
        """
        self._outbox.append(self._pack(msg))

    def queue_raw(self, packed: bytes) -> None:
        """Queue a message another component packed (a sensor sharing this link)."""
        if self.tlog is not None:
            self.tlog.write(packed)
        self._outbox.append(packed)

    def _pack(self, msg: mavlink.MAVLink_message) -> bytes:
        packed = msg.pack(self.mav)
        if self.tlog is not None:
            self.tlog.write(packed)
        return packed

    def forward(self, packed: bytes) -> None:
        """Send a message received elsewhere, unchanged (its own signature, if any)."""
        if self.tlog is not None:
            self.tlog.write(packed)
        self.send_bytes(packed)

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
            for msg in self.mav.parse_buffer(data) or []:
                if msg.get_type() == "BAD_DATA":
                    self.rejected += int(self.signed)
                    continue
                self.peer = addr
                self.seen.add((msg.get_srcSystem(), msg.get_srcComponent()))
                if self.tlog is not None:
                    self.tlog.write(msg.get_msgbuf())
                messages.append(msg)

    def fileno(self) -> int:
        return self.sock.fileno()

    def close(self) -> None:
        self.save_signing_state()
        self.sock.close()
