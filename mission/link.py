"""The mission computer's MAVLink link to its autopilot (PX4 or ours).

One UDP socket where PX4 SITL's API link sends (14540 + N), identifying as
sysid 1 / compid 191.  It answers one peer: the address its autopilot's
messages (system ``target_system``, compid 1) come from; until that peer
has been silent for ``PEER_SILENT_S`` no other address is heard, so a
stranger's datagrams (forged or not) neither steer the vehicle state nor
draw our setpoints away.  With a signing key every message must be signed.
"""
from __future__ import annotations

import contextlib
import os
import select
import termios
import time
import tty
from collections.abc import Iterator


from pymavlink.dialects.v20 import common as mavlink

from dotpaint.mavlink_udp import (MAX_DATAGRAMS_PER_READ, Payload, bind_udp, enable_signing,
                                  new_parser, pack_message, parse_datagram, receive_all)
from dotpaint.px4 import AUTOPILOT_COMPID, AUTOPILOT_SYSID, MISSION_COMPUTER_COMPID

PEER_SILENT_S = 2.0


class VehicleLink:
    def __init__(self, port: int, target_system: int = AUTOPILOT_SYSID, signing_key: bytes | None = None,
                 host: str = "127.0.0.1"):
        self.sock = bind_udp(host, port, "mission computer MAVLink")
        self.mav = new_parser(AUTOPILOT_SYSID, MISSION_COMPUTER_COMPID)
        if signing_key is not None:
            enable_signing(self.mav, signing_key)  # nothing unsigned is accepted
        self.target_system = target_system
        self.peer: tuple[str, int] | None = None
        self.last_heard_s = -1.0  # wall clock of the peer's last accepted message
        self.ignored = 0  # messages from other addresses
        self._datagram: list[bytes] | None = None  # packed messages held by :meth:`datagram`
        self.drained = True  # the last receive emptied the socket (no backlog left)

    def receive(self) -> list[mavlink.MAVLink_message]:
        """Every accepted message waiting on the socket (non-blocking), up to one read's limit."""
        messages = []
        datagrams = receive_all(self.sock)
        self.drained = len(datagrams) < MAX_DATAGRAMS_PER_READ
        for data, addr in datagrams:
            parsed = parse_datagram(self.mav, data)
            if addr != self.peer:
                if not self._adopt(addr, parsed):
                    self.ignored += len(parsed)
                    continue
            self.last_heard_s = time.monotonic()
            messages.extend(parsed)
        return messages

    def _adopt(self, addr: tuple[str, int], parsed: list[mavlink.MAVLink_message]) -> bool:
        """A new peer only on a message of its autopilot, and only if the old one went silent.  Any message,
        not only a HEARTBEAT (a heartbeat is as easy to forge): a lockstep simulator waiting for its answer
        sends its frame again and nothing else, and a restarted mission computer must find it by that."""
        if self.peer is not None and time.monotonic() - self.last_heard_s < PEER_SILENT_S:
            return False
        if not any(self.from_autopilot(m) for m in parsed):
            return False
        self.peer = addr
        return True

    def from_autopilot(self, msg: mavlink.MAVLink_message) -> bool:
        return msg.get_srcSystem() == self.target_system and msg.get_srcComponent() == AUTOPILOT_COMPID

    def send(self, msg: mavlink.MAVLink_message | Payload) -> None:
        if self.peer is None:
            return  # nobody heard yet: nowhere to answer
        packed = pack_message(self.mav, msg)
        if self._datagram is not None:
            self._datagram.append(packed)
        else:
            self._send_bytes(packed)

    @contextlib.contextmanager
    def datagram(self) -> Iterator[None]:
        """Everything sent inside goes out as one datagram, in order, at the end: a lockstep frame's answer
        (odometry, setpoint, ...) wakes the simulator once.  A sendto that wakes a process blocked in select
        cost 24 us of the sender's CPU on this host at a slow moment (tools.lab.frame_costs at 9dafb89), five times
        the packing of a message.  Not nested: the inner block would send the outer one's messages."""
        self._datagram = []
        try:
            yield
        finally:
            packed, self._datagram = self._datagram, None
            if packed:
                self._send_bytes(b"".join(packed))

    def _send_bytes(self, data: bytes) -> None:
        try:
            self.sock.sendto(data, self.peer)
        except (ConnectionRefusedError, BlockingIOError):
            pass  # UDP semantics

    def fileno(self) -> int:
        return self.sock.fileno()

    def close(self) -> None:
        self.sock.close()


