"""Process lifecycle shared by the long-running commands."""
from __future__ import annotations

import signal


def stop_on_signals(target) -> None:
    """SIGTERM and SIGINT set ``target.stop``: loops end, sockets and zenoh sessions close."""
    def stop(_signum, _frame):
        target.stop = True
    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
