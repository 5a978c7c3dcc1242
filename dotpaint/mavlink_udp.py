"""MAVLink 2 over one UDP socket, as every side of the stack uses it.

- One datagram is parsed on its own: a hostile or torn datagram cannot leave
  half a frame in the parser to swallow the next good one.
- The port is bound exclusively (no SO_REUSEADDR: two processes on one port
  would each get part of the traffic); a clash is a :class:`PortInUse` naming it.
- Signing (pymavlink's) with the signature checked *before* the replay
  timestamp is recorded: pymavlink records first, so one forged frame with a
  far-future timestamp would make every genuine frame of that stream a replay.
- Messages are packed by a direct path too (:func:`pack_message`, the same
  bytes as pymavlink's ``pack``), which also counts the sequence number as
  ``MAVLink.send`` does: PX4 and MAVSDK read packet loss from it.
- Well-formed MAVLink 2 frames are decoded by a direct path (header, CRC,
  signature, then the message class's own struct), three times faster than
  pymavlink's byte-by-byte parser; everything else (MAVLink 1, garbage, torn
  or corrupt frames, unknown ids) goes through pymavlink's parser from that
  point on, so the result is pymavlink's in every case.
"""
from __future__ import annotations

import errno
import functools
import hashlib
import operator
import socket
import struct
import time
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

from pymavlink.dialects.v20 import common as mavlink

MAX_DATAGRAM = 65535
MAX_DATAGRAMS_PER_READ = 256  # per receive_all call: far above a frame's or a client's burst, so only a flood is split
SIGNING_EPOCH_S = 1420070400  # 2015-01-01, MAVLink signing timestamps count 10 us from there
NEW_STREAM_MAX_AGE = 6_000_000  # 1 min in 10 us units: how old a new stream's first timestamp may be


class PortInUse(OSError):
    pass


def read_key_file(path: Path) -> bytes:
    """A 32-byte key: 32 raw bytes, 64 hex digits, or a passphrase (sha256, as MAVProxy); ValueError names
    the file when it cannot be read."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ValueError(f"{path}: cannot read the signing key file: {exc.strerror}") from None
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
    digest = hashlib.sha256(self.signing.secret_key)
    digest.update(memoryview(msgbuf)[:-6])
    if digest.digest()[:6] != msgbuf[-6:]:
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


HEADER_LEN = 10  # MAVLink 2: STX, len, incompat, compat, seq, sysid, compid, msgid (3 bytes)
SIGNATURE_LEN = mavlink.MAVLINK_SIGNATURE_BLOCK_LEN
_MAGIC = mavlink.PROTOCOL_MARKER_V2
_SIGNED = mavlink.MAVLINK_IFLAG_SIGNED
_REJECTED = object()  # a frame pymavlink would also drop (bad signature): skipped
_MESSAGE_TYPES, _Header = mavlink.mavlink_map, mavlink.MAVLink_header
_MCRF4XX = getattr(mavlink, "mcrf4xx", None)  # the CRC function pymavlink's x25crc calls (fastcrc), when it has one


def _frame_crc(header_and_payload: memoryview | bytes, crc_extra: bytes) -> int:
    """MAVLink's X.25 CRC of a frame's bytes after the magic byte, then its message's CRC_EXTRA (one byte;
    pymavlink's x25crc, without its object per call: this runs for every message packed or decoded)."""
    if _MCRF4XX is None:
        return mavlink.x25crc(bytes(header_and_payload) + crc_extra).crc
    return _MCRF4XX(crc_extra, _MCRF4XX(header_and_payload, 0xFFFF))  # it reads any buffer


_CRC_EXTRA_BYTES = tuple(bytes((b,)) for b in range(256))


@functools.cache
def _arguments(msgtype: Any) -> Callable[[tuple], tuple]:
    """The constructor's arguments from the unpacked struct, as pymavlink's decode makes them (precomputed
    per message type): the fields reordered, arrays as lists, strings cut at their first NUL."""
    lengths, orders = msgtype.lengths, msgtype.orders
    strings = {i for i, t in enumerate(msgtype.fieldtypes) if t == "char"}
    if sum(lengths) == len(lengths) and not strings:  # only reordering: one C call
        return operator.itemgetter(*orders) if len(orders) > 1 else lambda t: (t[orders[0]],)
    # one expression, made once per type (a loop over the fields cost three times as much with arrays):
    # pymavlink's rule, an array is a list unless the struct gives it as one bytes value ("Ns")
    unpacked_bytes = [isinstance(v, bytes) for v in msgtype.unpacker.unpack(bytes(msgtype.unpacker.size))]
    parts = []
    for i, order in enumerate(orders):
        tip, n = sum(lengths[:order]), lengths[order]
        part = f"t[{tip}]" if n == 1 or unpacked_bytes[tip] else f"list(t[{tip}:{tip + n}])"
        parts.append(part + '.rstrip(b"\\x00")' if i in strings else part)
    return eval(f"lambda t: ({', '.join(parts)},)")  # noqa: S307 -- indices computed here


