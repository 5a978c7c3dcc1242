"""Fault injection for ``dotpaint run``: what real companion computers and radios do to a mission.

- :class:`LossyRelay`: a UDP relay between the vehicle's API link and the
  mission computer that drops and duplicates datagrams (seeded).
- :class:`PhaseFault`: SIGKILL or SIGSTOP a process the first time the
  mission reaches a phase (``kill-mission@approach``, ``stop-mission@retreat:3``,
  ``kill-sim@painting``), or the pad first comes within M metres of the wall
  (``stop-mission@gap0.02:1.5``: the world waits until the fault has fired;
  several gaps ring one an approach, the widest first).
- :class:`VehicleFault`: a vehicle failure injected the same way, as a ground
  station does with PX4's ``failure`` command (SYS_FAILURE_EN 1, then
  MAV_CMD_INJECT_FAILURE): ``fail-vio-off@approach``, ``fail-motor-off@painting:2``.
- :func:`hostile_datagrams` / :class:`Flood`: malformed, forged and foreign
  MAVLink frames sent at the stack's ports.
"""
from __future__ import annotations

import os
import select
import signal
import socket
import struct
import subprocess
import threading
import time
from dataclasses import dataclass
from typing import Callable, Iterator

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from dotpaint.bus import MissionPhase
from dotpaint.mavlink_udp import bind_udp, enable_signing
from dotpaint.px4 import (AUTOPILOT_COMPID, AUTOPILOT_SYSID, FAILURE_TYPES, FAILURE_UNITS, FORCE_ARM_MAGIC, GCS_COMPID,
                          GCS_SYSID)

FAULT_KINDS = ("kill-mission", "stop-mission", "kill-sim", "fail-UNIT-TYPE")
FAULT_PHASES = tuple(p.value for p in MissionPhase)
FOREIGN_SYSID = 66


class LossyRelay(threading.Thread):
    """The vehicle sends to ``vehicle_side_port``; the mission computer listens on ``mission_port``."""

    def __init__(self, vehicle_side_port: int, mission_port: int, loss: float, duplicate: float, seed: int):
        super().__init__(daemon=True, name="lossy-relay")
        self.vehicle_sock = bind_udp("127.0.0.1", vehicle_side_port, "fault relay, vehicle side")
        self.mission_sock = bind_udp("127.0.0.1", 0, "fault relay, mission side")
        self.mission_addr = ("127.0.0.1", mission_port)
        self.vehicle_addr: tuple[str, int] | None = None
        self.loss, self.duplicate = loss, duplicate
        self.rng = np.random.default_rng([seed, 3])
        self.passed = self.dropped = self.duplicated = 0
        self._halt = threading.Event()

    def run(self) -> None:
        socks = [self.vehicle_sock, self.mission_sock]
        while not self._halt.is_set():
            ready, _, _ = select.select(socks, [], [], 0.1)
            for sock in ready:
                try:
                    data, addr = sock.recvfrom(65535)
                except (BlockingIOError, ConnectionRefusedError):
                    continue
                if sock is self.vehicle_sock:
                    self.vehicle_addr = addr
                    self._pass(self.mission_sock, data, self.mission_addr)
                elif self.vehicle_addr is not None:
                    self._pass(self.vehicle_sock, data, self.vehicle_addr)

    def _pass(self, sock: socket.socket, data: bytes, addr: tuple[str, int]) -> None:
        if self.rng.random() < self.loss:
            self.dropped += 1
            return
        copies = 2 if self.rng.random() < self.duplicate else 1
        self.duplicated += copies - 1
        self.passed += 1
        for _ in range(copies):
            try:
                sock.sendto(data, addr)
            except (ConnectionRefusedError, BlockingIOError):
                pass

    def stop(self) -> None:
        self._halt.set()
        self.join(2.0)
        self.vehicle_sock.close()
        self.mission_sock.close()


