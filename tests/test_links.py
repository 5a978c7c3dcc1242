"""The autopilot and the mission computer as MAVLink peers on real UDP sockets."""
import math
import random
import struct
import time

import pytest
import zenoh

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from conftest import FIXTURES
from dotpaint import bus, mission_items
from dotpaint.drawing import Dot, load_drawing
from dotpaint.mavlink_udp import (_parse_with_pymavlink, enable_signing, new_parser, pack_message,
                                  parse_datagram, payload_encoder)
from dotpaint.px4 import LinkPorts, Px4Mode
from sim_bridge.main import FRAME_TICKS
from sim_bridge.vehicle import CONTROL_DT_S
from tools import gcs


def start_vehicle(processes, instance: int, lockstep: bool = False, speed: float = 1.0):
    mzp, szp = bus.zenoh_ports(instance)
    ports = LinkPorts.for_instance(instance)
    sim_args = ["--lockstep"] if lockstep else ["--speed", str(speed)]
    processes.start("sim", "sim_bridge", "--instance", str(instance), "--zenoh-port", str(szp),
                    "--state-dir", str(processes.log_dir / "state"), *sim_args)
    processes.start("mission", "mission", "--url", f"udpin:127.0.0.1:{ports.api_remote}", "--zenoh-port", str(mzp),
                    "--vehicle", f"v{instance}", *(["--lockstep"] if lockstep else []))
    return ports, mzp


def start_lockstep_sim(processes, instance: int) -> tuple[LinkPorts, int]:
    """The simulator alone, in lockstep: the test plays (or starts) its mission computer."""
    ports = LinkPorts.for_instance(instance)
    mzp, szp = bus.zenoh_ports(instance)
    processes.start("sim", "sim_bridge", "--instance", str(instance), "--zenoh-port", str(szp),
                    "--state-dir", str(processes.log_dir / "state"), "--lockstep")
    return ports, mzp


def wait_ack(conn, command, timeout=3.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
        if ack is not None and ack.command == command:
            return ack
    raise AssertionError(f"no COMMAND_ACK for {command}")


def test_gcs_uploads_through_forwarding_and_late_joiner_sees_it(processes):
    ports, mzp = start_vehicle(processes, instance=11, lockstep=True)
    conn = gcs.connect(f"udpin:127.0.0.1:{ports.gcs_remote}")
    gcs.upload_drawing(conn, load_drawing(FIXTURES / "three_dots.csv"))
    with zenoh.open(bus.loopback_config(connect_ports=[mzp])) as session:
        deadline = time.monotonic() + 10  # a bound on failure only: the first answer once the session is connected
        while not (replies := bus.query_json(session, bus.mission_state_key("v11"), timeout_s=0.5)):
            assert time.monotonic() < deadline, "the mission computer's state was never answered"
        snap = bus.from_dict(bus.MissionSnapshot, replies[0])
    assert snap.status.phase == "ready"
    assert [d.kind for d in snap.dots] == ["registration", "drawing", "drawing", "drawing"]
    assert [d.ref_w[0] for d in snap.dots[1:]] == [0.5, 0.0, -0.5]  # right to left


def test_upload_refusals_come_back_as_mission_ack_errors(processes):
    ports, _ = start_vehicle(processes, instance=12)
    conn = gcs.connect(f"udpin:127.0.0.1:{ports.gcs_remote}")
    hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=10)
    while hb is not None and hb.get_srcComponent() != 191:  # the mission computer is up
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=10)
    conn.mav.mission_count_send(1, 191, 1, mavlink.MAV_MISSION_TYPE_MISSION)
    req = conn.recv_match(type="MISSION_REQUEST_INT", blocking=True, timeout=3)
    assert req is not None and req.seq == 0
    item = mission_items.encode_item(conn.mav, 1, 191, 0, Dot(0.0, 1.0))
    item.frame = mavlink.MAV_FRAME_GLOBAL_INT
    conn.mav.send(item)
    ack = conn.recv_match(type="MISSION_ACK", blocking=True, timeout=3)
    assert ack.type == mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    conn.mav.mission_count_send(1, 191, 0, mavlink.MAV_MISSION_TYPE_MISSION)
    assert conn.recv_match(type="MISSION_ACK", blocking=True, timeout=3).type == mavlink.MAV_MISSION_INVALID
    with pytest.raises(gcs.GcsError, match="start refused"):
        gcs.start_mission(conn)  # no drawing yet


