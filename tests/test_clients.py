"""Real MAVLink clients against `dotpaint sim --scenario open`, its clock at SPEED x the wall clock
(as PX4 SITL with PX4_SIM_SPEED_FACTOR: the clients' own timeouts stay in wall-clock seconds)."""
import asyncio
import os
import subprocess
import sys
import time

import pytest
from pymavlink import mavutil

from dotpaint.px4 import LinkPorts

pytestmark = pytest.mark.xdist_group("test_clients")  # its module fixture runs once, on one worker

INSTANCE = 70
SPEED = 3.0


@pytest.fixture(scope="module")
def vehicle(tmp_path_factory):
    state = tmp_path_factory.mktemp("state")
    # DOTPAINT_CLIENTS_PX4=DIR: the same clients against real PX4 in the same world (how docs/px4.md's table of
    # differences was made; not in the suite: its clients expect the own autopilot where the two differ)
    px4 = ["--autopilot", "px4", "--px4-dir", os.environ["DOTPAINT_CLIENTS_PX4"]] if "DOTPAINT_CLIENTS_PX4" in os.environ else []
    proc = subprocess.Popen([sys.executable, "-m", "sim_bridge", "--scenario", "open", "--speed", str(SPEED),
                             "--instance", str(INSTANCE), "--state-dir", str(state), *px4],
                            stdout=open(state / "sim.log", "w"), stderr=subprocess.STDOUT)
    ports = LinkPorts.for_instance(INSTANCE)
    probe = mavutil.mavlink_connection(f"udpin:127.0.0.1:{ports.gcs_remote}")  # up once it is heard, not after a sleep
    try:
        assert probe.recv_match(type="HEARTBEAT", blocking=True, timeout=30) is not None, "the vehicle never spoke"
    finally:
        probe.close()
    yield ports
    proc.terminate()
    proc.wait(10)


async def wait_for(agen_factory, predicate, timeout_s: float):
    async def scan():
        async for value in agen_factory():
            if predicate(value):
                return value
    return await asyncio.wait_for(scan(), timeout_s)


def test_mavsdk_flies_arm_takeoff_offboard_rtl(vehicle):
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.offboard import OffboardAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
    from mavsdk.plugins.offboard import PositionNedYaw, VelocityNedYaw
    from mavsdk.plugins.telemetry import FlightMode, LandedState

    async def fly():
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(config) as mavsdk:
            await mavsdk.add_any_connection(f"udpin://127.0.0.1:{vehicle.api_remote}")
            system = await mavsdk.first_autopilot(timeout_s=10.0)
            assert system is not None and await system.is_connected()
            tel, action, offboard = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
            battery = await wait_for(tel.subscribe_battery, lambda b: b.remaining_percent == b.remaining_percent, 5)
            assert battery.remaining_percent > 90 and battery.voltage_v > 10
            imu = await wait_for(tel.subscribe_imu, lambda i: i.timestamp_us > 0, 5)
            assert imu.acceleration_frd.down_m_s2 == pytest.approx(-9.8, abs=0.5)
            await wait_for(tel.subscribe_landed_state, lambda s: s == LandedState.ON_GROUND, 5)
            await action.set_takeoff_altitude(2.5)
            assert await action.get_takeoff_altitude() == pytest.approx(2.5)
            await action.arm()
            await wait_for(tel.subscribe_armed, bool, 3)
            await action.takeoff()
            await wait_for(tel.subscribe_flight_mode, lambda m: m == FlightMode.HOLD, 15)
            pv = await wait_for(tel.subscribe_position_velocity_ned, lambda p: p.position.down_m < -2.4, 10)
            await offboard.set_position_ned(PositionNedYaw(1.0, 0.5, -2.0, 0.0))
            await offboard.start()
            await wait_for(tel.subscribe_flight_mode, lambda m: m == FlightMode.OFFBOARD, 3)
            # outcomes, not windows: how much flight a wall-clock second holds depends on the machine's load
            pv = await wait_for(tel.subscribe_position_velocity_ned, lambda p: (
                (p.position.north_m, p.position.east_m, p.position.down_m) == pytest.approx((1.0, 0.5, -2.0), abs=0.1)
                and (p.velocity.north_m_s, p.velocity.east_m_s, p.velocity.down_m_s) == pytest.approx((0.0,) * 3, abs=0.05)), 20)
            await offboard.set_velocity_ned(VelocityNedYaw(0.0, -0.5, 0.0, 0.0))
            pv = await wait_for(tel.subscribe_position_velocity_ned, lambda p: (
                (p.velocity.north_m_s, p.velocity.east_m_s, p.velocity.down_m_s) == pytest.approx((0.0, -0.5, 0.0), abs=0.1)), 10)
            assert abs(pv.position.down_m + 2.0) < 0.1  # at its height while it moves
            await offboard.stop()
            await action.return_to_launch()
            await wait_for(tel.subscribe_flight_mode, lambda m: m == FlightMode.RETURN_TO_LAUNCH, 3)
            await wait_for(tel.subscribe_armed, lambda a: not a, 40)
            pv = await wait_for(tel.subscribe_position_velocity_ned, lambda p: True, 2)
            assert abs(pv.position.north_m) < 0.2 and abs(pv.position.east_m) < 0.2
            # land from a hover, too
            await action.arm()
            await action.takeoff()
            await wait_for(tel.subscribe_in_air, bool, 10)
            await action.land()
            await wait_for(tel.subscribe_landed_state, lambda s: s == LandedState.ON_GROUND, 20)

    asyncio.run(fly())


