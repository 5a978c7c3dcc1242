"""Dot state, estimate and status on zenoh, plus the late-joiner queryable.

The queryable answers on zenoh's own thread while the painter goes on changing its ``DotState`` objects
field by field: what is published is therefore kept as a copy taken at the moment of publishing (under a
lock), never as the painter's live object, so a late joiner reads each dot as it was last sent, whole."""
from __future__ import annotations

import copy
import json
import threading
import time
from dataclasses import asdict
from typing import Protocol

import zenoh

from dotpaint import bus


class Publishing(Protocol):
    """What the painter publishes, and nothing of how: zenoh (:class:`StatePublisher`), or a test's record."""

    def dot(self, state: bus.DotState) -> None: ...
    def wall_estimate(self, estimate: bus.WallEstimate) -> None: ...
    def wall(self, model: bus.WallModel) -> None: ...
    def mission_status(self, status: bus.MissionStatus) -> None: ...


class StatePublisher:
    def __init__(self, session: zenoh.Session, vehicle: str):
        self.session = session
        self.vehicle = vehicle
        self._lock = threading.Lock()
        self._dots: dict[int, bus.DotState] = {}
        self._estimate: bus.WallEstimate | None = None
        self._wall_model: bus.WallModel | None = None
        self._status = bus.MissionStatus(bus.MissionPhase.WAIT_DRAWING, 0, 0, None, 0.0)
        self._queryable = session.declare_queryable(bus.mission_state_key(vehicle), self._on_query)
        self._status_publisher = session.declare_publisher(bus.status_key(vehicle))

    def wait_for_listener(self, timeout_s: float) -> bool:
        """Until someone subscribes to the status (``dotpaint run`` must see every phase), at most ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while not self._status_publisher.matching_status.matching:
            if time.monotonic() > deadline:
                return False
            time.sleep(0.01)
        return True

    def dot(self, state: bus.DotState) -> None:
        sent = copy.deepcopy(state)
        with self._lock:
            self._dots[sent.index] = sent
        self.session.put(bus.dot_key(self.vehicle, sent.index), bus.encode(sent))

    def wall_estimate(self, estimate: bus.WallEstimate) -> None:
        sent = copy.deepcopy(estimate)
        with self._lock:
            self._estimate = sent
        self.session.put(bus.estimate_key(self.vehicle), bus.encode(sent))

    def wall(self, model: bus.WallModel) -> None:
        sent = copy.deepcopy(model)
        with self._lock:
            self._wall_model = sent
        self.session.put(bus.wall_model_key(self.vehicle), bus.encode(sent))

    def mission_status(self, status: bus.MissionStatus) -> None:
        sent = copy.deepcopy(status)
        with self._lock:
            self._status = sent
        self._status_publisher.put(bus.encode(sent))

    def snapshot(self) -> bus.MissionSnapshot:
        """Everything last published, as sent: the late joiner's answer."""
        with self._lock:
            return bus.MissionSnapshot(self._status, self._estimate, [self._dots[i] for i in sorted(self._dots)],
                                       self._wall_model)

    def _on_query(self, query: zenoh.Query) -> None:
        query.reply(bus.mission_state_key(self.vehicle), json.dumps(asdict(self.snapshot())))
