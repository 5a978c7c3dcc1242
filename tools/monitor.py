"""``dotpaint monitor``: a live terminal dashboard of one vehicle's mission, from zenoh.

Joins late without missing anything: first queries the mission computer's
state (``NS/mission/state``), then follows the status, estimate, wall model
and dot puts.  On a terminal the dashboard is redrawn in place (dots painted
with a bar, phase, sortie, battery, the estimate, the last dots); piped or
with ``--plain`` it prints one line per change instead.  Ends when the
mission completes or fails (exit 0 / 1), or on Ctrl-C.
"""
from __future__ import annotations

import argparse
import sys
import threading
import time
from dataclasses import dataclass, field

import zenoh

from dotpaint import bus

REDRAW_S = 0.2
BAR_WIDTH = 40


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="dotpaint monitor", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--instance", type=int, default=0, help="vehicle instance (zenoh port and namespace)")
    p.add_argument("--once", action="store_true", help="print the current state and exit")
    p.add_argument("--plain", action="store_true", help="one line per change, never redraw (as when piped)")
    return p.parse_args(argv)


@dataclass
class Board:
    """What the dashboard shows, updated from zenoh callbacks (their own threads)."""

    status: bus.MissionStatus
    estimate: bus.WallEstimate | None = None
    wall_model: bus.WallModel | None = None
    recent: list[str] = field(default_factory=list)  # the last painted dots, newest last
    lock: threading.Lock = field(default_factory=threading.Lock)

    def painted(self, dot: bus.DotState) -> None:
        with self.lock:
            self.recent = (self.recent + [f"dot {dot.index} ({dot.kind}) painted at {dot.contact_time_s:.1f} s, "
                                          f"sortie {dot.sortie}"])[-5:]


def describe(board: Board) -> str:
    """One line: the state now."""
    s, e = board.status, board.estimate
    est = "" if e is None else f" delta=({e.delta_x_m:+.3f}, {e.delta_y_m:+.3f}) m gamma={e.gamma_deg:+.2f} deg"
    battery = "" if s.battery_fraction is None else f" battery {100 * s.battery_fraction:.0f} %"
    return f"{s.phase}: {s.dots_painted}/{s.dots_planned} dots at {s.time_s:.1f} s, sortie {s.sortie}{battery}{est}"


def dashboard(board: Board, vehicle: str) -> list[str]:
    s, e, m = board.status, board.estimate, board.wall_model
    done = s.dots_painted / s.dots_planned if s.dots_planned else 0.0
    bar = "#" * int(round(done * BAR_WIDTH)) + "." * (BAR_WIDTH - int(round(done * BAR_WIDTH)))
    battery = "unknown" if s.battery_fraction is None else f"{100 * s.battery_fraction:5.1f} %"
    lines = [f"dotpaint {vehicle}   simulated time {s.time_s:8.1f} s",
             f"phase    {s.phase:<16} sortie {s.sortie}   current dot {'-' if s.current_dot is None else s.current_dot}",
             f"dots     [{bar}] {s.dots_painted}/{s.dots_planned}",
             f"battery  {battery}",
             "estimate " + ("none yet" if e is None else
                            f"delta = ({e.delta_x_m:+.3f}, {e.delta_y_m:+.3f}) m, gamma = {e.gamma_deg:+.2f} deg "
                            f"from {e.contacts_used} contacts"),
             "wall     " + ("flat (no segment model)" if m is None else
                            f"{len(m.segments)} segment(s): " + ", ".join(f"{g.angle_deg:+.1f}°" for g in m.segments)),
             f"message  {s.message}"]
    return lines + board.recent


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    mission_port, _ = bus.zenoh_ports(args.instance)
    vehicle = f"v{args.instance}"
    done = threading.Event()
    changed = threading.Event()
    live = sys.stdout.isatty() and not args.plain
    with zenoh.open(bus.loopback_config(connect_ports=[mission_port])) as session:
        replies = bus.query_json(session, bus.mission_state_key(vehicle))
        if not replies:
            print(f"dotpaint monitor: no mission computer answers on tcp/127.0.0.1:{mission_port}", file=sys.stderr)
            return 2
        snapshot = bus.from_dict(bus.MissionSnapshot, replies[0])
        board = Board(snapshot.status, snapshot.estimate, snapshot.wall_model)
        if args.once:
            print(describe(board), flush=True)
            return 0

        def on_status(sample: zenoh.Sample) -> None:
            with board.lock:
                board.status = bus.decode(bus.MissionStatus, sample.payload.to_string())
            if board.status.final:
                done.set()
            changed.set()

        def on_estimate(sample: zenoh.Sample) -> None:
            with board.lock:
                board.estimate = bus.decode(bus.WallEstimate, sample.payload.to_string())
            changed.set()

        def on_wall_model(sample: zenoh.Sample) -> None:
            with board.lock:
                board.wall_model = bus.decode(bus.WallModel, sample.payload.to_string())
            changed.set()

        def on_dot(sample: zenoh.Sample) -> None:
            dot = bus.decode(bus.DotState, sample.payload.to_string())
            if dot.painted:
                board.painted(dot)
                changed.set()

        session.declare_subscriber(bus.status_key(vehicle), on_status)
        session.declare_subscriber(bus.estimate_key(vehicle), on_estimate)
        session.declare_subscriber(bus.wall_model_key(vehicle), on_wall_model)
        session.declare_subscriber(f"{bus.namespace(vehicle)}/mission/dot/*", on_dot)
        drawn = 0
        last_line = ""
        try:
            while True:
                finished = done.is_set()
                changed.wait(REDRAW_S)
                changed.clear()
                with board.lock:
                    lines = dashboard(board, vehicle) if live else [describe(board)]
                if live:  # back to the dashboard's first line, then each line cleared and written
                    sys.stdout.write((f"\x1b[{drawn}F" if drawn else "") + "".join(f"\x1b[2K{line}\n" for line in lines))
                    drawn = len(lines)
                elif lines[0] != last_line:
                    sys.stdout.write(lines[0] + "\n")
                    last_line = lines[0]
                sys.stdout.flush()
                if finished:
                    break
                time.sleep(REDRAW_S if live else 0.0)
        except KeyboardInterrupt:
            return 130
    return 0 if board.status.phase == bus.MissionPhase.COMPLETE else 1


if __name__ == "__main__":
    sys.exit(main())