@dataclass
class PhaseFault:
    """``KIND@PHASE`` or ``stop-mission@PHASE:SECONDS``: acts once, at the first status in PHASE."""

    kind: str
    phase: str
    seconds: float = 0.0
    fired_at_s: float | None = None  # simulated time of the status that fired it

    @classmethod
    def parse(cls, spec: str) -> "PhaseFault | VehicleFault":
        kind, _, rest = spec.partition("@")
        phase, _, seconds = rest.partition(":")
        if not (kind in FAULT_KINDS or kind.startswith("fail-")) or not phase:
            raise ValueError(f"--fault {spec!r}: expected KIND@PHASE with KIND one of {', '.join(FAULT_KINDS)}")
        if phase.startswith("gap"):
            phase = f"gap{_gap_m(spec, phase):g}"
        elif phase not in FAULT_PHASES:  # a misspelt phase would never fire: the run would prove nothing
            raise ValueError(f"--fault {spec!r}: no mission phase {phase!r}; one of {', '.join(FAULT_PHASES)}, "
                             "or gapM (the pad M metres from the wall)")
        if kind.startswith("fail-"):
            return VehicleFault.parse(spec, kind, phase, seconds)
        try:
            duration = float(seconds) if seconds else (3.0 if kind == "stop-mission" else 0.0)
        except ValueError:
            raise ValueError(f"--fault {spec!r}: {seconds!r} is not a number of seconds") from None
        return cls(kind, phase, duration)

    def maybe_fire(self, phase: str, time_s: float, procs: dict[str, subprocess.Popen]) -> bool:
        """Act on the first status in PHASE from a live target.  A status still in flight from a
        process an earlier fault killed (its restart pending) does not use the fault up."""
        target = procs["sim" if self.kind == "kill-sim" else "mission"]
        if self.fired_at_s is not None or phase != self.phase or target.poll() is not None:
            return False
        self.fired_at_s = time_s
        if self.kind == "stop-mission":
            os.kill(target.pid, signal.SIGSTOP)
            threading.Timer(self.seconds, _resume, (target,)).start()
        else:
            os.kill(target.pid, signal.SIGKILL)
            target.wait()  # reaped now: from here on poll() says it is dead, for the next fault too
        return True


@dataclass
class VehicleFault:
    """``fail-UNIT-TYPE@PHASE[:INSTANCE]`` (PX4's ``failure UNIT -i INSTANCE TYPE``): injected once, at the
    first status in PHASE, by :attr:`sender` (the run's ground-station link)."""

    kind: str
    phase: str
    unit: int
    failure_type: int
    instance: int = 0
    sender: "FailureSender | None" = None
    fired_at_s: float | None = None

    @classmethod
    def parse(cls, spec: str, kind: str, phase: str, instance: str) -> "VehicleFault":
        unit, _, failure_type = kind.removeprefix("fail-").rpartition("-")
        if unit not in FAILURE_UNITS or failure_type not in FAILURE_TYPES:
            raise ValueError(f"--fault {spec!r}: expected fail-UNIT-TYPE with UNIT one of {', '.join(FAILURE_UNITS)} "
                             f"and TYPE one of {', '.join(FAILURE_TYPES)}")
        if instance and not instance.isdigit():
            raise ValueError(f"--fault {spec!r}: instance {instance!r} is not a number")
        return cls(kind, phase, FAILURE_UNITS[unit], FAILURE_TYPES[failure_type], int(instance or 0))

    def maybe_fire(self, phase: str, time_s: float, procs: dict[str, subprocess.Popen]) -> bool:
        if self.fired_at_s is not None or phase != self.phase or self.sender is None:
            return False
        self.fired_at_s = time_s
        self.sender.inject(self.unit, self.failure_type, self.instance)
        return True


class FailureSender:
    """A ground station on the autopilot's GCS link: SYS_FAILURE_EN 1, then MAV_CMD_INJECT_FAILURE (fire and
    forget on loopback; the autopilot's STATUSTEXT and the mission's log say what it did)."""

    def __init__(self, autopilot_port: int, signing_key: bytes | None):
        self.sock = bind_udp("127.0.0.1", 0, "failure injection")
        self.addr = ("127.0.0.1", autopilot_port)
        self.mav = mavlink.MAVLink(None, srcSystem=GCS_SYSID, srcComponent=GCS_COMPID)
        self.signing_key = signing_key

    def inject(self, unit: int, failure_type: int, instance: int) -> None:
        if self.signing_key is not None:  # timestamps from now: past the ground station's, on the same stream
            enable_signing(self.mav, self.signing_key)
        enabled = struct.unpack("<f", struct.pack("<i", 1))[0]  # an INT32 parameter travels bytewise
        for msg in (self.mav.param_set_encode(AUTOPILOT_SYSID, AUTOPILOT_COMPID, b"SYS_FAILURE_EN", enabled,
                                              mavlink.MAV_PARAM_TYPE_INT32),
                    self.mav.command_long_encode(AUTOPILOT_SYSID, AUTOPILOT_COMPID, mavlink.MAV_CMD_INJECT_FAILURE,
                                                 0, unit, failure_type, instance, 0, 0, 0, 0)):
            self.sock.sendto(msg.pack(self.mav), self.addr)

    def close(self) -> None:
        self.sock.close()


