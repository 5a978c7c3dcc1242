"""A run's zenoh traffic, recorded: ``bus.jsonl`` in the run folder (a bag of the world bus).

Every sample under the vehicle's namespace (mission status, estimates, wall
models, dot states, paint marks), one JSON line each, in arrival order:
``{"key": ..., "value": ...}``.  The run's report and replay read the
mission's history from it; the payloads carry their own simulated times.
"""
from __future__ import annotations

import json
import threading
from pathlib import Path

import zenoh

from dotpaint import bus
from dotpaint.records import RecordFile


class BusRecording:
    def __init__(self, session: zenoh.Session, vehicle: str, path: Path):
        self._file = RecordFile(path)  # a full disk stops the recording, not the run
        self._lock = threading.Lock()  # zenoh calls back from its own threads
        self._subscriber = session.declare_subscriber(f"{bus.namespace(vehicle)}/**", self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        line = json.dumps({"key": str(sample.key_expr), "value": json.loads(sample.payload.to_string())})
        with self._lock:
            self._file.write(line + "\n")

    def close(self) -> None:
        self._subscriber.undeclare()
        with self._lock:
            self._file.close()


def read_recording(path: Path) -> list[tuple[str, dict]]:
    """(key, value) of every recorded sample, in order."""
    with open(path, encoding="utf-8") as f:
        return [(r["key"], r["value"]) for r in map(json.loads, f) if r]
