"""``dotpaint gcs``: a ground-station script.

Uploads a drawing to the mission computer (sysid 1, compid 191, reached
through the autopilot's GCS link) with the standard mission protocol, starts
the mission (MAV_CMD_MISSION_START) and follows progress from
MISSION_ITEM_REACHED.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path


from pymavlink import mavutil, mavwp
from pymavlink.dialects.v20 import common as mavlink

from dotpaint import mission_items
from dotpaint.checks import InputError, check_drawing
from dotpaint.drawing import DrawingError, default_drawing_path, load_drawing
from dotpaint.mavlink_udp import enable_signing, read_key_file
from dotpaint.px4 import AUTOPILOT_SYSID, GCS_COMPID, GCS_SYSID, MISSION_COMPUTER_COMPID, LinkPorts

ITEM_TIMEOUT_S = 1.5  # wait for the next request before re-sending
MAX_RETRIES = 5
UPLOAD_ATTEMPTS = 3  # a whole upload again after the receiver cancelled it (lost items, not a refusal)


class GcsError(RuntimeError):
    pass


def connect(url: str, timeout_s: float = 30.0, signing_key: bytes | None = None):
    conn = mavutil.mavlink_connection(url, source_system=GCS_SYSID, source_component=GCS_COMPID, dialect="common")
    if signing_key is not None:
        enable_signing(conn.mav, signing_key)
    hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=timeout_s)
    if hb is None:
        raise GcsError(f"no vehicle heartbeat on {url} within {timeout_s:.0f} s")
    return conn


def wait_for_mission_computer(conn, url: str, timeout_s: float) -> None:
    """Until the mission computer answers: a ground station started before it used to send its upload into
    silence and fail at once.  Asked with a command addressed to it (REQUEST_MESSAGE, any answer will do), which
    an autopilot routes to the component; real PX4 does not pass the companion's HEARTBEAT on to the GCS link."""
    deadline = time.monotonic() + timeout_s
    next_ask = 0.0
    while time.monotonic() < deadline:
        if time.monotonic() >= next_ask:
            conn.mav.command_long_send(AUTOPILOT_SYSID, MISSION_COMPUTER_COMPID, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                       mavlink.MAVLINK_MSG_ID_HEARTBEAT, 0, 0, 0, 0, 0, 0)
            next_ask = time.monotonic() + 0.5
        ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.1)
        if ack is not None and ack.get_srcComponent() == MISSION_COMPUTER_COMPID:
            return
    raise GcsError(f"no mission computer (component {MISSION_COMPUTER_COMPID}) heard on {url} within "
                   f"{timeout_s:g} s: is dotpaint mission running?")


def upload_drawing(conn, dots, target_component: int = MISSION_COMPUTER_COMPID) -> None:
    """Mission-protocol upload of ``dots``; raises GcsError on refusal or silence.  An upload the
    receiver cancelled (its re-requests went unanswered) is started again, UPLOAD_ATTEMPTS in all."""
    for attempt in range(1, UPLOAD_ATTEMPTS + 1):
        try:
            return _upload_once(conn, dots, target_component)
        except UploadCancelled:
            if attempt == UPLOAD_ATTEMPTS:
                raise GcsError(f"upload cancelled by the receiver {UPLOAD_ATTEMPTS} times (a lossy link?)") from None
            print(f"upload cancelled by the receiver, starting again ({attempt + 1}/{UPLOAD_ATTEMPTS})", flush=True)


class UploadCancelled(GcsError):
    pass


def _upload_once(conn, dots, target_component: int) -> None:
    loader = mavwp.MAVWPLoader(target_system=AUTOPILOT_SYSID, target_component=target_component)
    for seq, dot in enumerate(dots):
        loader.add(mission_items.encode_item(conn.mav, AUTOPILOT_SYSID, target_component, seq, dot))
    retries = 0
    conn.mav.mission_count_send(AUTOPILOT_SYSID, target_component, loader.count(), mavlink.MAV_MISSION_TYPE_MISSION)
    while True:
        msg = conn.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], blocking=True,
                              timeout=ITEM_TIMEOUT_S)
        if msg is None:
            retries += 1
            if retries > MAX_RETRIES:
                raise GcsError("upload timed out: no MISSION_REQUEST_INT from the mission computer")
            conn.mav.mission_count_send(AUTOPILOT_SYSID, target_component, loader.count(),
                                        mavlink.MAV_MISSION_TYPE_MISSION)
            continue
        if msg.get_srcComponent() != target_component:
            continue
        if msg.get_type() == "MISSION_ACK":
            if msg.type == mavlink.MAV_MISSION_OPERATION_CANCELLED:
                raise UploadCancelled("upload cancelled")
            if msg.type != mavlink.MAV_MISSION_ACCEPTED:
                raise GcsError(f"upload refused: MISSION_ACK {mavlink.enums['MAV_MISSION_RESULT'][msg.type].name}")
            return
        retries = 0
        if msg.seq >= loader.count():
            raise GcsError(f"mission computer asked for item {msg.seq} of {loader.count()}")
        conn.mav.send(loader.wp(msg.seq))


