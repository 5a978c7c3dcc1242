"""Record files a full disk stops instead of the process that writes them.

A recording (flight.tlog, flight.csv, bus.jsonl) is worth less than the flight: the first
OSError (no space left, a read-only or failing medium) closes the file, is said once on
stderr, and every later write is dropped, as PX4's logger stops on a full SD card and the
vehicle flies on.  What must not be lost (the journal) is not one of these: its failure ends
the mission (mission/journal.py).
"""
from __future__ import annotations

import sys
from pathlib import Path
from typing import IO


def say(text: str) -> None:
    """One line on stderr, which may itself be a log on the full disk (then the line is lost, not the process)."""
    try:
        print(text, file=sys.stderr, flush=True)
    except OSError:
        pass


class RecordFile:
    def __init__(self, path: Path, binary: bool = False):
        self.path = path
        self._file: IO | None = (open(path, "wb") if binary
                                 else open(path, "w", encoding="utf-8", newline=""))

    def write(self, data) -> None:
        if self._file is None:
            return
        try:
            self._file.write(data)
        except OSError as exc:
            self._fail(exc)

    def close(self) -> None:
        if self._file is not None:
            try:
                self._file.close()
            except OSError as exc:
                self._fail(exc)
            self._file = None

    def _fail(self, exc: OSError) -> None:
        say(f"{self.path}: {exc.strerror or exc}: recording stopped")
        file, self._file = self._file, None
        try:
            if file is not None:
                file.close()
        except OSError:
            pass  # what was buffered cannot be written either
