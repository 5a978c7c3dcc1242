"""Zenoh key expressions, payload schemas and the loopback session config.

Key expressions (``NS`` is ``dotpaint/<vehicle>``, vehicle ``v0`` by default):

=================================  ==========  =================================
key                                kind        payload
=================================  ==========  =================================
``NS/mission/dot/<index>``         put         :class:`DotState`
``NS/mission/estimate``            put         :class:`WallEstimate`
``NS/mission/status``              put         :class:`MissionStatus`
``NS/mission/wall_model``          put         :class:`WallModel`
``NS/mission/state``               queryable   :class:`MissionSnapshot`
``NS/sim/paint/<mark>``            put         :class:`PaintMark`
``NS/sim/paint``                   queryable   list of :class:`PaintMark`
=================================  ==========  =================================

Payloads are UTF-8 JSON of the dataclasses' fields.  Sessions are peers with
multicast and gossip scouting off, listening or connecting on explicit
127.0.0.1 TCP endpoints only.
"""
from __future__ import annotations

import enum
import json
from dataclasses import asdict, dataclass, field, fields
from typing import Any, TypeVar

import zenoh

T = TypeVar("T")


def namespace(vehicle: str = "v0") -> str:
    return f"dotpaint/{vehicle}"


def dot_key(vehicle: str, index: int) -> str:
    return f"{namespace(vehicle)}/mission/dot/{index}"


def estimate_key(vehicle: str) -> str:
    return f"{namespace(vehicle)}/mission/estimate"


def status_key(vehicle: str) -> str:
    return f"{namespace(vehicle)}/mission/status"


def wall_model_key(vehicle: str) -> str:
    return f"{namespace(vehicle)}/mission/wall_model"


def mission_state_key(vehicle: str) -> str:
    return f"{namespace(vehicle)}/mission/state"


def paint_mark_key(vehicle: str, mark: int) -> str:
    return f"{namespace(vehicle)}/sim/paint/{mark}"


def paint_all_key(vehicle: str) -> str:
    return f"{namespace(vehicle)}/sim/paint"


def pad_gap_key(vehicle: str) -> str:
    """The world asks here (a query, payload: the gap in metres) when the pad first comes that near a wall; the
    world waits for the answer, so a fault fired then acts at that gap exactly (``dotpaint run --fault X@gapM``)."""
    return f"{namespace(vehicle)}/sim/pad_gap"


@dataclass
class DotState:
    """One planned dot as the mission computer knows it."""

    index: int
    kind: str  # "registration" or "drawing"
    ref_w: list[float]  # desired position in the wall frame R_w (m)
    target_rho: list[float]  # current planned contact target in R_rho (m)
    painted: bool = False
    contact_rho: list[float] | None = None  # localisation at contact, R_rho (m)
    contact_time_s: float | None = None  # simulated/vehicle time of contact
    contact_psi_rad: float | None = None  # the drone's yaw in R_rho then (counter-clockwise)
    sortie: int = 0


@dataclass
class WallEstimate:
    """Current estimate of the placement error (delta, gamma)."""

    delta_x_m: float
    delta_y_m: float
    gamma_deg: float
    contacts_used: int
    time_s: float


@dataclass
class WallSegmentModel:
    """One estimated flat segment of the wall surface, in R_w (x-y plane, m)."""

    start_w: list[float]  # left end (smaller x_w)
    end_w: list[float]
    angle_deg: float  # as dotpaint.wall: 0 = parallel to x_w, same sense as gamma
    contacts: int


@dataclass
class WallModel:
    """The mission computer's model of the wall (the paper's Figure 16), left to right."""

    segments: list[WallSegmentModel]
    contacts_used: int
    time_s: float


class MissionPhase(enum.StrEnum):
    """What the mission computer is doing (:attr:`MissionStatus.phase`; on the wire, its value)."""

    WAIT_DRAWING = "waiting_drawing"
    READY = "ready"
    CONFIGURE = "configure"
    ARM = "arming"
    TAKEOFF = "takeoff"
    OFFBOARD = "offboard"
    GOTO = "painting"
    APPROACH = "approach"
    RETREAT = "retreat"
    DEPART = "departing"  # backing off to the waiting points' distance before going home
    SORTIE_END = "battery_return"  # going home for a fresh pack
    SWAP = "battery_swap"  # on the pad, waiting for the crew
    RETURN = "returning"
    COMPLETE = "complete"
    FAILED = "failed"
    VEHICLE_LOST = "vehicle_lost"  # disarmed while the mission flew it (the autopilot cut its motors): the run ends
    STORAGE_FAILED = "storage_failed"  # the journal could not be written: painting stopped, the vehicle brought home


