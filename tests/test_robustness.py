"""Commands resolved by the vehicle's state, and links that strangers cannot steer (real sockets)."""
import os
import select
import socket
from types import SimpleNamespace

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from autopilot import telemetry
from autopilot.hal import PoseSample
from autopilot.link import LinkConfig, UdpLink
from dotpaint.choices import ActionName
from dotpaint.mavlink_udp import (MAX_DATAGRAMS_PER_READ, bind_udp, enable_signing, pack_message, parse_datagram,
                                  receive_all)
from dotpaint.px4 import Px4Mode
from mission.actions import DEADLINE_S, RESEND_S, Outcome, VehicleActions
from mission.link import VehicleLink
from mission.vehicle_state import LANDED_IN_AIR, LANDED_ON_GROUND, VehicleState
from tools.faults import hostile_datagrams

AUTOPILOT = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)


def heartbeat(v: VehicleState, armed: bool, mode: Px4Mode, landed: int = LANDED_ON_GROUND) -> None:
    v.update(AUTOPILOT.heartbeat_encode(2, 12, 128 if armed else 0, mode.custom_mode, 3))
    v.landed_state = landed


def ack(command: int, result: int):
    return AUTOPILOT.command_ack_encode(command, result, 0, 0, 1, 191)


@pytest.fixture
def actions():
    sent = []
    v = VehicleState()
    heartbeat(v, False, Px4Mode.LOITER)
    return VehicleActions(sent.append, mavlink.MAVLink(None, 1, 191), v), v, sent


def test_a_lost_ack_is_unknown_and_the_observed_state_decides(actions):
    a, v, sent = actions
    a.arm(0.0)
    a.poll(RESEND_S)  # no ACK: sent again, confirmation 1
    assert [m.confirmation for m in sent] == [0, 1] and a.current.outcome == Outcome.PENDING
    heartbeat(v, True, Px4Mode.LOITER)  # armed, though no ACK ever came
    a.poll(RESEND_S + 0.1)
    assert a.outcome(ActionName.ARM) == Outcome.DONE


def test_a_refusal_of_what_is_already_done_is_done(actions):
    """Take-off ACCEPTED, its ACK lost, the retry DENIED because the vehicle is already climbing."""
    a, v, sent = actions
    heartbeat(v, True, Px4Mode.LOITER)
    a.takeoff(0.0)
    a.handle_ack(ack(mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_RESULT_DENIED))
    a.poll(0.1)
    assert a.current.outcome == Outcome.PENDING  # resolved at the next heartbeat, not on the ACK
    heartbeat(v, True, Px4Mode.TAKEOFF)
    a.poll(0.2)
    assert a.outcome(ActionName.TAKEOFF) == Outcome.DONE


def test_a_real_refusal_is_reported_after_a_fresh_heartbeat(actions):
    a, v, _ = actions
    a.arm(0.0)
    a.handle_ack(ack(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_RESULT_DENIED))
    a.poll(0.1)
    assert a.current.outcome == Outcome.PENDING
    heartbeat(v, False, Px4Mode.LOITER)
    a.poll(0.2)
    assert a.outcome(ActionName.ARM) == Outcome.REFUSED and "MAV_RESULT_DENIED" in a.current.describe()


def test_not_now_is_asked_again_until_the_deadline(actions):
    """TEMPORARILY_REJECTED (an autopilot whose attitude estimate is settling): the arming is sent again at
    every resend; it is done once the vehicle shows armed, and refused only at the deadline."""
    a, v, sent = actions
    a.arm(0.0)
    not_now = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    a.handle_ack(ack(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, not_now))
    heartbeat(v, False, Px4Mode.LOITER)  # a fresh heartbeat still disarmed: not a refusal
    a.poll(RESEND_S)
    assert a.current.outcome == Outcome.PENDING and len(sent) == 2
    heartbeat(v, True, Px4Mode.LOITER)
    a.poll(RESEND_S + 0.1)
    assert a.outcome(ActionName.ARM) == Outcome.DONE
    a.arm(10.0)  # (already armed: done at once)
    heartbeat(v, False, Px4Mode.LOITER)
    a.arm(20.0)
    t = 20.0
    while a.current.outcome == Outcome.PENDING:
        a.handle_ack(ack(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, not_now))
        t += 0.02
        a.poll(t)
    assert a.current.outcome == Outcome.REFUSED and t == pytest.approx(20.0 + DEADLINE_S, abs=0.05)
    assert "MAV_RESULT_TEMPORARILY_REJECTED" in a.current.describe()


