"""Vehicle instances (hence ports) handed out per host, for runs started by any process.

Two runs on one host must never share a port; two hosts may use the same
numbers.  An instance is held by an exclusive ``flock`` on a file under the
host's temporary folder, which names the holder's pid: the lock goes with
the process that holds it (a killed worker frees its instances at once),
and an instance whose ports something else has bound (a ``dotpaint run``
started by hand) is skipped.
"""
from __future__ import annotations

import contextlib
import fcntl
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from dotpaint.mavlink_udp import PortInUse
from dotpaint.ports import check_free, instance_ports

LOCK_DIR = Path(tempfile.gettempdir()) / "dotpaint-instances"


class NoFreeInstance(RuntimeError):
    pass


@contextlib.contextmanager
def allocate_instance(first: int, count: int) -> Iterator[int]:
    """The first instance in ``first .. first+count-1`` that no process of this host holds and
    whose ports are free; held until the block ends."""
    LOCK_DIR.mkdir(exist_ok=True)
    for instance in range(first, first + count):
        fd = os.open(LOCK_DIR / f"{instance}.lock", os.O_CREAT | os.O_RDWR, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            continue
        _name_holder(fd, f"{os.getpid()}\n")  # at once: a killed holder's pid may still be there
        try:
            check_free(list(instance_ports(instance).values()), instance)
        except PortInUse:
            _release(fd)
            continue
        try:
            yield instance
        finally:
            _release(fd)
        return
    raise NoFreeInstance(f"no free vehicle instance in {first}..{first + count - 1} on this host")


def _name_holder(fd: int, text: str) -> None:
    os.ftruncate(fd, 0)
    os.pwrite(fd, text.encode(), 0)


def _release(fd: int) -> None:
    """Empty the file, then close it (closing the last descriptor releases the lock): a file that is locked
    and names a pid names its holder."""
    os.ftruncate(fd, 0)
    os.close(fd)
