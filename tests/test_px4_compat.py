"""The virtual autopilot, message for message, as a PX4 SITL client sees it (pymavlink over UDP)."""
import math
import struct
import time

import pytest

from px4_client import Client, mavlink, mavutil
from dotpaint import frames
from dotpaint.px4 import Px4Mode

SPEED = 8.0  # simulated seconds per wall second: timeouts are in simulated time
# A test script's setpoint loop stalls for a few wall ms under load; at SPEED that is 8x longer in
# simulated time, so tests that are not about setpoint loss widen COM_OF_LOSS_T.
PATIENT_LOSS_S = 5.0


@pytest.fixture
def vehicle(processes, request):
    extra = getattr(request, "param", [])
    instance = next(_instances)
    processes.start("sim", "sim_bridge", "--scenario", "open", "--speed", str(SPEED), "--instance", str(instance),
                    "--state-dir", str(processes.log_dir / "state"), *extra)
    return Client.gcs(instance), instance


_instances = iter(range(100, 160))  # one iterator per worker process: the module stays on one worker
pytestmark = pytest.mark.xdist_group("test_px4_compat")


def test_identity_streams_and_requests(vehicle):
    c, _ = vehicle
    hb = c.last["HEARTBEAT"]
    assert (hb.type, hb.autopilot) == (mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4)
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert hb.system_status == mavlink.MAV_STATE_STANDBY
    for kind in ("SYS_STATUS", "BATTERY_STATUS", "ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED",
                 "EXTENDED_SYS_STATE", "HOME_POSITION", "SYSTEM_TIME", "GLOBAL_POSITION_INT"):
        c.wait_msg(kind, timeout=5)
    sys_status = c.last["SYS_STATUS"]
    assert sys_status.onboard_control_sensors_health & (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL)
    assert c.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == 0
    version = c.wait_msg("AUTOPILOT_VERSION")
    assert version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    assert c.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION) == 0
    home = c.wait_msg("HOME_POSITION")
    assert home.latitude == pytest.approx(frames.DEFAULT_HOME_LAT_DEG * 1e7, abs=100)
    assert c.command(mavlink.MAV_CMD_REQUEST_MESSAGE, 99999) == mavlink.MAV_RESULT_DENIED
    c.drain()
    c.conn.mav.timesync_send(0, 12345)
    ts = c.wait_msg("TIMESYNC", cond=lambda m: m.ts1 == 12345)
    assert ts.tc1 > 0


def sim_rate_hz(c: Client, kind: str, window_s: float = 1.0) -> float:
    """Messages per simulated second, from the messages' own time stamps."""
    c.drain()
    first = c.wait_msg(kind)
    t0, n = first.time_boot_ms, 0
    while True:
        m = c.wait_msg(kind)
        n += 1
        if m.time_boot_ms - t0 >= window_s * 1000:
            return n / ((m.time_boot_ms - t0) / 1000)


def test_set_message_interval_changes_and_stops_a_stream(vehicle):
    c, _ = vehicle
    assert sim_rate_hz(c, "ATTITUDE") == pytest.approx(10, rel=0.2)  # GCS link default
    assert c.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, 40000) == 0
    assert sim_rate_hz(c, "ATTITUDE") == pytest.approx(25, rel=0.2)
    assert c.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, -1) == 0
    c.wait(c.for_sim_s(0.2), 10, "0.2 s of vehicle time")  # what was sent before the command has arrived
    c.drain()
    c.wait(c.for_sim_s(2.0), 10, "2 s of vehicle time")  # at 10 Hz that would have been 20
    assert not [m for m in c.backlog if m.get_type() == "ATTITUDE"]
    assert c.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 99999, 1000) == mavlink.MAV_RESULT_DENIED


def param(c: Client, name: str):
    c.drain()
    c.conn.mav.param_request_read_send(1, 1, name.encode(), -1)
    return c.wait_msg("PARAM_VALUE", cond=lambda m: m.param_id == name)