def test_autopilot_identity_commands_and_takeoff(processes):
    ports, _ = start_vehicle(processes, instance=13, speed=4.0)
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{ports.gcs_remote}", source_system=255, source_component=190)
    hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=10)
    while hb.get_srcComponent() != 1:
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=10)
    assert (hb.autopilot, hb.type) == (mavlink.MAV_AUTOPILOT_PX4, mavlink.MAV_TYPE_QUADROTOR)
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and not hb.base_mode & 128
    conn.mav.command_long_send(1, 1, 31999, 0, 0, 0, 0, 0, 0, 0, 0)
    assert wait_ack(conn, 31999).result == mavlink.MAV_RESULT_UNSUPPORTED
    main, sub = Px4Mode.OFFBOARD.value
    conn.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 129, main, sub, 0, 0, 0, 0)
    assert wait_ack(conn, mavlink.MAV_CMD_DO_SET_MODE).result == mavlink.MAV_RESULT_DENIED  # no setpoint stream
    conn.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    assert wait_ack(conn, mavlink.MAV_CMD_COMPONENT_ARM_DISARM).result == mavlink.MAV_RESULT_ACCEPTED
    conn.mav.command_long_send(1, 1, mavlink.MAV_CMD_NAV_TAKEOFF, 0, *([float("nan")] * 7))
    assert wait_ack(conn, mavlink.MAV_CMD_NAV_TAKEOFF).result == mavlink.MAV_RESULT_ACCEPTED
    deadline = time.monotonic() + 10
    mode = None
    while time.monotonic() < deadline and mode != Px4Mode.LOITER:
        msg = conn.recv_match(type=["HEARTBEAT", "LOCAL_POSITION_NED"], blocking=True, timeout=1)
        if msg is not None and msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 1:
            mode = Px4Mode.from_custom_mode(msg.custom_mode)
        elif msg is not None and msg.get_type() == "LOCAL_POSITION_NED":
            z = msg.z
    assert mode == Px4Mode.LOITER and z == pytest.approx(-2.0, abs=0.15)  # MIS_TAKEOFF_ALT
    ext = conn.recv_match(type="EXTENDED_SYS_STATE", blocking=True, timeout=3)
    assert ext.landed_state == mavlink.MAV_LANDED_STATE_IN_AIR
    for kind in ("HIGHRES_IMU", "ATTITUDE_QUATERNION", "SYS_STATUS", "BATTERY_STATUS"):
        assert conn.recv_match(type=kind, blocking=True, timeout=3) is not None, kind


def _codec_messages(mav):
    return [mav.highres_imu_encode(123, 1.0, 2.0, 3.0, 0.1, 0.2, 0.3, 0, 0, 0, 0, 0, 0, 25.0, 0x3F, 0),
            mav.attitude_quaternion_encode(5, 1, 0, 0, 0, 0.1, 0.2, 0.3, [0.0] * 4),
            mav.statustext_encode(4, b"hello world"), mav.statustext_encode(4, b""),
            mav.odometry_encode(1, 1, 1, 1.0, 2.0, 3.0, [1, 0, 0, 0], 0.1, 0.2, 0.3, 0, 0, 0, [math.nan] * 21,
                                [0.5] * 21, 0, 0, 0),
            mav.heartbeat_encode(2, 12, 1, 0, 3), mav.param_value_encode(b"MPC_XY_P", 1.5, 9, 100, 3),
            mav.system_time_encode(0, 0), mav.mission_item_int_encode(1, 1, 3, 0, 16, 0, 1, 0, 0, 0, 0, 1, 2, 3.0, 0)]


