"""Every port of one vehicle instance, and the check that none is taken before anything starts.

Instance N: the PX4 SITL MAVLink plan of :class:`dotpaint.px4.LinkPorts` and the
zenoh ports of :func:`dotpaint.bus.zenoh_ports` (7447/7448 + 10 N).  A port
already bound is refused with its number, what it is for and the instance,
so a second ``dotpaint run`` on the same instance stops at once instead of
talking to the first one's processes.
"""
from __future__ import annotations

import socket
from dataclasses import dataclass

from dotpaint.bus import zenoh_ports
from dotpaint.mavlink_udp import PortInUse
from dotpaint.px4 import LinkPorts


@dataclass(frozen=True)
class Port:
    protocol: str  # "udp" or "tcp"
    number: int
    purpose: str


def instance_ports(instance: int) -> dict[str, Port]:
    """By owner: ``sim`` binds its links and zenoh; ``mission`` its API end and zenoh; ``gcs`` its link."""
    links = LinkPorts.for_instance(instance)
    mission_zenoh, sim_zenoh = zenoh_ports(instance)
    return {
        "sim_gcs": Port("udp", links.gcs_local, "vehicle GCS link"),
        "sim_api": Port("udp", links.api_local, "vehicle API link"),
        "sim_zenoh": Port("tcp", sim_zenoh, "simulator zenoh"),
        "mission_api": Port("udp", links.api_remote, "mission computer MAVLink"),
        "mission_zenoh": Port("tcp", mission_zenoh, "mission computer zenoh"),
        "gcs": Port("udp", links.gcs_remote, "ground station MAVLink"),
    }


def check_free(ports: list[Port], instance: int) -> None:
    """Raise :class:`PortInUse` for the first port that cannot be bound on 127.0.0.1."""
    for port in ports:
        kind = socket.SOCK_DGRAM if port.protocol == "udp" else socket.SOCK_STREAM
        with socket.socket(socket.AF_INET, kind) as sock:
            if port.protocol == "tcp":  # connections in TIME_WAIT do not count; a listener does
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                sock.bind(("127.0.0.1", port.number))
            except OSError:
                raise PortInUse(f"{port.protocol.upper()} 127.0.0.1:{port.number} ({port.purpose} of instance "
                                f"{instance}) is already in use: another dotpaint on --instance {instance}? "
                                "Pick another --instance") from None
