"""Dot state, estimate and status on zenoh, plus the late-joiner queryable."""
from __future__ import annotations

import json
import time
from dataclasses import asdict

import zenoh

from dotpaint import bus


class StatePublisher:
    def __init__(self, session: zenoh.Session, vehicle: str):
        self.session = session
        self.vehicle = vehicle
        self.dots: dict[int, bus.DotState] = {}
        self.estimate: bus.WallEstimate | None = None
        self.wall_model: bus.WallModel | None = None
        self.status = bus.MissionStatus(bus.MissionPhase.WAIT_DRAWING, 0, 0, None, 0.0)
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
        self.dots[state.index] = state
        self.session.put(bus.dot_key(self.vehicle, state.index), bus.encode(state))

    def wall_estimate(self, estimate: bus.WallEstimate) -> None:
        self.estimate = estimate
        self.session.put(bus.estimate_key(self.vehicle), bus.encode(estimate))

    def wall(self, model: bus.WallModel) -> None:
        self.wall_model = model
        self.session.put(bus.wall_model_key(self.vehicle), bus.encode(model))

    def mission_status(self, status: bus.MissionStatus) -> None:
        self.status = status
        self._status_publisher.put(bus.encode(status))

    def snapshot(self) -> bus.MissionSnapshot:
        return bus.MissionSnapshot(self.status, self.estimate, [self.dots[i] for i in sorted(self.dots)],
                                   self.wall_model)

    def _on_query(self, query: zenoh.Query) -> None:
        query.reply(bus.mission_state_key(self.vehicle), json.dumps(asdict(self.snapshot())))
