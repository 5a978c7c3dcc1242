"""MAVLink 2 over UDP, one socket per link, PX4 SITL style.

A link binds a local port and sends to a remote port on 127.0.0.1 until a
peer writes to it; from then on it answers the address of the last message
it *accepted*, as PX4 does.  Optional MAVLink 2 signing per link: once a key
is set, unsigned messages are dropped; HEARTBEAT and RADIO_STATUS pass the
signature check as PX4 lets them, but they change nothing here (no peer
change, no routing, no forwarding), so no unsigned sender can redirect a
signed link.  The signing timestamp is persisted so that it never goes
backwards across restarts.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from dotpaint.mavlink_udp import (Payload, bind_udp, enable_signing, new_parser, pack_message, parse_datagram,
                                  receive_all)
from dotpaint.px4 import AUTOPILOT_COMPID, AUTOPILOT_SYSID
from dotpaint.records import RecordFile

UNSIGNED_ALLOWED = frozenset({mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_RADIO_STATUS})


@dataclass
class LinkConfig:
    name: str
    local_port: int
    remote_port: int
    host: str = "127.0.0.1"
    streams_hz: dict[str, float] = field(default_factory=dict)
    signing_key: bytes | None = None
    signing_state: Path | None = None  # where the signing timestamp is kept


class TlogWriter:
    """MAVProxy's .tlog: each message preceded by its time, big-endian uint64 microseconds since 1970."""

    def __init__(self, file: RecordFile, time_us):
        self.file = file
        self.time_us = time_us

    def write(self, packed: bytes) -> None:
        self.file.write(struct.pack(">Q", self.time_us()) + packed)

    def write_all(self, packed: list[bytes]) -> None:
        """Messages sent together (one datagram, one moment): one stamp, one write."""
        stamp = struct.pack(">Q", self.time_us())
        self.file.write(stamp + stamp.join(packed))

    def close(self) -> None:
        self.file.close()


class UdpLink:
    def __init__(self, config: LinkConfig, tlog: TlogWriter | None = None):
        self.config = config
        self.tlog = tlog
        self.sock = bind_udp(config.host, config.local_port, f"vehicle {config.name} link")
        self.peer: tuple[str, int] = (config.host, config.remote_port)
        self.mav = new_parser(AUTOPILOT_SYSID, AUTOPILOT_COMPID)
        self.seen: set[tuple[int, int]] = set()  # (sysid, compid) heard on this link
        self.ignored_unsigned = 0  # unsigned HEARTBEAT / RADIO_STATUS on a signed link
        self._outbox: list[tuple[mavlink.MAVLink_message | Payload, mavlink.MAVLink]] = []
        self.last_datagram: list[tuple[mavlink.MAVLink_message | Payload, mavlink.MAVLink]] = []  # the last flush
        if config.signing_key is not None:
            self.set_signing_key(config.signing_key)

    @property
    def name(self) -> str:
        return self.config.name

    @property
    def signed(self) -> bool:
        return self.mav.signing.secret_key is not None

    def set_signing_key(self, key: bytes) -> None:
        enable_signing(self.mav, key, UNSIGNED_ALLOWED, self._stored_timestamp())

    def _stored_timestamp(self) -> int:
        path = self.config.signing_state
        return int(path.read_text()) if path is not None and path.exists() else 0

    def save_signing_state(self) -> None:
        path = self.config.signing_state
        if self.signed and path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(str(self.mav.signing.timestamp))

    def send(self, msg: mavlink.MAVLink_message | Payload) -> None:
        self.send_bytes(self._pack(msg))

    def queue(self, msg: mavlink.MAVLink_message | Payload, mav: mavlink.MAVLink | None = None) -> None:
        """Hold a message for :meth:`flush`: one datagram carries many messages.

        MAVLink over UDP is a byte stream cut into datagrams; every parser
        (pymavlink, MAVSDK, QGC) takes several messages per datagram, and one
        sendto per frame instead of per message is most of a loopback
        simulator's I/O cost.  ``mav``: the packer of another component
        sharing this link (the tracker, compid 197).
        """
        self._outbox.append((msg, mav or self.mav))

    def _pack(self, msg: mavlink.MAVLink_message | Payload) -> bytes:
        packed = pack_message(self.mav, msg)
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
            self.last_datagram, self._outbox = self._outbox, []
            self.resend_last()

    def resend_last(self) -> None:
        """Send the last flushed messages (again), freshly packed: a signed peer refuses replays."""
        if self.last_datagram:
            packed = [pack_message(mav, msg) for msg, mav in self.last_datagram]
            if self.tlog is not None:
                self.tlog.write_all(packed)
            self.send_bytes(b"".join(packed))

    def send_bytes(self, data: bytes) -> None:
        try:
            self.sock.sendto(data, self.peer)
        except (ConnectionRefusedError, BlockingIOError):
            pass  # nobody listening yet / buffer full: UDP semantics

    def receive(self) -> list[mavlink.MAVLink_message]:
        """The messages this link accepts; only they move the peer (the address answered)."""
        messages = []
        signed = self.signed
        for data, addr in receive_all(self.sock):
            for msg in parse_datagram(self.mav, data):
                if signed and not msg.get_signed():
                    self.ignored_unsigned += 1
                    continue
                self.peer = addr
                self.seen.add((msg.get_srcSystem(), msg.get_srcComponent()))
                if self.tlog is not None:
                    self.tlog.write(msg.get_msgbuf())
                messages.append(msg)
        return messages

    def fileno(self) -> int:
        return self.sock.fileno()

    def close(self) -> None:
        self.save_signing_state()
        self.sock.close()