@pytest.mark.parametrize("signed", [False, True])
def test_direct_codec_is_pymavlinks_on_good_and_corrupt_datagrams(signed):
    """pack_message gives pymavlink's bytes and counts the sequence; parse_datagram gives pymavlink's
    messages for any datagram: well-formed, bit-flipped, torn, or with garbage inserted."""
    key = b"k" * 32
    ours, theirs = mavlink.MAVLink(None, 1, 1), mavlink.MAVLink(None, 1, 1)
    if signed:
        enable_signing(ours, key)
        enable_signing(theirs, key)
        theirs.signing.timestamp = ours.signing.timestamp
    rng = random.Random(7)
    messages = _codec_messages(theirs)
    for _ in range(200):
        msg = rng.choice(messages)
        assert pack_message(ours, msg) == msg.pack(theirs)
        theirs.seq = (theirs.seq + 1) % 256
    assert ours.seq == 200 % 256
    for trial in range(1500):
        data = bytearray(b"".join(pack_message(ours, rng.choice(messages)) for _ in range(rng.randint(1, 6))))
        for _ in range(rng.randint(0, 3) if trial % 2 else 0):
            j = rng.randrange(len(data)) if data else 0
            what = rng.random()
            if what < 0.4 and data:
                data[j] ^= 1 << rng.randrange(8)
            elif what < 0.7:
                del data[j:]
            else:
                data[j:j] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 5)))
        rx_fast, rx_slow = new_parser(1, 191), new_parser(1, 191)
        if signed:
            for rx in (rx_fast, rx_slow):
                enable_signing(rx, key, frozenset({mavlink.MAVLINK_MSG_ID_HEARTBEAT}))
                rx.signing.timestamp = ours.signing.timestamp - 10_000
        fast = parse_datagram(rx_fast, bytes(data))
        slow = _parse_with_pymavlink(rx_slow, bytes(data))
        def view(ms):
            return [(m.get_type(), m.get_srcSystem(), m.get_srcComponent(), m.get_seq(), m.get_signed(),
                     bytes(m.get_msgbuf()), str(m.to_dict())) for m in ms]
        assert view(fast) == view(slow), trial


def test_direct_codec_is_pymavlinks_for_every_message_type():
    """Every message type of the dialect, from random payload bytes (NaNs, strings, arrays and all):
    parse_datagram makes pymavlink's message, and pack_message packs it (and, for a type without text, the
    Payload of its fields) back into pymavlink's bytes."""
    rng = random.Random(11)
    ours, theirs = mavlink.MAVLink(None, 1, 1), mavlink.MAVLink(None, 1, 1)
    for msg_id, msgtype in sorted(mavlink.mavlink_map.items()):
        payload = bytes(rng.randrange(256) for _ in range(msgtype.unpacker.size)).rstrip(b"\x00") or b"\x00"
        header = struct.pack("<BBBBBBBHB", mavlink.PROTOCOL_MARKER_V2, len(payload), 0, 0, 7, 1, 1,
                             msg_id & 0xFFFF, msg_id >> 16)
        crc = mavlink.x25crc(header[1:] + payload + bytes((msgtype.crc_extra,))).crc
        frame = header + payload + struct.pack("<H", crc)
        fast = parse_datagram(new_parser(1, 191), frame)
        slow = _parse_with_pymavlink(new_parser(1, 191), frame)
        assert [(m.get_type(), bytes(m.get_msgbuf()), str(m.to_dict())) for m in fast] == \
            [(m.get_type(), bytes(m.get_msgbuf()), str(m.to_dict())) for m in slow], msgtype.msgname
        assert len(fast) == 1, msgtype.msgname
        theirs.seq = ours.seq
        reference = fast[0].pack(theirs)
        assert pack_message(ours, fast[0]) == reference, msgtype.msgname
        if "char" not in msgtype.fieldtypes:  # the streams' path: the fields straight into the payload's bytes
            theirs.seq = ours.seq
            fields = [getattr(fast[0], name) for name in msgtype.fieldnames]
            assert pack_message(ours, payload_encoder(msgtype)(*fields)) == fast[0].pack(theirs), msgtype.msgname