def test_parameters_list_read_set_types_and_persistence(processes, vehicle):
    c, instance = vehicle
    c.conn.mav.param_request_list_send(1, 1)
    first = c.wait_msg("PARAM_VALUE")
    names = {first.param_id}
    while len(names) < first.param_count:
        names.add(c.wait_msg("PARAM_VALUE").param_id)
    assert {"MIS_TAKEOFF_ALT", "RTL_RETURN_ALT", "COM_OF_LOSS_T", "BAT_LOW_THR", "BAT_CRIT_THR",
            "BAT_EMERGEN_THR", "COM_LOW_BAT_ACT", "COM_DISARM_LAND", "MC_ROLLRATE_P"} <= names
    takeoff = param(c, "MIS_TAKEOFF_ALT")
    assert takeoff.param_type == mavlink.MAV_PARAM_TYPE_REAL32 and takeoff.param_value == pytest.approx(2.0)
    c.drain()
    c.conn.mav.param_request_read_send(1, 1, b"", takeoff.param_index)
    assert c.wait_msg("PARAM_VALUE").param_id == "MIS_TAKEOFF_ALT"
    c.drain()
    c.conn.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 3.5, mavlink.MAV_PARAM_TYPE_REAL32)
    assert c.wait_msg("PARAM_VALUE", cond=lambda m: m.param_id == "MIS_TAKEOFF_ALT").param_value == pytest.approx(3.5)
    action = param(c, "COM_OBL_RC_ACT")
    assert action.param_type == mavlink.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", action.param_value))[0] == 5  # bytewise, as PX4
    four = struct.unpack("<f", struct.pack("<i", 4))[0]
    c.drain()
    c.conn.mav.param_set_send(1, 1, b"COM_OBL_RC_ACT", four, mavlink.MAV_PARAM_TYPE_INT32)
    c.wait_msg("PARAM_VALUE", cond=lambda m: m.param_id == "COM_OBL_RC_ACT")
    # Restart the vehicle on the same state dir: the values persist.
    c.conn.close()
    processes.stop()
    processes.start("sim", "sim_bridge", "--scenario", "open", "--speed", str(SPEED), "--instance", str(instance),
                    "--state-dir", str(processes.log_dir / "state"))
    c2 = Client.gcs(instance)
    assert param(c2, "MIS_TAKEOFF_ALT").param_value == pytest.approx(3.5)
    assert struct.unpack("<i", struct.pack("<f", param(c2, "COM_OBL_RC_ACT").param_value))[0] == 4


def test_takeoff_offboard_position_velocity_and_rtl(vehicle):
    c, _ = vehicle
    c.set_param("COM_OF_LOSS_T", PATIENT_LOSS_S)
    assert c.set_mode(Px4Mode.OFFBOARD) == mavlink.MAV_RESULT_DENIED  # no setpoint stream yet
    c.arm_and_takeoff()
    assert c.position()[2] == pytest.approx(-2.0, abs=0.1)
    assert c.landed_state() == mavlink.MAV_LANDED_STATE_IN_AIR
    assert c.set_mode(Px4Mode.MANUAL) == mavlink.MAV_RESULT_DENIED  # no RC in the air
    c.setpoint(1.5, -1.0, -2.5)
    assert c.set_mode(Px4Mode.OFFBOARD) == 0
    c.stream(lambda: c.mode == Px4Mode.OFFBOARD, 3, "offboard", x=1.5, y=-1.0, z=-2.5, yaw=0.5)
    c.stream(c.for_sim_s(16.0), 30, "16 s of vehicle time holding", x=1.5, y=-1.0, z=-2.5, yaw=0.5)
    x, y, z = c.position()
    assert (x, y, z) == pytest.approx((1.5, -1.0, -2.5), abs=0.1)
    c.drain()
    q = c.wait_msg("ATTITUDE_QUATERNION")
    assert frames.euler_zyx_of_rotmat(frames.quat_wxyz_to_rotmat([q.q1, q.q2, q.q3, q.q4]))[2] == pytest.approx(0.5, abs=0.05)
    c.stream(c.for_sim_s(8.0), 30, "8 s of vehicle time at 0.5 m/s", vx=0.5, velocity=True, yaw=0.5)
    c.drain()
    assert c.wait_msg("LOCAL_POSITION_NED").vx == pytest.approx(0.5, abs=0.1)
    # body-frame velocity: forward along the 0.5 rad heading
    c.stream(c.for_sim_s(8.0), 30, "8 s of vehicle time, body frame", vx=0.4, velocity=True, yaw=0.5,
             frame=mavlink.MAV_FRAME_BODY_NED)
    c.drain()
    m = c.wait_msg("LOCAL_POSITION_NED")
    assert math.atan2(m.vy, m.vx) == pytest.approx(0.5, abs=0.15)
    assert c.set_mode(Px4Mode.RTL) == 0
    c.wait(lambda: not c.armed, 30, "RTL to land and disarm")
    x, y, _ = c.position()
    assert math.hypot(x, y) < 0.2
    assert c.landed_state() == mavlink.MAV_LANDED_STATE_ON_GROUND


