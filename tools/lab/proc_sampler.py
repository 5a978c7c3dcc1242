"""CPU time and peak memory of a process tree, sampled from Linux ``/proc``.

The benchmark's view of a ``dotpaint run``: the parent and every process it
started (found by parentage, never by name), each named by its role from its
own command line.  Sampled every ``period_s``; a process's last sample is kept
after it exits, so at most one period of CPU at its very end is missed.
"""
from __future__ import annotations

import os
import threading
from dataclasses import dataclass

CLOCK_TICKS_PER_S = os.sysconf("SC_CLK_TCK")
ROLES = {"sim_bridge": "sim", "mission": "mission", "tools.gcs": "gcs", "tools.run": "run"}


@dataclass
class ProcessUsage:
    pid: int
    role: str
    cpu_s: float = 0.0
    peak_rss_mb: float = 0.0


def _read(path: str) -> str | None:
    try:
        with open(path) as f:
            return f.read()
    except OSError:
        return None  # the process is gone


def role_of(pid: int) -> str:
    """The role of one of ``dotpaint run``'s processes: the module it runs (``python -m MODULE``)."""
    argv = (_read(f"/proc/{pid}/cmdline") or "").split("\0")
    module = argv[argv.index("-m") + 1] if "-m" in argv[:-1] else os.path.basename(argv[0])
    return ROLES.get(module, module)


def children_of(pid: int) -> list[int]:
    text = _read(f"/proc/{pid}/task/{pid}/children")
    return [int(c) for c in text.split()] if text else []


class TreeSampler:
    """Samples a process and its descendants in a thread until :meth:`stop`."""

    def __init__(self, root_pid: int, period_s: float = 0.05):
        self.root_pid = root_pid
        self.period_s = period_s
        self.usage: dict[int, ProcessUsage] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)

    def start(self) -> "TreeSampler":
        self._thread.start()
        return self

    def stop(self) -> dict[str, ProcessUsage]:
        """Stop sampling; usage summed per role (a restarted mission computer counts once)."""
        self._stop.set()
        self._thread.join()
        per_role: dict[str, ProcessUsage] = {}
        for u in self.usage.values():
            total = per_role.setdefault(u.role, ProcessUsage(u.pid, u.role))
            total.cpu_s += u.cpu_s
            total.peak_rss_mb = max(total.peak_rss_mb, u.peak_rss_mb)
        return per_role

    def _loop(self) -> None:
        while not self._stop.is_set():
            self.sample()
            self._stop.wait(self.period_s)

    def sample(self) -> None:
        pending = [self.root_pid]
        while pending:
            pid = pending.pop()
            stat, status = _read(f"/proc/{pid}/stat"), _read(f"/proc/{pid}/status")
            if stat is None or status is None:
                continue
            fields = stat.rsplit(")", 1)[1].split()  # after "pid (comm)": state is field 3
            usage = self.usage.setdefault(pid, ProcessUsage(pid, ""))
            # read again each time: a child seen between fork and exec still shows its parent's command,
            # and an exited one (a zombie) none at all (role "": the last one is kept)
            usage.role = role_of(pid) or usage.role
            usage.cpu_s = (int(fields[11]) + int(fields[12])) / CLOCK_TICKS_PER_S  # utime + stime
            for line in status.splitlines():
                if line.startswith("VmHWM:"):
                    usage.peak_rss_mb = int(line.split()[1]) / 1024.0
            pending.extend(children_of(pid))
