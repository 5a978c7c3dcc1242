"""``dotpaint monitor``: live mission progress from zenoh.

Joins late without missing anything: first queries the mission computer's
state (``NS/mission/state``), then follows dot, estimate and status puts.
"""
from __future__ import annotations

import argparse
import sys
import threading

import zenoh

from dotpaint import bus


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="dotpaint monitor", description=__doc__)
    p.add_argument("--instance", type=int, default=0, help="vehicle instance (zenoh port and namespace)")
    p.add_argument("--once", action="store_true", help="print the current state and exit")
    return p.parse_args(argv)


def describe(snapshot: bus.MissionSnapshot) -> str:
    s, e = snapshot.status, snapshot.estimate
    est = "" if e is None else f" delta=({e.delta_x_m:+.3f}, {e.delta_y_m:+.3f}) m gamma={e.gamma_deg:+.2f} deg"
    return f"{s.phase}: {s.dots_painted}/{s.dots_planned} dots at {s.time_s:.1f} s{est}"


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    mission_port, _ = bus.zenoh_ports(args.instance)
    vehicle = f"v{args.instance}"
    done = threading.Event()
    with zenoh.open(bus.loopback_config(connect_ports=[mission_port])) as session:
        replies = bus.query_json(session, bus.mission_state_key(vehicle))
        if not replies:
            print(f"dotpaint monitor: no mission computer answers on tcp/127.0.0.1:{mission_port}", file=sys.stderr)
            return 2
        print(describe(bus.from_dict(bus.MissionSnapshot, replies[0])), flush=True)
        if args.once:
            return 0

        def on_dot(sample: zenoh.Sample) -> None:
            dot = bus.decode(bus.DotState, sample.payload.to_string())
            if dot.painted:
                print(f"dot {dot.index} ({dot.kind}) painted at {dot.contact_time_s:.1f} s", flush=True)

        def on_status(sample: zenoh.Sample) -> None:
            status = bus.decode(bus.MissionStatus, sample.payload.to_string())
            if status.phase in ("complete", "failed"):
                print(f"mission {status.phase}: {status.dots_painted}/{status.dots_planned} {status.message}", flush=True)
                done.set()

        session.declare_subscriber(f"{bus.namespace(vehicle)}/mission/dot/*", on_dot)
        session.declare_subscriber(bus.status_key(vehicle), on_status)
        try:
            done.wait()
        except KeyboardInterrupt:
            pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