def test_arming_refusals_and_force_disarm(vehicle):
    c, _ = vehicle
    c.arm_and_takeoff()
    assert c.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0) == mavlink.MAV_RESULT_DENIED  # in the air
    assert c.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196) == mavlink.MAV_RESULT_ACCEPTED  # forced
    assert c.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_DENIED  # falling: not landed
    assert any("not landed" in t for t in c.statustexts)
    c.wait(lambda: c.landed_state() == mavlink.MAV_LANDED_STATE_ON_GROUND, 10, "fell to the ground")
    assert c.command(mavlink.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)) == mavlink.MAV_RESULT_DENIED  # disarmed
    assert c.command(31999) == mavlink.MAV_RESULT_UNSUPPORTED


@pytest.mark.parametrize("vehicle", [["--battery-start", "0.12"]], indirect=True)
def test_arming_refused_with_a_low_battery(vehicle):
    c, _ = vehicle
    assert c.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_DENIED
    assert any("battery" in t.lower() for t in c.statustexts)


def test_offboard_loss_triggers_the_configured_failsafe(vehicle):
    c, _ = vehicle
    c.conn.mav.param_set_send(1, 1, b"COM_OBL_RC_ACT", struct.unpack("<f", struct.pack("<i", 4))[0],
                              mavlink.MAV_PARAM_TYPE_INT32)  # 4 = Land
    c.wait_msg("PARAM_VALUE", cond=lambda m: m.param_id == "COM_OBL_RC_ACT")
    c.arm_and_takeoff()
    c.setpoint(0.5, 0.0, -2.0)
    assert c.set_mode(Px4Mode.OFFBOARD) == 0
    c.stream(lambda: c.mode == Px4Mode.OFFBOARD, 3, "offboard", x=0.5, y=0.0, z=-2.0)
    c.wait_mode(Px4Mode.LAND, 5)  # setpoints stopped: after COM_OF_LOSS_T of simulated time
    assert any("Offboard setpoints lost" in t for t in c.statustexts)
    c.wait(lambda: not c.armed, 30, "landed and disarmed")


@pytest.mark.parametrize("vehicle", [["--battery-start", "0.16"]], indirect=True)
def test_battery_critical_returns_lands_and_disarms_at_home(vehicle):
    c, _ = vehicle
    c.set_param("COM_OF_LOSS_T", PATIENT_LOSS_S)
    c.arm_and_takeoff()
    c.setpoint(2.0, 1.0, -2.0)
    assert c.set_mode(Px4Mode.OFFBOARD) == 0
    c.stream(lambda: c.mode == Px4Mode.OFFBOARD, 3, "offboard", x=2.0, y=1.0, z=-2.0)
    c.stream(lambda: c.mode != Px4Mode.OFFBOARD, 60, "battery failsafe", x=2.0, y=1.0, z=-2.0)
    assert c.mode == Px4Mode.RTL, c.statustexts
    c.drain()
    battery = c.wait_msg("BATTERY_STATUS")
    assert battery.charge_state == mavlink.MAV_BATTERY_CHARGE_STATE_CRITICAL
    assert battery.battery_remaining <= 7 and battery.current_consumed > 0 and battery.voltages[0] < 65535
    assert any("Battery critical" in t for t in c.statustexts)
    c.wait(lambda: not c.armed, 40, "RTL landed and disarmed")
    x, y, _ = c.position()
    assert math.hypot(x, y) < 0.2


def upload(c: Client, items):
    c.drain()
    c.conn.mav.mission_count_send(1, 1, len(items), mavlink.MAV_MISSION_TYPE_MISSION)
    while True:
        m = c.wait_msg("MISSION_REQUEST_INT", cond=lambda m: True) if items else None
        if m is None:
            break
        c.conn.mav.send(items[m.seq])
        if m.seq == len(items) - 1:
            break
    return c.wait_msg("MISSION_ACK").type