def test_silence_is_bounded_in_vehicle_time(actions):
    a, v, sent = actions
    a.offboard(0.0)
    t = 0.0
    while a.current.outcome == Outcome.PENDING:
        t += 0.02
        a.poll(t)
    assert a.current.outcome == Outcome.NO_ANSWER and t == pytest.approx(DEADLINE_S, abs=0.05)
    assert len(sent) == round(DEADLINE_S / RESEND_S)  # at 0, 0.5, ... 5.5 s


def test_an_action_already_done_sends_nothing(actions):
    a, v, sent = actions
    heartbeat(v, True, Px4Mode.RTL, LANDED_IN_AIR)
    a.return_home(0.0)
    assert a.outcome(ActionName.RETURN) == Outcome.DONE and sent == []


def send_all(port: int, datagrams) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for d in datagrams:
            s.sendto(d, ("127.0.0.1", port))


def drain(link, quiet_s: float = 0.05) -> list:
    """Everything the link accepts of what was sent: read until its socket stays empty for ``quiet_s`` (a
    read takes a bounded batch, so a flood takes several; a time window would cut a loaded machine short)."""
    got = []
    while select.select([link.sock], [], [], quiet_s)[0]:
        got += link.receive()
    return got


def test_signed_vehicle_link_accepts_nothing_hostile_and_keeps_its_peer():
    key = os.urandom(32)
    link = UdpLink(LinkConfig("api", 29101, 29102, signing_key=key))
    try:
        send_all(29101, hostile_datagrams(np.random.default_rng(5), 3000))
        assert drain(link) == [] and link.peer == ("127.0.0.1", 29102)
        assert link.ignored_unsigned > 0  # unsigned HEARTBEATs pass PX4's signing exception, and change nothing
        friend = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
        enable_signing(friend, key)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 29103))
            s.sendto(friend.heartbeat_encode(18, 8, 0, 0, 4).pack(friend), ("127.0.0.1", 29101))
            assert [m.get_type() for m in drain(link)] == ["HEARTBEAT"] and link.peer == ("127.0.0.1", 29103)
            forged = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
            send_all(29101, [forged.heartbeat_encode(18, 8, 0, 0, 4).pack(forged)])
            drain(link)
            assert link.peer == ("127.0.0.1", 29103)
    finally:
        link.close()


def test_mission_link_finds_its_autopilot_by_any_of_its_messages():
    """A restarted mission computer hears what a lockstep simulator waiting for its answer sends: the frame
    again, with no HEARTBEAT beside it.  A message of its autopilot is enough to find the vehicle; one of
    another system is not."""
    link = VehicleLink(29121, target_system=1)
    try:
        foreign = mavlink.MAVLink(None, srcSystem=66, srcComponent=1)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as autopilot:
            autopilot.bind(("127.0.0.1", 0))
            autopilot.sendto(foreign.system_time_encode(0, 220).pack(foreign), ("127.0.0.1", 29121))
            assert drain(link) == [] and link.peer is None
            autopilot.sendto(AUTOPILOT.system_time_encode(0, 220).pack(AUTOPILOT), ("127.0.0.1", 29121))
            assert [m.get_type() for m in drain(link)] == ["SYSTEM_TIME"] and link.peer == autopilot.getsockname()
    finally:
        link.close()


def test_mission_link_hears_only_its_autopilot():
    """Without signing: a stranger's heartbeat claiming another system, or ours from another address
    while our autopilot talks, neither becomes the peer nor reaches the vehicle state."""
    link = VehicleLink(29111, target_system=1)
    try:
        foreign = mavlink.MAVLink(None, srcSystem=66, srcComponent=1)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as stranger, \
                socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as autopilot:
            stranger.bind(("127.0.0.1", 0))
            autopilot.bind(("127.0.0.1", 0))
            stranger.sendto(foreign.heartbeat_encode(2, 12, 128, 0, 4).pack(foreign), ("127.0.0.1", 29111))
            assert drain(link) == [] and link.peer is None
            autopilot.sendto(AUTOPILOT.heartbeat_encode(2, 12, 0, 0, 3).pack(AUTOPILOT), ("127.0.0.1", 29111))
            assert len(drain(link)) == 1 and link.peer == autopilot.getsockname()
            impostor = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
            stranger.sendto(impostor.heartbeat_encode(2, 12, 128, 0, 4).pack(impostor), ("127.0.0.1", 29111))
            assert drain(link) == [] and link.peer == autopilot.getsockname() and link.ignored == 2
    finally:
        link.close()


