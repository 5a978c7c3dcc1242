"""Process lifecycle shared by the long-running commands."""
from __future__ import annotations

import ctypes
import gc
import os
import signal
import sys

# set by a launcher (``dotpaint run``) in its children's environment: its pid, which they die with
LAUNCHER_PID_ENV = "DOTPAINT_LAUNCHER_PID"
_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def stop_on_signals(target) -> None:
    """SIGTERM and SIGINT set ``target.stop``: loops end, sockets and zenoh sessions close.

    Started by a launcher (:data:`LAUNCHER_PID_ENV`), the process also gets SIGTERM when the launcher dies,
    however it dies: a campaign worker killed in a run took ``dotpaint run`` with it, and its simulator and
    mission computer went on idling, orphaned, holding the instance's ports (seen 2 h later)."""
    def stop(_signum, _frame):
        target.stop = True
    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    launcher = os.environ.get(LAUNCHER_PID_ENV)
    if launcher is None or not sys.platform.startswith("linux"):
        return
    die_with_parent()
    if os.getppid() != int(launcher):  # it died before the line above
        target.stop = True


def die_with_parent() -> None:
    """For ``preexec_fn``: the child gets SIGTERM when the process that started it dies, however it dies."""
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)


def freeze_startup_heap() -> None:
    """Put every object made so far (modules, compiled kernels, the MuJoCo model) out of the collector's
    sight, once a process is set up and before its loop: full collections then skip them, and so does the
    interpreter's exit.  Measured here on a simulator (136,000 objects): it took 0.9 s to exit after SIGTERM,
    0.09 s frozen.  What it buys is the exit: the collector's time during a flight did not measurably change
    (its full collections happen during start-up, before the freeze).  Nothing made later is affected."""
    gc.freeze()
