"""Durable mission state: a JSON-lines journal, one line per change, fsync'd.

Lines: ``{"type": "plan", "dots": [...], "item_seqs": [...]}`` once, then
``{"type": "dot", ...DotState}`` whenever a dot is painted and
``{"type": "sortie", "sortie": n}`` at each take-off.  A mission computer
restarted on the same journal resumes at the first unpainted dot and
re-feeds the recorded contacts to its estimator in their order, so the
estimate is the one it had.  A line is written before the frame that
produced it is answered; in lockstep the vehicle does not move on until
then, so a kill loses nothing that happened.
"""
from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

from dotpaint import bus


@dataclass
class JournalState:
    dots: list[bus.DotState]
    item_seqs: list[int | None]
    painted_order: list[int] = field(default_factory=list)  # dot indices in the order painted
    sortie: int = 0


class Journal:
    def __init__(self, path: Path):
        self.path = path
        self._file = None

    def load(self) -> JournalState | None:
        """The state recorded so far; None if there is no journal yet.  Raises on a corrupt line.

        A last line without its newline was cut by a kill mid-write: it never
        happened, and it is cut off the file so that the next line starts clean.
        """
        if not self.path.exists():
            return None
        state = None
        good_bytes = 0
        with open(self.path, "rb") as f:
            for line_no, raw in enumerate(f, start=1):
                if not raw.endswith(b"\n"):
                    break  # torn: truncated below
                good_bytes += len(raw)
                line = raw.decode("utf-8", errors="replace")
                if not line.strip():
                    continue
                try:
                    record = json.loads(line)
                except json.JSONDecodeError as exc:
                    raise ValueError(f"{self.path}:{line_no}: corrupt journal line: {exc}") from None
                state = self._apply(state, record, line_no)
        if good_bytes < self.path.stat().st_size:
            with open(self.path, "r+b") as f:
                f.truncate(good_bytes)
                os.fsync(f.fileno())
        return state

    def _apply(self, state: JournalState | None, record: dict, line_no: int) -> JournalState:
        kind = record.get("type")
        if kind == "plan":
            return JournalState([bus.from_dict(bus.DotState, d) for d in record["dots"]], record["item_seqs"])
        if state is None:
            raise ValueError(f"{self.path}:{line_no}: '{kind}' record before the plan")
        if kind == "dot":
            dot = bus.from_dict(bus.DotState, {k: v for k, v in record.items() if k != "type"})
            state.dots[dot.index] = dot
            if dot.painted and dot.index not in state.painted_order:
                state.painted_order.append(dot.index)
        elif kind == "sortie":
            state.sortie = int(record["sortie"])
        else:
            raise ValueError(f"{self.path}:{line_no}: unknown journal record type {kind!r}")
        return state

    def write_plan(self, dots: list[bus.DotState], item_seqs: list[int | None]) -> None:
        self._write({"type": "plan", "dots": [asdict(d) for d in dots], "item_seqs": item_seqs})

    def write_dot(self, dot: bus.DotState) -> None:
        self._write({"type": "dot", **asdict(dot)})

    def write_sortie(self, sortie: int) -> None:
        self._write({"type": "sortie", "sortie": sortie})

    def _write(self, record: dict) -> None:
        if self._file is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.path, "a", encoding="utf-8")
        self._file.write(json.dumps(record) + "\n")
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
