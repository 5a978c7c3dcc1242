"""Builders of the telemetry messages the autopilot streams (PX4 field use)."""
from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink

from autopilot.commander import Commander
from autopilot.hal import BatterySample, ImuSample, PoseSample
from dotpaint import frames
from dotpaint.mavlink_udp import Payload, payload_encoder
from dotpaint.px4 import Px4Mode

SENSORS_PRESENT = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                   | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
                   | mavlink.MAV_SYS_STATUS_SENSOR_VISION_POSITION | mavlink.MAV_SYS_STATUS_GEOFENCE)
FIELDS_UPDATED_ACCEL_GYRO = 0x3F
# the streams due every few ticks, built straight into their payloads (dotpaint.mavlink_udp.Payload)
_HIGHRES_IMU = payload_encoder(mavlink.MAVLink_highres_imu_message)
_ATTITUDE = payload_encoder(mavlink.MAVLink_attitude_message)
_ATTITUDE_QUATERNION = payload_encoder(mavlink.MAVLink_attitude_quaternion_message)
_LOCAL_POSITION_NED = payload_encoder(mavlink.MAVLink_local_position_ned_message)
_SYSTEM_TIME = payload_encoder(mavlink.MAVLink_system_time_message)


def heartbeat(mav: mavlink.MAVLink, cmd: Commander) -> mavlink.MAVLink_message:
    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
    if cmd.mode in (Px4Mode.TAKEOFF, Px4Mode.LOITER, Px4Mode.MISSION, Px4Mode.RTL, Px4Mode.LAND, Px4Mode.OFFBOARD):
        base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED | mavlink.MAV_MODE_FLAG_AUTO_ENABLED
    if cmd.armed:
        base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    status = mavlink.MAV_STATE_ACTIVE if cmd.armed else mavlink.MAV_STATE_STANDBY
    return mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, base,
                                cmd.mode.custom_mode, status)


def highres_imu(imu: ImuSample) -> Payload:
    (ax, ay, az), (gx, gy, gz) = imu.accel_frd_mps2.tolist(), imu.gyro_frd_radps.tolist()  # 250 Hz: one call each
    return _HIGHRES_IMU(imu.time_us, ax, ay, az, gx, gy, gz, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                        imu.temperature_degc, FIELDS_UPDATED_ACCEL_GYRO, 0)


def attitude(pose: PoseSample, imu: ImuSample) -> Payload:
    roll, pitch, yaw = frames.euler_zyx_of_rotmat(pose.r_ned_from_frd)
    g = imu.gyro_frd_radps
    return _ATTITUDE(pose.time_us // 1000, roll, pitch, yaw, float(g[0]), float(g[1]), float(g[2]))


def attitude_quaternion(pose: PoseSample, imu: ImuSample) -> Payload:
    q = frames.rotmat_to_quat_wxyz(pose.r_ned_from_frd)
    g = imu.gyro_frd_radps
    return _ATTITUDE_QUATERNION(pose.time_us // 1000, *map(float, q), float(g[0]), float(g[1]), float(g[2]),
                                (0.0, 0.0, 0.0, 0.0))


def local_position_ned(pose: PoseSample) -> Payload:
    p, v = pose.position_ned_m, pose.velocity_ned_mps
    return _LOCAL_POSITION_NED(pose.time_us // 1000, *map(float, p), *map(float, v))


def extended_sys_state(mav: mavlink.MAVLink, cmd: Commander) -> mavlink.MAVLink_message:
    return mav.extended_sys_state_encode(mavlink.MAV_VTOL_STATE_UNDEFINED, int(cmd.landed))


def sys_status(mav: mavlink.MAVLink, battery: BatterySample) -> mavlink.MAVLink_message:
    return mav.sys_status_encode(SENSORS_PRESENT, SENSORS_PRESENT, SENSORS_PRESENT, 250,
                                 int(battery.voltage_v * 1000), int(battery.current_a * 100),
                                 int(round(battery.remaining_fraction * 100)), 0, 0, 0, 0, 0, 0)


def charge_state(fraction: float, params: dict[str, float]) -> int:
    if fraction <= params["BAT_EMERGEN_THR"]:
        return mavlink.MAV_BATTERY_CHARGE_STATE_EMERGENCY
    if fraction <= params["BAT_CRIT_THR"]:
        return mavlink.MAV_BATTERY_CHARGE_STATE_CRITICAL
    if fraction <= params["BAT_LOW_THR"]:
        return mavlink.MAV_BATTERY_CHARGE_STATE_LOW
    return mavlink.MAV_BATTERY_CHARGE_STATE_OK


def battery_status(mav: mavlink.MAVLink, battery: BatterySample, params: dict[str, float]) -> mavlink.MAVLink_message:
    cell_mv = int(battery.voltage_v * 1000 / battery.cell_count)
    voltages = [cell_mv] * battery.cell_count + [65535] * (10 - battery.cell_count)
    remaining_s = 0
    if battery.current_a > 0.1:
        capacity_left_mah = battery.consumed_mah / max(1e-6, 1.0 - battery.remaining_fraction) * battery.remaining_fraction \
            if battery.remaining_fraction < 1.0 else 0.0
        remaining_s = int(capacity_left_mah / 1000.0 / battery.current_a * 3600.0)
    return mav.battery_status_encode(0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO, 2500,
                                     voltages, int(battery.current_a * 100), int(battery.consumed_mah), -1,
                                     int(round(battery.remaining_fraction * 100)), remaining_s,
                                     charge_state(battery.remaining_fraction, params))


def home_position(mav: mavlink.MAVLink, cmd: Commander) -> mavlink.MAVLink_message:
    h = cmd.home_ned
    lat, lon, alt = frames.ned_to_global(h)
    q = frames.quat_wxyz_of_yaw(cmd.home_yaw_rad)
    return mav.home_position_encode(int(lat * 1e7), int(lon * 1e7), int(alt * 1000), float(h[0]), float(h[1]),
                                    float(h[2]), q, 0.0, 0.0, 0.0)


def global_position_int(mav: mavlink.MAVLink, pose: PoseSample, cmd: Commander) -> mavlink.MAVLink_message:
    """Local position seen from the fixed geodetic home (no GNSS on board, as PX4 SITL's fake one)."""
    p, v = pose.position_ned_m, pose.velocity_ned_mps
    lat, lon, alt = frames.ned_to_global(p)
    heading = int(math.degrees(frames.yaw_of_rotmat(pose.r_ned_from_frd)) % 360 * 100)
    return mav.global_position_int_encode(pose.time_us // 1000, int(lat * 1e7), int(lon * 1e7), int(alt * 1000),
                                          int((cmd.home_ned[2] - p[2]) * 1000), *(_int16(c * 100) for c in v), heading)


def _int16(x: float) -> int:
    """Saturated to the field (cm/s in GLOBAL_POSITION_INT): a runaway estimate once stopped the simulator
    with a struct.error while packing (an estimate beyond 327 m/s, seen after a tipped drone armed)."""
    return max(-32768, min(32767, int(x)))


def system_time(time_us: int) -> Payload:
    return _SYSTEM_TIME(0, time_us // 1000)


def autopilot_version(mav: mavlink.MAVLink) -> mavlink.MAVLink_message:
    caps = (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)
    return mav.autopilot_version_encode(caps, 0x010F0000, 0, 0, 0, bytes(8), bytes(8), bytes(8), 0, 0, 1)