def test_lockstep_time_starts_when_the_mission_computer_is_heard(processes):
    """Which process starts first must not shift a run: the simulator's clock waits for the mission
    computer, and the first frame it then receives is frame 0 (with its HEARTBEAT and BATTERY_STATUS)."""
    instance = 14
    ports, mzp = start_lockstep_sim(processes, instance)
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{ports.gcs_remote}", source_system=255, source_component=190)
    assert conn.recv_match(type="HEARTBEAT", blocking=True, timeout=10) is not None
    for _ in range(5):  # no mission computer yet: no frame, only greetings (counted, not timed: load cannot weaken it)
        msg = conn.recv_match(blocking=True, timeout=10)
        assert msg is not None and msg.get_type() in ("HEARTBEAT", "STATUSTEXT"), msg
    processes.start("mission", "mission", "--url", f"udpin:127.0.0.1:{ports.api_remote}", "--zenoh-port", str(mzp),
                    "--vehicle", f"v{instance}", "--lockstep")
    first = conn.recv_match(type="ATTITUDE", blocking=True, timeout=10)
    assert first is not None and first.time_boot_ms == 0


def test_a_frame_sent_again_says_what_it_said_the_first_time(processes):
    """Lockstep determinism: while a frame waits for its answer it is sent again every 10 ms (wall clock).
    Their number depends on the machine's load, so a resend must tell nothing the frame did not: no
    heartbeat beside it (one of the state now, or even of the frame's, told of an arming up to a second
    before the frame's 1 Hz HEARTBEAT).  A command applied during that wait shows in the next frames only."""
    ports, _ = start_lockstep_sim(processes, 19)
    mc = mavutil.mavlink_connection(f"udpin:127.0.0.1:{ports.api_remote}", source_system=1, source_component=191)

    def answer(frame_ms: int) -> None:
        mc.mav.set_position_target_local_ned_send(frame_ms, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, 0x0DF8,
                                                  0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)

    def next_frame() -> tuple[int, list]:
        """Messages up to the next frame mark (a frame not seen before), and that mark's time."""
        seen = []
        while True:
            msg = mc.recv_match(blocking=True, timeout=10)
            assert msg is not None, "the simulator stopped sending"
            seen.append(msg)
            if msg.get_type() == "SYSTEM_TIME" and msg.time_boot_ms > answered[-1]:
                return msg.time_boot_ms, seen

    answered = [-1]
    while mc.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2) is None:
        mc.mav.heartbeat_send(mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    mc.mav.heartbeat_send(mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    for _ in range(10):  # engaged: the lockstep runs on our answers
        frame_ms, _ = next_frame()
        answer(frame_ms)
        answered.append(frame_ms)
    frame_ms, _ = next_frame()
    assert frame_ms < 900  # the frames waited on here carry no HEARTBEAT: the next 1 Hz one is at 1 s
    mc.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 21196, 0, 0, 0, 0, 0)  # force
    # the answer withheld: the simulator sends its next frame and then that frame again until the answer
    # comes (counted, not timed: a loaded machine sends fewer in a given wall-clock window; the deadline
    # only bounds a broken simulator)
    deadline, acks, marks, beats = time.monotonic() + 30, [], [], []
    while time.monotonic() < deadline and not (acks and len(marks) >= 6):
        msg = mc.recv_match(blocking=True, timeout=0.05)
        if msg is not None and msg.get_type() == "COMMAND_ACK":
            acks.append(msg)
        elif msg is not None and msg.get_type() == "SYSTEM_TIME":
            marks.append(msg.time_boot_ms)
        elif msg is not None and msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 1:
            beats.append(msg)
    assert acks and acks[0].result == mavlink.MAV_RESULT_ACCEPTED  # applied while we wait
    next_frame_ms = frame_ms + round(FRAME_TICKS * CONTROL_DT_S * 1000)
    assert len(marks) >= 6 and set(marks) == {next_frame_ms}  # one frame, sent again and again
    assert beats == []  # and nothing beside it that says armed
    answer(frame_ms)
    answered.append(frame_ms)
    armed_seen = False
    for _ in range(60):  # the next frames (their 1 Hz heartbeat among them) say armed
        frame_ms, seen = next_frame()
        answer(frame_ms)
        answered.append(frame_ms)
        beats = [m for m in seen if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1]
        armed_seen |= any(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED for m in beats)
    assert armed_seen
