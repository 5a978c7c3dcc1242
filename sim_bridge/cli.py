"""``dotpaint sim``'s command line: options, the scenario they override, the MAVLink links and their keys."""
from __future__ import annotations

import argparse
import os
from pathlib import Path

from autopilot.link import LinkConfig
from autopilot.node import default_links
from autopilot.streams import GCS_STREAMS_HZ
from dotpaint import bus
from dotpaint.choices import Autopilot, Localization
from dotpaint.checks import InputError, check_option, check_options
from dotpaint.mavlink_udp import read_key_file
from dotpaint.px4 import PX4_DIR_ENV, LinkPorts, Px4NotFound, find_px4_dir
from dotpaint.scenario import BUILTIN, ScenarioError, load_scenario


def parse_args(argv: list[str] | None = None, description: str = "") -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="dotpaint sim", description=description,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", default="flat",
                   help=f"one of {', '.join(BUILTIN)} (open: no wall) or a scenario file (TOML, read over flat.toml)")
    p.add_argument("--gamma", type=float, help="placement angle error gamma, degrees (overrides the scenario)")
    p.add_argument("--delta-x", type=float, help="placement offset delta_x in R_w, m (overrides the scenario)")
    p.add_argument("--delta-y", type=float, help="placement offset delta_y in R_w, m (overrides the scenario)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--ideal", action="store_true",
                   help="the ideal world: every disturbance of the scenario's [disturbances] off (exact numbers)")
    p.add_argument("--instance", type=int, default=0, help="PX4 SITL instance: every port + N")
    p.add_argument("--autopilot", default=Autopilot.OWN, type=Autopilot, choices=list(Autopilot),
                   help="own: the project's PX4-like autopilot in this process; px4: a real PX4 SITL (--px4-dir) "
                        "flies the vehicle through its simulator interface, at --speed times real time")
    p.add_argument("--px4-dir", help=f"PX4 SITL build folder (bin/px4, etc/) for --autopilot px4 "
                                     f"(default ${PX4_DIR_ENV})")
    p.add_argument("--lockstep", action="store_true", help="advance only with the mission computer (own autopilot)")
    p.add_argument("--speed", type=float, default=1.0, help="wall-clock speed factor without lockstep")
    p.add_argument("--viewer", action="store_true", help="show the simulation in MuJoCo's viewer (needs a display)")
    p.add_argument("--lockstep-timeout", type=float, metavar="S",
                   help="the world goes on (in real time) when the mission computer has not answered a frame for "
                        "S wall-clock seconds, and back in step when it answers again (default: it always waits)")
    p.add_argument("--zenoh-port", type=int, help="zenoh listen port on 127.0.0.1 (default: 7448 + 10 N)")
    p.add_argument("--vehicle", help="zenoh namespace of this vehicle (default: vN)")
    p.add_argument("--state-dir", type=Path, default=None,
                   help="where parameters and signing timestamps persist (default ~/.local/state/dotpaint/instance-N)")
    p.add_argument("--signing-key", type=Path, help="MAVLink 2 signing key file (32 bytes, 64 hex digits or passphrase)")
    p.add_argument("--signed-links", default="gcs", help="comma-separated links that require signing (gcs, api, extra names)")
    p.add_argument("--link", action="append", default=[], metavar="NAME:LOCAL:REMOTE",
                   help="an extra MAVLink link (GCS stream set), e.g. qgc:18571:14551")
    p.add_argument("--tlog", type=Path, help="MAVLink telemetry log (.tlog) of every link")
    p.add_argument("--flight-log", type=Path, help="CSV: true pose, the autopilot's position, battery, mode (10 Hz)")
    p.add_argument("--pad-gap-alarm", type=float, action="append", default=[], metavar="M",
                   help="for fault tests: ask on zenoh, and wait for the answer, when the pad comes within M metres of "
                        "a wall; several: one an approach, the widest first (dotpaint run --fault KIND@gapM)")
    p.add_argument("--battery-capacity", type=float, help="pack capacity, mAh (overrides the scenario)")
    p.add_argument("--battery-start", type=float, default=1.0, help="state of charge at start, 0..1")
    p.add_argument("--localization", default=Localization.GT, type=Localization, choices=list(Localization),
                   help="gt: the autopilot's position is ground truth in R_rho (the paper's GT case); vo: the "
                        "tracker model streams ODOMETRY (compid 197) and the autopilot flies on external vision")
    p.add_argument("--placement-scatter", type=float,
                   help="1-sigma error (m; and the same in degrees x 50) with which the crew re-places the drone "
                        "on its pad after a swap (overrides the scenario)")
    p.add_argument("--swap-time", type=float,
                   help="simulated seconds the ground crew needs to swap the battery (and refill paint) once the "
                        "drone is disarmed on the home pad; < 0: never (overrides the scenario)")
    args = p.parse_args(argv)
    try:
        check_options(args, "--gamma", "--delta-x", "--delta-y", "--battery-capacity", "--battery-start", "--swap-time",
                      "--seed", "--instance", "--speed", "--lockstep-timeout")
        args.world = (load_scenario(args.scenario)
                      .overridden("placement", gamma_deg=args.gamma, delta_x_m=args.delta_x, delta_y_m=args.delta_y)
                      .overridden("battery", capacity_mah=args.battery_capacity, swap_time_s=args.swap_time,
                                  placement_scatter_m=args.placement_scatter)
                      .overridden("disturbances", enabled=False if args.ideal else None))
        check_option("--battery-capacity", args.world.battery.capacity_mah)  # the scenario's, if no option set it
    except (ScenarioError, InputError) as exc:
        p.error(str(exc))
    if args.autopilot == Autopilot.PX4:
        if args.lockstep or args.viewer:
            p.error("--lockstep and --viewer are for the own autopilot (real PX4 keeps in step with the world itself)")
        try:
            args.px4_dir = find_px4_dir(args.px4_dir)
        except Px4NotFound as exc:
            p.error(str(exc))
    if args.viewer and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        p.error("--viewer needs a display, and neither DISPLAY nor WAYLAND_DISPLAY is set (a headless machine?): "
                "run without --viewer and look at a run's report.html or replay.mcap (dotpaint replay) instead")
    if args.zenoh_port is None:
        args.zenoh_port = bus.zenoh_ports(args.instance)[1]
    if args.vehicle is None:
        args.vehicle = f"v{args.instance}"
    if args.state_dir is None:
        args.state_dir = Path.home() / ".local" / "state" / "dotpaint" / f"instance-{args.instance}"
    try:
        args.links = build_links(args)
    except ValueError as exc:
        p.error(str(exc))
    return args


def build_links(args: argparse.Namespace) -> list[LinkConfig]:
    links = default_links(LinkPorts.for_instance(args.instance))
    for spec in args.link:
        try:
            name, local, remote = spec.split(":")
            links.append(LinkConfig(name, int(local), int(remote), streams_hz=dict(GCS_STREAMS_HZ)))
        except ValueError:
            raise ValueError(f"--link {spec!r}: expected NAME:LOCAL_PORT:REMOTE_PORT") from None
    signed = {n.strip() for n in args.signed_links.split(",") if n.strip()}
    unknown = signed - {link.name for link in links}
    if args.signing_key is not None:
        if unknown:
            raise ValueError(f"--signed-links: no link named {', '.join(sorted(unknown))}")
        key = read_key_file(args.signing_key)
        for link in links:
            if link.name in signed:
                link.signing_key = key
                link.signing_state = args.state_dir / f"signing-{link.name}.timestamp"
    return links