def test_classic_grpc_mavsdk_sees_a_px4_quadrotor(vehicle):
    from mavsdk_grpc import System

    async def look():
        drone = System(port=50061)
        await drone.connect(system_address=f"udpin://127.0.0.1:{vehicle.gcs_remote}")
        async for state in drone.core.connection_state():
            if state.is_connected:
                break
        mode = await asyncio.wait_for(drone.telemetry.flight_mode().__anext__(), 5)
        armed = await asyncio.wait_for(drone.telemetry.armed().__anext__(), 5)
        battery = await asyncio.wait_for(drone.telemetry.battery().__anext__(), 5)
        drone._stop_mavsdk_server()
        return mode, armed, battery

    mode, armed, battery = asyncio.run(look())
    assert str(mode) == "HOLD" and armed is False and battery.remaining_percent > 0


def _sys_status_logged(tlog) -> list:
    """The SYS_STATUS MAVProxy has logged so far (its mav.tlog, being written: a torn last record is skipped)."""
    if not tlog.exists():
        return []
    log = mavutil.mavlink_connection(str(tlog))
    messages = []
    while (msg := log.recv_match(type="SYS_STATUS")) is not None:
        messages.append(msg)
    log.close()
    return messages


def test_mavproxy_detects_the_vehicle_and_its_mode(vehicle, tmp_path):
    """MAVProxy names the vehicle and its mode, and the SYS_STATUS it received pass its fence module's rule.

    No window of wall clock: the test goes on once MAVProxy has said both lines and logged two SYS_STATUS
    (mav.tlog).  Its fence module says "fence breach" when a SYS_STATUS's geofence health bit is clear
    (mavproxy_fence.py); the test applies that rule to the messages MAVProxy logged, because its "fence ..."
    lines themselves came incomplete (with the bit cleared on purpose: "fence present" and then nothing, in 3
    runs of 4, though four SYS_STATUS were logged)."""
    import selectors
    out = subprocess.Popen([sys.executable, "-m", "MAVProxy.mavproxy", f"--master=udpin:127.0.0.1:{vehicle.gcs_remote}",
                            "--non-interactive", f"--state-basedir={tmp_path}"],
                           stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    text = ""
    selector = selectors.DefaultSelector()
    selector.register(out.stdout, selectors.EVENT_READ)
    expected = ("Detected vehicle 1:1", "Mode LOITER")
    deadline = time.monotonic() + 30  # a bound on failure only: the test goes on once the evidence is there
    try:
        while time.monotonic() < deadline:
            if all(line in text for line in expected) and len(_sys_status_logged(tmp_path / "mav.tlog")) >= 2:
                break
            if selector.select(timeout=0.2):
                line = out.stdout.readline()
                if not line:
                    break
                text += line
    finally:
        out.terminate()
        text += out.communicate(timeout=10)[0]
    assert all(line in text for line in expected), text
    fence = mavutil.mavlink.MAV_SYS_STATUS_GEOFENCE
    statuses = _sys_status_logged(tmp_path / "mav.tlog")
    assert len(statuses) >= 2 and "fence breach" not in text
    for m in statuses:  # present, enabled and healthy, as MAVProxy's fence module reads them
        assert m.onboard_control_sensors_present & m.onboard_control_sensors_enabled \
            & m.onboard_control_sensors_health & fence == fence, m
