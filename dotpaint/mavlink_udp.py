"""MAVLink 2 over one UDP socket, as every side of the stack uses it.

- One datagram is parsed on its own: a hostile or torn datagram cannot leave
  half a frame in the parser to swallow the next good one.
- The port is bound exclusively (no SO_REUSEADDR: two processes on one port
  would each get part of the traffic); a clash is a :class:`PortInUse` naming it.
- Signing (pymavlink's) with the signature checked *before* the replay
  timestamp is recorded: pymavlink records first, so one forged frame with a
  far-future timestamp would make every genuine frame of that stream a replay.
"""
from __future__ import annotations

import errno
import hashlib
import socket
import time
import types
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

MAX_DATAGRAM = 65535
SIGNING_EPOCH_S = 1420070400  # 2015-01-01, MAVLink signing timestamps count 10 us from there
NEW_STREAM_MAX_AGE = 6_000_000  # 1 min in 10 us units: how old a new stream's first timestamp may be


class PortInUse(OSError):
    pass


def read_key_file(path: Path) -> bytes:
    """A 32-byte key: 32 raw bytes, 64 hex digits, or a passphrase (sha256, as MAVProxy)."""
    data = path.read_bytes()
    if len(data) == 32:
        return data
    text = data.decode("utf-8", errors="replace").strip()
    try:
        if len(text) == 64:
            return bytes.fromhex(text)
    except ValueError:
        pass
    if not text:
        raise ValueError(f"{path}: empty signing key file")
    return hashlib.sha256(text.encode()).digest()


def signing_now() -> int:
    return int((time.time() - SIGNING_EPOCH_S) * 1e5)


def _check_signature(self: mavlink.MAVLink, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
    """pymavlink's check, in the order of the MAVLink C library: signature, then timestamp."""
    digest = hashlib.sha256(self.signing.secret_key + bytes(msgbuf[:-6])).digest()[:6]
    if digest != bytes(msgbuf[-6:]):
        return False
    tlow, thigh = self.mav_sign_unpacker.unpack(msgbuf[-12:-6])
    timestamp = tlow + (thigh << 32)
    key = (msgbuf[-13], src_system, src_component)
    last = self.signing.stream_timestamps.get(key)
    if (last is not None and timestamp <= last) or (last is None and timestamp + NEW_STREAM_MAX_AGE < self.signing.timestamp):
        return False  # a replay, or a stream older than a minute
    self.signing.stream_timestamps[key] = timestamp
    self.signing.timestamp = max(self.signing.timestamp, timestamp)
    return True


def enable_signing(mav: mavlink.MAVLink, key: bytes, allow_unsigned: frozenset[int] = frozenset(),
                   min_timestamp: int = 0) -> None:
    """Sign everything sent; accept unsigned only for the message ids in ``allow_unsigned``."""
    s = mav.signing
    s.secret_key = key
    s.sign_outgoing = True
    s.link_id = 0
    s.allow_unsigned_callback = lambda _mav, msg_id: msg_id in allow_unsigned
    s.timestamp = max(signing_now(), min_timestamp + 1, s.timestamp)
    mav.check_signature = types.MethodType(_check_signature, mav)


def bind_udp(host: str, port: int, what: str, rcvbuf_bytes: int = 4 << 20) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf_bytes)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        if exc.errno == errno.EADDRINUSE:
            raise PortInUse(exc.errno, f"UDP {host}:{port} ({what}) is already in use") from None
        raise
    sock.setblocking(False)
    return sock


def parse_datagram(mav: mavlink.MAVLink, data: bytes) -> list[mavlink.MAVLink_message]:
    """The good messages of one datagram; the parser starts clean and ends clean."""
    mav.buf = bytearray()
    mav.buf_index = 0
    try:
        messages = mav.parse_buffer(data) or []
    except Exception:  # robust_parsing covers framing; anything else is garbage too
        messages = []
    mav.buf = bytearray()
    mav.buf_index = 0
    return [m for m in messages if m.get_type() != "BAD_DATA"]


def receive_all(sock: socket.socket) -> list[tuple[bytes, tuple[str, int]]]:
    """Every datagram waiting on a non-blocking socket."""
    datagrams = []
    while True:
        try:
            datagrams.append(sock.recvfrom(MAX_DATAGRAM))
        except (BlockingIOError, ConnectionRefusedError):
            return datagrams


def new_parser(src_system: int, src_component: int) -> mavlink.MAVLink:
    mav = mavlink.MAVLink(None, srcSystem=src_system, srcComponent=src_component)
    mav.robust_parsing = True
    return mav