def start_mission(conn, target_component: int = MISSION_COMPUTER_COMPID, timeout_s: float = 5.0) -> None:
    """MAV_CMD_MISSION_START until acknowledged; a lost ACK is retried (the mission computer accepts
    a repeated start of the mission it is already flying)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        conn.mav.command_long_send(AUTOPILOT_SYSID, target_component, mavlink.MAV_CMD_MISSION_START, 0,
                                   0, 0, 0, 0, 0, 0, 0)
        ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
        if ack is not None and ack.command == mavlink.MAV_CMD_MISSION_START and ack.get_srcComponent() == target_component:
            if ack.result != mavlink.MAV_RESULT_ACCEPTED:
                raise GcsError(f"mission start refused: {mavlink.enums['MAV_RESULT'][ack.result].name}")
            return
    raise GcsError("no COMMAND_ACK for MAV_CMD_MISSION_START")


def follow(conn, count: int) -> None:
    reached = set()
    while len(reached) < count:
        msg = conn.recv_match(type=["MISSION_ITEM_REACHED", "STATUSTEXT"], blocking=True, timeout=60)
        if msg is None:
            raise GcsError("no progress for 60 s")
        if msg.get_type() == "STATUSTEXT":
            print(f"vehicle: {msg.text}")
        elif msg.get_srcComponent() == MISSION_COMPUTER_COMPID:
            reached.add(msg.seq)
            print(f"dot {msg.seq} painted ({len(reached)}/{count})", flush=True)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="dotpaint gcs", description=__doc__)
    p.add_argument("--instance", type=int, default=0, help="vehicle instance N: listen on 14550 + N")
    p.add_argument("--url", help="pymavlink URL of the vehicle's GCS link (default udpin:127.0.0.1:14550 + N)")
    p.add_argument("--signing-key", type=Path, help="MAVLink 2 signing key file of the vehicle's links")
    p.add_argument("--drawing", default=str(default_drawing_path()), help="drawing CSV (x_m,z_m)")
    p.add_argument("--no-start", action="store_true", help="upload only")
    p.add_argument("--follow", action="store_true", help="print progress until every dot is painted")
    p.add_argument("--wait-mission", type=float, default=30.0, metavar="S",
                   help="wait up to S wall-clock seconds for the mission computer to be heard before the upload")
    p.add_argument("--wait-for-go", action="store_true",
                   help="read a line from stdin before connecting (a launcher starts the ground station with the "
                        "vehicle, so that its start-up overlaps theirs, and lets it go when it listens)")
    args = p.parse_args(argv)
    try:
        args.url = args.url or f"udpin:127.0.0.1:{LinkPorts.for_instance(args.instance).gcs_remote}"
    except ValueError as exc:
        p.error(str(exc))
    return args


def main(argv: list[str] | None = None) -> int:
    os.environ["MAVLINK20"] = "1"  # before mavutil picks its dialect module: MAVLink 2 framing (signing)
    args = parse_args(argv)
    try:
        dots = load_drawing(args.drawing)
        check_drawing(args.drawing, dots, None, "viewer")  # the wall is the vehicle's: its count and spacing here
        if args.wait_for_go:
            sys.stdin.readline()
        conn = connect(args.url, signing_key=read_key_file(args.signing_key) if args.signing_key else None)
        wait_for_mission_computer(conn, args.url, args.wait_mission)
        upload_drawing(conn, dots)
        print(f"uploaded {len(dots)} dots from {args.drawing}", flush=True)
        if not args.no_start:
            start_mission(conn)
            print("mission started", flush=True)
        if args.follow:
            follow(conn, len(dots))
    except (DrawingError, InputError, GcsError, OSError, ValueError) as exc:  # ValueError: an unreadable key
        print(f"dotpaint gcs: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
