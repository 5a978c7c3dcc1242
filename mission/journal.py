"""Durable mission state: a JSON-lines journal, one line per change, fsync'd.

Lines: ``{"type": "plan", "dots": [...], "item_seqs": [...]}`` once, then
``{"type": "dot", ...DotState}`` whenever a dot is painted and
``{"type": "sortie", "sortie": n}`` at each take-off.  A mission computer
restarted on the same journal resumes at the first unpainted dot and
re-feeds the recorded contacts to its estimator in their order, so the
estimate is the one it had.  A line is written before the frame that
produced it is answered; in lockstep the vehicle does not move on until
then, so a kill loses nothing that happened.  A write that fails (no space,
read-only, an I/O error), or leaves less than ``RESERVE_BYTES`` on the disk,
is a journal failure: the painter stops painting and brings the vehicle home.
"""
from __future__ import annotations

import errno
import json
import os
import shutil
from dataclasses import asdict, dataclass, field
from pathlib import Path

from dotpaint import bus

RESERVE_BYTES = 64 * 1024  # a journal needs a few hundred bytes a dot; the recordings beside it fill a disk fast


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
        self.failure: OSError | None = None  # why the last write failed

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
        """One line's change; a line that does not fit the journal it is in (a hand-edited or foreign file) is
        refused with the file, line and field: resuming on a guess could paint a dot twice or skip one."""
        where = f"{self.path}:{line_no}"
        if not isinstance(record, dict):
            raise ValueError(f"{where}: a journal line is a JSON object, got {type(record).__name__}")
        kind = record.get("type")
        if kind == "plan":
            if state is not None:
                raise ValueError(f"{where}: a second plan (a journal holds one mission; it would wipe the progress "
                                 "recorded above it)")
            try:
                dots = [bus.from_dict(bus.DotState, d) for d in record["dots"]]
            except (KeyError, TypeError) as exc:
                raise ValueError(f"{where}: plan: bad dot record ({exc})") from None
            for k, dot in enumerate(dots):
                _check_dot(where, dot, len(dots), expected_index=k)
            return JournalState(dots, record.get("item_seqs", [None] * len(dots)))
        if state is None:
            raise ValueError(f"{where}: '{kind}' record before the plan")
        if kind == "dot":
            try:
                dot = bus.from_dict(bus.DotState, {k: v for k, v in record.items() if k != "type"})
            except TypeError as exc:
                raise ValueError(f"{where}: dot: {exc}") from None
            _check_dot(where, dot, len(state.dots))
            state.dots[dot.index] = dot
            if dot.painted and dot.index not in state.painted_order:
                state.painted_order.append(dot.index)
        elif kind == "sortie":
            sortie = record.get("sortie")
            if not isinstance(sortie, int) or isinstance(sortie, bool) or sortie < 0:
                raise ValueError(f"{where}: sortie: expected a count >= 0, got {sortie!r}")
            state.sortie = sortie
        else:
            raise ValueError(f"{self.path}:{line_no}: unknown journal record type {kind!r}")
        return state

    def write_plan(self, dots: list[bus.DotState], item_seqs: list[int | None]) -> bool:
        return self._write({"type": "plan", "dots": [asdict(d) for d in dots], "item_seqs": item_seqs})

    def write_dot(self, dot: bus.DotState) -> bool:
        return self._write({"type": "dot", **asdict(dot)})

    def write_sortie(self, sortie: int) -> bool:
        return self._write({"type": "sortie", "sortie": sortie})

    def _write(self, record: dict) -> bool:
        """False if the line could not be made durable (no space, read-only, I/O error: :attr:`failure`); a
        torn line it may leave is cut by the next :meth:`load`, as a kill's."""
        try:
            if self._file is None:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self._file = open(self.path, "a", encoding="utf-8")
            self._file.write(json.dumps(record) + "\n")
            self._file.flush()
            os.fsync(self._file.fileno())
            if shutil.disk_usage(self.path.parent).free < RESERVE_BYTES:  # this line is safe, the next may not be
                raise OSError(errno.ENOSPC, f"under {RESERVE_BYTES // 1024} KiB left on its disk")
            return True
        except OSError as exc:
            self.failure = exc
            return False

    def close(self) -> None:
        if self._file is not None:
            try:
                self._file.close()
            except OSError:
                pass  # the failure was reported when the write failed


def _check_dot(where: str, dot: bus.DotState, planned: int, expected_index: int | None = None) -> None:
    if not isinstance(dot.index, int) or isinstance(dot.index, bool) or not 0 <= dot.index < planned:
        raise ValueError(f"{where}: index: {dot.index!r} is not a dot of the plan (0..{planned - 1})")
    if expected_index is not None and dot.index != expected_index:
        raise ValueError(f"{where}: index: the plan's dot {expected_index} says {dot.index}")
    if not isinstance(dot.painted, bool):
        raise ValueError(f"{where}: painted: expected true or false, got {dot.painted!r}")