def gap_alarms_m(faults: list["PhaseFault | VehicleFault"]) -> list[float]:
    """The pad gaps the world must ask at (``--pad-gap-alarm``), one each."""
    return sorted({float(f.phase[3:]) for f in faults if f.phase.startswith("gap")})


def _gap_m(spec: str, phase: str) -> float:
    try:
        gap_m = float(phase[3:])
    except ValueError:
        raise ValueError(f"--fault {spec!r}: {phase[3:]!r} is not a gap in metres") from None
    if not 0.0 < gap_m < 1.0:
        raise ValueError(f"--fault {spec!r}: the gap must be within 0..1 m")
    return gap_m


def _resume(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.kill(proc.pid, signal.SIGCONT)


def hostile_datagrams(rng: np.random.Generator, count: int) -> Iterator[bytes]:
    """Garbage, torn and bit-flipped frames, and well-formed dangerous commands from a foreign system,
    unsigned or with a forged signature, some claiming to be the autopilot or the mission computer."""
    packers = []
    for sysid, compid in ((FOREIGN_SYSID, 190), (1, 1), (1, 191), (255, 190)):
        for signed in (False, True):
            mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
            if signed:  # a key nobody else has, and a timestamp far in the future
                enable_signing(mav, bytes(rng.integers(0, 256, 32, dtype=np.uint8)))
                mav.signing.timestamp += 10**12
            packers.append(mav)
    builders: list[Callable[[mavlink.MAVLink], mavlink.MAVLink_message]] = [
        lambda m: m.command_long_encode(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, FORCE_ARM_MAGIC, 0, 0, 0, 0, 0),
        lambda m: m.command_long_encode(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0),
        lambda m: m.command_long_encode(1, 1, mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0),
        lambda m: m.command_long_encode(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 129, 4, 6, 0, 0, 0, 0),
        lambda m: m.command_long_encode(1, 191, mavlink.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0),
        lambda m: m.param_set_encode(1, 1, b"MPC_XY_P", 50.0, mavlink.MAV_PARAM_TYPE_REAL32),
        lambda m: m.mission_count_encode(1, 191, 3, 0),
        lambda m: m.mission_clear_all_encode(1, 1, 0),
        lambda m: m.set_position_target_local_ned_encode(0, 1, 1, 1, 0x09F8, 5.0, 5.0, -3.0, 0, 0, 0, 0, 0, 0, 0, 0),
        lambda m: m.heartbeat_encode(2, 12, 0, 0, 3),
        lambda m: m.system_time_encode(0, 4_000_000_000),
        lambda m: m.command_ack_encode(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 1, 191),
    ]
    for _ in range(count):
        roll = rng.random()
        if roll < 0.1:
            yield bytes(rng.integers(0, 256, int(rng.integers(1, 280)), dtype=np.uint8))
            continue
        mav = packers[int(rng.integers(len(packers)))]
        frame = bytearray(builders[int(rng.integers(len(builders)))](mav).pack(mav))
        if roll < 0.2:
            frame = frame[:int(rng.integers(1, len(frame)))]  # torn
        elif roll < 0.3:
            frame[int(rng.integers(len(frame)))] ^= 1 << int(rng.integers(8))  # bit flip
        yield bytes(frame)


class Flood(threading.Thread):
    """Sends ``count`` hostile datagrams to each port, spread over ``duration_s``."""

    def __init__(self, ports: list[int], count: int, duration_s: float, seed: int, pool_size: int = 4000):
        super().__init__(daemon=True, name="hostile-flood")
        self.ports, self.count, self.duration_s = ports, count, duration_s
        self.pool = list(hostile_datagrams(np.random.default_rng([seed, 4]), min(pool_size, count)))
        self.sent = 0
        self._halt = threading.Event()

    def run(self) -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            start = time.monotonic()
            batch = 200
            for k in range(0, self.count, batch):
                if self._halt.is_set():
                    return
                for i in range(k, min(k + batch, self.count)):
                    data = self.pool[i % len(self.pool)]
                    for port in self.ports:
                        try:
                            sock.sendto(data, ("127.0.0.1", port))
                            self.sent += 1
                        except OSError:
                            pass
                ahead = start + self.duration_s * (k + batch) / self.count - time.monotonic()
                if ahead > 0:
                    self._halt.wait(ahead)

    def stop(self) -> None:
        self._halt.set()
        self.join(2.0)