def waypoint(c: Client, seq: int, north: float, east: float, alt: float, command=mavlink.MAV_CMD_NAV_WAYPOINT,
             frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
    lat, lon, _ = frames.ned_to_global([north, east, 0.0])
    return c.conn.mav.mission_item_int_encode(1, 1, seq, frame, command, 0, 1, 0, 0.3, 0, math.nan,
                                              int(lat * 1e7), int(lon * 1e7), alt, mavlink.MAV_MISSION_TYPE_MISSION)


def test_lost_items_are_requested_again_and_a_stalled_upload_is_cancelled(vehicle):
    """PX4's mission server: the awaited item is asked for again every 250 ms (simulated), and after
    five unanswered requests the upload is cancelled; a new upload then succeeds."""
    c, _ = vehicle
    items = [waypoint(c, 0, 0, 0, 2.0, mavlink.MAV_CMD_NAV_TAKEOFF), waypoint(c, 1, 1.5, 0, 2.0),
             waypoint(c, 2, 0, 0, 0, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)]
    c.drain()
    c.conn.mav.mission_count_send(1, 1, len(items), mavlink.MAV_MISSION_TYPE_MISSION)
    assert c.wait_msg("MISSION_REQUEST_INT").seq == 0
    c.conn.mav.send(items[0])  # then the ground station "loses" item 1 and goes away
    asked = [c.wait_msg("MISSION_REQUEST_INT").seq for _ in range(6)]
    assert asked == [1] * 6  # the first request and five re-requests
    assert c.wait_msg("MISSION_ACK", timeout=5).type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    assert upload(c, items) == mavlink.MAV_MISSION_ACCEPTED


def test_mission_upload_download_errors_and_flight(vehicle):
    c, _ = vehicle
    items = [waypoint(c, 0, 0, 0, 2.0, mavlink.MAV_CMD_NAV_TAKEOFF), waypoint(c, 1, 1.5, 0, 2.0),
             waypoint(c, 2, 1.5, 1.5, 2.5), waypoint(c, 3, 0, 0, 0, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)]
    assert upload(c, items) == mavlink.MAV_MISSION_ACCEPTED
    c.drain()
    c.conn.mav.mission_request_list_send(1, 1, mavlink.MAV_MISSION_TYPE_MISSION)
    assert c.wait_msg("MISSION_COUNT").count == 4
    c.conn.mav.mission_request_int_send(1, 1, 2, mavlink.MAV_MISSION_TYPE_MISSION)
    got = c.wait_msg("MISSION_ITEM_INT")
    assert (got.seq, got.x, got.y, got.z) == (2, items[2].x, items[2].y, pytest.approx(2.5))
    c.conn.mav.mission_ack_send(1, 1, 0, mavlink.MAV_MISSION_TYPE_MISSION)
    # out of sequence: the server asks again for the item it needs
    c.conn.mav.mission_count_send(1, 1, 2, mavlink.MAV_MISSION_TYPE_MISSION)
    assert c.wait_msg("MISSION_REQUEST_INT").seq == 0
    c.conn.mav.send(waypoint(c, 1, 1, 1, 2))
    assert c.wait_msg("MISSION_REQUEST_INT").seq == 0
    c.conn.mav.send(waypoint(c, 0, 1, 1, 2, frame=mavlink.MAV_FRAME_LOCAL_NED))
    assert c.wait_msg("MISSION_ACK").type == mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    c.conn.mav.mission_count_send(1, 1, 1, mavlink.MAV_MISSION_TYPE_MISSION)
    c.wait_msg("MISSION_REQUEST_INT")
    c.conn.mav.send(waypoint(c, 0, 1, 1, 2, command=mavlink.MAV_CMD_DO_SET_SERVO))
    assert c.wait_msg("MISSION_ACK").type == mavlink.MAV_MISSION_UNSUPPORTED
    c.conn.mav.mission_count_send(1, 1, 60000, mavlink.MAV_MISSION_TYPE_MISSION)
    assert c.wait_msg("MISSION_ACK").type == mavlink.MAV_MISSION_NO_SPACE
    c.conn.mav.mission_count_send(1, 1, 3, mavlink.MAV_MISSION_TYPE_FENCE)
    assert c.wait_msg("MISSION_ACK").type == mavlink.MAV_MISSION_UNSUPPORTED
    # the failed uploads left the accepted mission in place: fly it
    assert c.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert c.command(mavlink.MAV_CMD_MISSION_START, 0, 3) == 0
    reached = {c.wait_msg("MISSION_ITEM_REACHED", timeout=40).seq for _ in range(4)}
    assert reached == {0, 1, 2, 3}
    c.wait(lambda: not c.armed, 30, "mission RTL landed")
    c.conn.mav.mission_clear_all_send(1, 1, mavlink.MAV_MISSION_TYPE_MISSION)
    assert c.wait_msg("MISSION_ACK").type == mavlink.MAV_MISSION_ACCEPTED
    c.conn.mav.mission_request_list_send(1, 1, mavlink.MAV_MISSION_TYPE_MISSION)
    assert c.wait_msg("MISSION_COUNT").count == 0


@pytest.fixture
def key_file(tmp_path):
    path = tmp_path / "key.txt"
    path.write_text("correct horse battery staple")
    return path


def test_signing_rejects_unsigned_commands_and_persists_timestamps(processes, key_file):
    instance = next(_instances)
    state = processes.log_dir / "state"
    processes.start("sim", "sim_bridge", "--scenario", "open", "--speed", str(SPEED), "--instance", str(instance),
                    "--state-dir", str(state), "--signing-key", str(key_file))
    unsigned = Client.gcs(instance)  # heartbeats arrive (signed; pymavlink without a key still parses them)
    unsigned.conn.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
    with pytest.raises(AssertionError):
        unsigned.wait_msg("COMMAND_ACK", timeout=1.0)
    unsigned.conn.close()
    import hashlib
    signed = Client.gcs(instance, sysid=254)
    signed.conn.setup_signing(hashlib.sha256(b"correct horse battery staple").digest(), sign_outgoing=True)
    assert signed.command(mavlink.MAV_CMD_REQUEST_MESSAGE, 148) == 0
    wrong = Client.gcs(instance, sysid=253)
    wrong.conn.setup_signing(b"\x01" * 32, sign_outgoing=True)
    wrong.conn.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
    with pytest.raises(AssertionError):
        wrong.wait_msg("COMMAND_ACK", timeout=1.0)
    processes.stop()
    stamp = int((state / "signing-gcs.timestamp").read_text())
    assert stamp > (time.time() - 1420070400 - 60) * 1e5  # 10 us units since 2015, not reset


def test_tlog_is_readable_by_pymavlink(processes, tmp_path):
    instance = next(_instances)
    tlog = tmp_path / "flight.tlog"
    processes.start("sim", "sim_bridge", "--scenario", "open", "--speed", str(SPEED), "--instance", str(instance),
                    "--state-dir", str(tmp_path / "state"), "--tlog", str(tlog))
    c = Client.gcs(instance)
    c.command(mavlink.MAV_CMD_REQUEST_MESSAGE, 148)
    processes.stop()
    log = mavutil.mavlink_connection(str(tlog))
    kinds = set()
    while (m := log.recv_match()) is not None:
        kinds.add(m.get_type())
    assert {"HEARTBEAT", "COMMAND_LONG", "COMMAND_ACK", "AUTOPILOT_VERSION", "ATTITUDE"} <= kinds


def test_failure_injection_needs_sys_failure_en_and_a_failed_motor_is_cut_by_the_failure_detector(vehicle):
    """PX4's ``failure motor off -i 1``: refused until SYS_FAILURE_EN is 1; then the quad flips and the
    failure detector (FD_FAIL_R / FD_FAIL_P) cuts the motors rather than let it thrash."""
    c, _ = vehicle
    motor_off = (mavlink.FAILURE_UNIT_SYSTEM_MOTOR, mavlink.FAILURE_TYPE_OFF, 1)
    assert c.command(mavlink.MAV_CMD_INJECT_FAILURE, *motor_off) == mavlink.MAV_RESULT_DENIED
    c.conn.mav.param_set_send(1, 1, b"SYS_FAILURE_EN", struct.unpack("<f", struct.pack("<i", 1))[0],
                              mavlink.MAV_PARAM_TYPE_INT32)
    c.wait_msg("PARAM_VALUE", cond=lambda m: m.param_id == "SYS_FAILURE_EN")
    assert c.command(mavlink.MAV_CMD_INJECT_FAILURE, mavlink.FAILURE_UNIT_SENSOR_GPS,
                     mavlink.FAILURE_TYPE_OFF) == mavlink.MAV_RESULT_UNSUPPORTED  # no GPS to fail
    c.arm_and_takeoff()
    assert c.command(mavlink.MAV_CMD_INJECT_FAILURE, *motor_off) == mavlink.MAV_RESULT_ACCEPTED
    c.wait(lambda: not c.armed, 10, "the failure detector cutting the motors")
    assert any(t.startswith("Critical failure: ") for t in c.statustexts), c.statustexts