def test_a_read_takes_a_bounded_batch_in_order_and_leaves_the_rest_queued():
    """A flood faster than its reader must not keep a loop in one read (its clock stops; resends stop)."""
    reader = bind_udp("127.0.0.1", 29122, "test reader")
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for i in range(MAX_DATAGRAMS_PER_READ + 44):
                s.sendto(i.to_bytes(2, "big"), ("127.0.0.1", 29122))
        assert select.select([reader], [], [], 5)[0]  # delivered (Linux's loopback delivers within sendto)
        first, rest = receive_all(reader), receive_all(reader)
        got = [int.from_bytes(data, "big") for data, _ in first + rest]
        assert len(first) == MAX_DATAGRAMS_PER_READ and got == list(range(MAX_DATAGRAMS_PER_READ + 44))
        assert receive_all(reader) == []
    finally:
        reader.close()


def test_a_runaway_estimate_is_streamed_saturated_not_a_crash():
    """GLOBAL_POSITION_INT carries cm/s in int16: an estimate beyond 327 m/s must not stop the vehicle."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    pose = PoseSample(1_000_000, np.array([3037.0, -82.0, -1364.0]), np.array([400.0, -500.0, 28.5]), np.eye(3))
    msg = telemetry.global_position_int(mav, pose, SimpleNamespace(home_ned=np.zeros(3)))
    (parsed,) = parse_datagram(mavlink.MAVLink(None), pack_message(mav, msg))
    assert (parsed.vx, parsed.vy, parsed.vz) == (32767, -32768, 2850)


def test_a_mission_computer_frozen_between_its_read_and_its_silence_check_keeps_a_live_link(tmp_path):
    """A 3 s SIGSTOP that lands right after a read leaves the last-heard time 3 s old at the check, with the
    frames sent meanwhile waiting on the socket (seen once in test_faults' freeze at `retreat`: the thawed
    mission computer declared the link lost).  The check reads that backlog before it judges silence."""
    import zenoh

    from dotpaint import bus
    from mission.main import LINK_LOST_S, MissionComputer, parse_args
    args = parse_args(["--instance", "20", "--journal", str(tmp_path / "journal.jsonl")])
    with zenoh.open(bus.loopback_config(listen_port=args.zenoh_port)) as session, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as autopilot:
        computer = MissionComputer(args, session)
        try:
            autopilot.bind(("127.0.0.1", 0))
            def beat():
                autopilot.sendto(AUTOPILOT.heartbeat_encode(2, 12, 0, 0, 3).pack(AUTOPILOT), ("127.0.0.1", args.port))
            beat()
            assert len(drain(computer.link)) == 1
            computer.link.last_heard_s -= LINK_LOST_S + 0.5  # the freeze, right after that read
            beat()  # a frame that came during the freeze
            select.select([computer.link.sock], [], [], 5)
            backlog = []
            assert computer._link_lost(backlog) is False and [m.get_type() for m in backlog] == ["HEARTBEAT"]
            computer.link.last_heard_s -= LINK_LOST_S + 0.5  # and now a real silence: nothing waits
            assert computer._link_lost([]) is True and "vehicle link lost" in computer.mission.message
        finally:
            computer.link.close()


def test_a_stall_of_this_process_does_not_use_up_an_action_s_deadline(actions):
    """Frozen while the vehicle's time went on (a 3 s freeze at twice real time is 6 s of it): the stall does not
    count against the action begun before it, which goes on to its deadline in the time this process ran."""
    a, v, sent = actions
    a.arm(0.0)
    t = 0.0
    while t < 1.0:
        t += 0.02
        a.poll(t)
    a.catching_up = True  # the main loop saw its stall: the backlog it reads spans 5.5 s of the vehicle's time
    a.poll(t + 2.5)
    a.poll(t + 5.5)  # 6.5 s since the arming began, 5.5 of them frozen
    a.catching_up = False
    assert a.current.outcome == Outcome.PENDING
    t += 5.5
    while a.current.outcome == Outcome.PENDING:
        t += 0.02
        a.poll(t)
    assert a.current.outcome == Outcome.NO_ANSWER and t == pytest.approx(5.5 + DEADLINE_S, abs=0.05)