FINAL_PHASES = (MissionPhase.COMPLETE, MissionPhase.FAILED, MissionPhase.VEHICLE_LOST, MissionPhase.STORAGE_FAILED)


@dataclass
class MissionStatus:
    phase: MissionPhase
    dots_planned: int
    dots_painted: int
    current_dot: int | None
    time_s: float
    message: str = ""
    sortie: int = 0  # take-offs so far (battery sorties)
    battery_fraction: float | None = None  # the autopilot's BATTERY_STATUS, once one arrived

    def __post_init__(self):
        self.phase = MissionPhase(self.phase)  # from JSON: its value

    @property
    def final(self) -> bool:
        return self.phase in FINAL_PHASES


@dataclass
class MissionSnapshot:
    """Everything a late joiner needs."""

    status: MissionStatus
    estimate: WallEstimate | None
    dots: list[DotState] = field(default_factory=list)
    wall_model: WallModel | None = None


@dataclass
class PaintMark:
    """Ground truth: where paint really landed (simulator only)."""

    mark: int
    pos_w: list[float]
    time_s: float
    surface: str
    drone_rho: list[float] | None = None  # true centre of gravity in the odometry frame of that sortie


def encode(obj: Any) -> str:
    return json.dumps(asdict(obj))


def decode(cls: type[T], text: str | bytes) -> T:
    data = json.loads(text)
    return from_dict(cls, data)


def from_dict(cls: type[T], data: dict) -> T:
    if cls is MissionSnapshot:
        return MissionSnapshot(  # type: ignore[return-value]
            status=MissionStatus(**data["status"]),
            estimate=WallEstimate(**data["estimate"]) if data.get("estimate") else None,
            dots=[DotState(**d) for d in data.get("dots", [])],
            wall_model=from_dict(WallModel, data["wall_model"]) if data.get("wall_model") else None,
        )
    if cls is WallModel:
        return WallModel([WallSegmentModel(**s) for s in data["segments"]], data["contacts_used"],  # type: ignore[return-value]
                         data["time_s"])
    names = {f.name for f in fields(cls)}  # type: ignore[arg-type]
    return cls(**{k: v for k, v in data.items() if k in names})


def loopback_config(listen_port: int | None = None, connect_ports: list[int] | None = None) -> zenoh.Config:
    """A peer config reaching nothing but the given 127.0.0.1 endpoints."""
    config = zenoh.Config()
    config.insert_json5("mode", '"peer"')
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("scouting/gossip/enabled", "false")
    listen = [f"tcp/127.0.0.1:{listen_port}"] if listen_port else []
    connect = [f"tcp/127.0.0.1:{p}" for p in connect_ports or []]
    config.insert_json5("listen/endpoints", json.dumps(listen))
    config.insert_json5("connect/endpoints", json.dumps(connect))
    # A peer that restarts (a mission computer resumed from its journal) is found again within 0.2 s.
    config.insert_json5("connect/retry", "{period_init_ms: 50, period_max_ms: 200, period_increase_factor: 1.5}")
    return config


def query_json(session: zenoh.Session, key: str, timeout_s: float = 2.0) -> list[Any]:
    """All JSON replies to a get on ``key``."""
    replies = []
    for reply in session.get(key, timeout=timeout_s):
        if reply.ok is not None:
            replies.append(json.loads(reply.ok.payload.to_string()))
    return replies


MISSION_ZENOH_PORT = 7447
SIM_ZENOH_PORT = 7448


def zenoh_ports(instance: int) -> tuple[int, int]:
    """(mission, sim) zenoh listen ports of vehicle instance ``instance``."""
    return MISSION_ZENOH_PORT + 10 * instance, SIM_ZENOH_PORT + 10 * instance