class CameraLink:
    """The tracker's own UDP input (``--camera-url``): a camera on the companion computer, not behind the
    autopilot.  Only its ODOMETRY is taken (:meth:`mission.main.MissionComputer.handle` checks the component)."""

    def __init__(self, host: str, port: int):
        self.sock = bind_udp(host, port, "mission computer camera input")
        self.mav = new_parser(AUTOPILOT_SYSID, MISSION_COMPUTER_COMPID)

    def receive(self) -> list[mavlink.MAVLink_message]:
        return [msg for data, _ in receive_all(self.sock) for msg in parse_datagram(self.mav, data)
                if msg.get_type() == "ODOMETRY"]

    def fileno(self) -> int:
        return self.sock.fileno()

    def close(self) -> None:
        self.sock.close()


SERIAL_WRITE_TIMEOUT_S = 0.5  # a wire that takes no bytes for this long drops the rest of a write (UART semantics)


class SerialVehicleLink(VehicleLink):
    """The flight controller on a serial line (``--url serial:DEVICE:BAUD``), as a companion computer wires a
    PX4 TELEM port: a byte stream, so frames are cut by pymavlink's stream parser (which verifies signatures
    with the same key) instead of one datagram at a time.  The wire is the peer: nobody else is on it."""

    def __init__(self, device: str, baud: int, target_system: int = AUTOPILOT_SYSID,
                 signing_key: bytes | None = None):
        self.fd = open_serial(device, baud)
        self.mav = new_parser(AUTOPILOT_SYSID, MISSION_COMPUTER_COMPID)
        if signing_key is not None:
            enable_signing(self.mav, signing_key)
        self.target_system = target_system
        self.peer = device  # :meth:`send` answers only a known peer: on a wire it is known from the start
        self.last_heard_s = -1.0
        self.ignored = 0
        self._datagram = None
        self.drained = True  # a read takes all the wire holds

    def receive(self) -> list[mavlink.MAVLink_message]:
        chunks = []
        while True:
            try:
                data = os.read(self.fd, 65536)
            except BlockingIOError:
                break
            if not data:
                break
            chunks.append(data)
        if not chunks:
            return []
        messages = [m for m in (self.mav.parse_buffer(b"".join(chunks)) or []) if m.get_type() != "BAD_DATA"]
        if any(self.from_autopilot(m) for m in messages):
            self.last_heard_s = time.monotonic()
        return messages

    def _send_bytes(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            try:
                view = view[os.write(self.fd, view):]
            except BlockingIOError:
                if not select.select([], [self.fd], [], SERIAL_WRITE_TIMEOUT_S)[1]:
                    return

    def fileno(self) -> int:
        return self.fd

    def close(self) -> None:
        os.close(self.fd)


def open_serial(device: str, baud: int) -> int:
    """``device`` raw (8N1, no echo, no flow control) at ``baud``, non-blocking; OSError names the device."""
    speed = getattr(termios, f"B{baud}", None)
    if speed is None:
        raise OSError(f"serial {device}: {baud} baud is not a standard rate here")
    try:
        fd = os.open(device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    except OSError as exc:
        raise OSError(f"serial {device}: {exc.strerror}") from None
    tty.setraw(fd)
    attrs = termios.tcgetattr(fd)
    attrs[4] = attrs[5] = speed  # ispeed, ospeed
    attrs[2] = (attrs[2] & ~termios.CRTSCTS) | termios.CLOCAL | termios.CREAD
    termios.tcsetattr(fd, termios.TCSANOW, attrs)
    return fd