def _check_frame_signature(mav: mavlink.MAVLink, msgbuf: bytearray, msg_id: int, signed: bool,
                           src: tuple[int, int]) -> tuple[bool, bool]:
    """(accepted, signature good): pymavlink's rule (and its counters) for a frame on a signing link."""
    s = mav.signing
    if signed:
        s.sig_count += 1
        if mav.check_signature(msgbuf, *src):
            s.goodsig_count += 1
            return True, True
        s.badsig_count += 1
    if s.allow_unsigned_callback is not None and s.allow_unsigned_callback(mav, msg_id):
        s.unsigned_count += 1
        return True, False
    s.reject_count += 1
    return False, False


@functools.cache
def _decode_plan(msg_id: int) -> tuple | None:
    """What decoding a message id needs, looked up once (None: an id this dialect does not know)."""
    msgtype = _MESSAGE_TYPES.get(msg_id)
    if msgtype is None:
        return None
    unpacker = msgtype.unpacker
    return msgtype, _CRC_EXTRA_BYTES[msgtype.crc_extra], unpacker.unpack, unpacker.size, _arguments(msgtype)


def _decode_frame(mav: mavlink.MAVLink, data: bytes, start: int, payload_len: int, signature_len: int):
    """One well-formed MAVLink 2 frame as pymavlink's decode makes it; None: not for this path."""
    end_payload = start + HEADER_LEN + payload_len
    msg_id = data[start + 7] | data[start + 8] << 8 | data[start + 9] << 16
    plan = _decode_plan(msg_id)
    if plan is None:
        return None
    msgtype, crc_extra, unpack, size, arguments = plan
    crc = data[end_payload] | data[end_payload + 1] << 8
    if _frame_crc(data[start + 1:end_payload], crc_extra) != crc:
        return None
    msgbuf = bytearray(data[start:end_payload + 2 + signature_len])
    src = (data[start + 5], data[start + 6])
    signed_ok = False
    if mav.signing.secret_key is not None:
        accepted, signed_ok = _check_frame_signature(mav, msgbuf, msg_id, signature_len > 0, src)
        if not accepted:
            return _REJECTED
    payload = data[start + HEADER_LEN:end_payload]
    if payload_len < size:
        payload = payload + bytes(size - payload_len)  # MAVLink 2 trims trailing zeros
    msg = msgtype(*arguments(unpack(payload[:size])))
    msg._signed = signed_ok
    if signed_ok:
        msg._link_id = msgbuf[-13]
    msg._msgbuf = msgbuf
    msg._payload = msgbuf[6:-(2 + signature_len)]
    msg._crc = crc
    msg._header = _Header(msg_id, data[start + 2], data[start + 3], payload_len, data[start + 4], *src)
    return msg


_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_SIGN_STAMP = struct.Struct("<BQ")


@functools.cache
def _payload_values(msgtype: Any) -> Callable[[mavlink.MAVLink_message], tuple]:
    """The payload's field values in wire order, as one call (packing runs hundreds of times a
    simulated second): strings as the raw bytes pymavlink keeps in ``_NAME_raw``, arrays spread."""
    types = dict(zip(msgtype.fieldnames, msgtype.fieldtypes))
    plan = tuple((f"_{name}_raw", 0) if types[name] == "char" else (name, n)
                 for name, n in zip(msgtype.ordered_fieldnames, msgtype.array_lengths))
    if all(n == 0 for _, n in plan):
        getter = operator.attrgetter(*(name for name, _ in plan))
        return getter if len(plan) > 1 else lambda msg: (getter(msg),)
    # with arrays: one expression, made once per type from the dialect's field names (a loop over the
    # fields cost three times as much for ODOMETRY's 20, two 21-element arrays among them)
    fields = _wire_values([(f"msg.{name}", n) for name, n in plan])
    return eval(f"lambda msg: ({fields},)")  # noqa: S307 -- identifiers of pymavlink's generated dialect


def _wire_values(fields: list[tuple[str, int]]) -> str:
    """Source text of the struct's values in wire order, from (expression, array length or 0) per wire field."""
    return ", ".join(f"*{source}[:{n}]" if n else source for source, n in fields)


class Payload(NamedTuple):
    """A message as its type and its payload's bytes, for :func:`pack_message`: what the streams build at
    250 Hz (pymavlink's message object, then reading its fields back to pack them, cost three times the
    struct's own pack)."""

    msgtype: type
    payload: bytes


@functools.cache
def payload_encoder(msgtype: Any) -> Callable[..., Payload]:
    """A function of the message's fields, in the order of pymavlink's ``<name>_encode`` (every field, arrays
    as sequences of their length), that makes its :class:`Payload`: the same bytes as pymavlink's.  A type
    with a text field is refused (its text needs pymavlink's encoding)."""
    if "char" in msgtype.fieldtypes:
        raise ValueError(f"{msgtype.msgname}: a text field; use pymavlink's encoder")
    wire_field = {order: i for i, order in enumerate(msgtype.orders)}  # wire position -> declared field
    names = [f"f{i}" for i in range(len(msgtype.orders))]
    wire = _wire_values([(names[wire_field[k]], n) for k, n in enumerate(msgtype.array_lengths)])
    return eval(f"lambda {', '.join(names)}: Payload(msgtype, pack({wire}))",  # noqa: S307 -- names made here
                {"Payload": Payload, "msgtype": msgtype, "pack": msgtype.unpacker.pack})


@functools.cache
def _pack_plan(msgtype: Any) -> tuple:
    """What packing a message type needs, looked up once: its payload values, its struct's pack, its id's
    two header fields, its CRC_EXTRA as the byte the CRC ends with."""
    return (_payload_values(msgtype), msgtype.unpacker.pack, msgtype.id & 0xFFFF, msgtype.id >> 16,
            _CRC_EXTRA_BYTES[msgtype.crc_extra])


def pack_message(mav: mavlink.MAVLink, msg: mavlink.MAVLink_message | Payload) -> bytes:
    """``msg`` as MAVLink 2 bytes from ``mav`` (its ids, sequence and signing), as ``mav.send`` packs it."""
    if isinstance(msg, Payload):
        msgtype, full = msg
        _, _, id_low, id_high, crc_extra = _pack_plan(msgtype)
    else:
        kind: Any = type(msg)  # a pymavlink message class (untyped)
        values, pack, id_low, id_high, crc_extra = _pack_plan(kind)
        full = pack(*values(msg))
    payload = full.rstrip(b"\x00") or full[:1]  # MAVLink 2 trims trailing zeros (keeps one byte)
    signing = mav.signing
    signed = signing.sign_outgoing
    header = _HEADER.pack(_MAGIC, len(payload), _SIGNED if signed else 0, 0, mav.seq, mav.srcSystem,
                          mav.srcComponent, id_low, id_high)
    frame = header + payload
    frame += _CRC.pack(_frame_crc(memoryview(frame)[1:], crc_extra))
    if signed:
        frame += _SIGN_STAMP.pack(signing.link_id, signing.timestamp)[:7]
        frame += hashlib.sha256(signing.secret_key + frame).digest()[:6]
        signing.timestamp += 1
    mav.seq = (mav.seq + 1) % 256
    return frame


def parse_datagram(mav: mavlink.MAVLink, data: bytes) -> list[mavlink.MAVLink_message]:
    """The good messages of one datagram; the parser starts clean and ends clean."""
    messages = []
    start, size = 0, len(data)
    while start < size and data[start] == _MAGIC and size - start >= HEADER_LEN + 2:
        payload_len, incompat = data[start + 1], data[start + 2]
        signature_len = SIGNATURE_LEN if incompat & _SIGNED else 0
        frame_end = start + HEADER_LEN + payload_len + 2 + signature_len
        if incompat & ~_SIGNED or frame_end > size:
            break
        msg = _decode_frame(mav, data, start, payload_len, signature_len)
        if msg is None:
            break
        if msg is not _REJECTED:
            messages.append(msg)
        start = frame_end
    if start < size:
        messages += _parse_with_pymavlink(mav, data[start:])
    return messages


def _parse_with_pymavlink(mav: mavlink.MAVLink, data: bytes) -> list[mavlink.MAVLink_message]:
    mav.buf = bytearray()
    mav.buf_index = 0
    try:
        messages = mav.parse_buffer(data) or []
    except Exception:  # robust_parsing covers framing; anything else is garbage too
        messages = []
    mav.buf = bytearray()
    mav.buf_index = 0
    return [m for m in messages if m.get_type() != "BAD_DATA"]


def receive_all(sock: socket.socket, limit: int = MAX_DATAGRAMS_PER_READ) -> list[tuple[bytes, tuple[str, int]]]:
    """The datagrams waiting on a non-blocking socket, in order, at most ``limit`` of them: the rest stay
    queued for the next call.  Unbounded, a flood that refills the socket faster than its reader parses
    kept the reader here for ever (seen: a lockstep simulator under ``--hostile`` on a loaded machine sent
    no resend for 3 s, and its mission computer declared the link lost)."""
    datagrams: list = []
    while len(datagrams) < limit:
        try:
            datagrams.append(sock.recvfrom(MAX_DATAGRAM))
        except (BlockingIOError, ConnectionRefusedError):
            break
    return datagrams


def new_parser(src_system: int, src_component: int) -> mavlink.MAVLink:
    mav = mavlink.MAVLink(None, srcSystem=src_system, srcComponent=src_component)
    mav.robust_parsing = True
    return mav
