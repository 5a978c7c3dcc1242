"""The autopilot's failsafes and failure injection, as flight code, in simulated time: the position-loss
fallback (PX4's mode fallback to Land / Descend), the failure detector, the failure injector."""
import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from autopilot.commander import Commander, LandedState
from autopilot.failsafe import BatteryFailsafe, FailureDetector
from autopilot.failure_injection import FailureInjector
from autopilot.hal import BatterySample, ImuSample, PoseSample
from autopilot.params import ParamStore
from autopilot.vision_source import DEAD_RECKON_AFTER_S, VisionPositionSource
from dotpaint import frames
from dotpaint.px4 import Px4Mode

TICK_S = 0.004


def pose(t_s, z_m=-2.0, valid=True, vz_mps=0.0):
    return PoseSample(int(t_s * 1e6), np.array([0.0, 0.0, z_m]), np.array([0.0, 0.0, vz_mps]), np.eye(3), valid)


def flying_commander(mode=Px4Mode.OFFBOARD):
    """Armed and in the air at 2 m, in ``mode`` (offboard with a fresh hold setpoint)."""
    texts = []
    c = Commander(ParamStore(overrides={"COM_OF_LOSS_T": 60.0}), lambda severity, text: texts.append(text))
    c.step(0.0, pose(0.0, z_m=0.0))
    assert c.arm(0.0, True, False, 1.0, True) == mavlink.MAV_RESULT_ACCEPTED
    c.step(0.1, pose(0.1))
    assert c.landed == LandedState.IN_AIR
    c.offboard_setpoint(0.1, mavlink.MAV_FRAME_LOCAL_NED, 0x09F8, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0), 0.0, 0.0)
    assert c.set_mode(0.1, mode) == mavlink.MAV_RESULT_ACCEPTED
    c.low_thrust = False  # hovering (the node sets it from each control tick)
    return c, texts


@pytest.mark.parametrize("mode", [Px4Mode.OFFBOARD, Px4Mode.LOITER, Px4Mode.RTL])
def test_a_lost_position_falls_back_to_a_descent_after_com_pos_fs_delay_and_comes_back_with_it(mode):
    c, texts = flying_commander(mode)
    delay_s = c.params["COM_POS_FS_DELAY"]
    t = 0.2
    while t < 0.2 + delay_s - TICK_S:
        c.step(t, pose(t, valid=False))
        t += TICK_S
    assert c.mode == mode  # not yet: a short gap is ridden out on dead reckoning
    setpoint = c.step(t + TICK_S, pose(t + TICK_S, valid=False))
    assert c.mode == Px4Mode.LAND and c.fallback_from == mode
    assert "Failsafe: no local position, descending" in texts
    assert setpoint.position_ned_m is None  # no position to hold: brake and go down at the landing speed
    assert setpoint.velocity_ned_mps.tolist() == [0.0, 0.0, c.params["MPC_LAND_SPEED"]]
    assert c.set_mode(t, Px4Mode.RTL) == mavlink.MAV_RESULT_ACCEPTED and c.mode == Px4Mode.LAND  # asked meanwhile
    c.step(t + 0.1, pose(t + 0.1))
    assert c.mode == Px4Mode.RTL and c.fallback_from is None  # the asked-for mode came back with the position


def test_a_blind_descent_lands_on_low_thrust_and_no_vertical_movement_then_disarms():
    """Its dead-reckoned height drifts: touchdown is PX4's land detector's, low thrust and no vertical speed."""
    c, _ = flying_commander()
    t = 0.2
    while c.mode != Px4Mode.LAND:
        c.step(t, pose(t, valid=False, vz_mps=0.5))
        t += TICK_S
    for _ in range(500):  # descending at the landing speed: hover thrust
        c.step(t, pose(t, z_m=-1.0, valid=False, vz_mps=0.5))
        t += TICK_S
    assert c.landed == LandedState.IN_AIR
    c.low_thrust = True  # on the ground, the velocity loop winds the thrust down
    while c.armed and t < 10.0:
        c.step(t, pose(t, z_m=-1.0, valid=False, vz_mps=0.02))
        t += TICK_S
    assert c.landed == LandedState.ON_GROUND and not c.armed and c.fallback_from is None


def test_dead_reckoning_carries_the_velocity_through_a_vision_gap():
    """Vision stops while the vehicle accelerates upward at 1 m/s^2: after DEAD_RECKON_AFTER_S of extrapolation
    at the last vision velocity, the pose integrates the accelerometer."""
    source = VisionPositionSource()
    g = frames.STANDARD_GRAVITY_MPS2
    for k in range(50):  # still, on vision
        t = k * TICK_S
        source.on_vision(t, (0.0, 0.0, -1.0), (0.0, 0.0, -0.5), 0.0)
        source.on_imu(ImuSample(int(t * 1e6), np.array([0.0, 0.0, -g - 1.0]), np.zeros(3)))
    t_last = 49 * TICK_S
    k = 50
    while k * TICK_S < t_last + 0.6:  # 0.6 s without vision, still accelerating up (specific force g + 1)
        source.on_imu(ImuSample(int(k * TICK_S * 1e6), np.array([0.0, 0.0, -g - 1.0]), np.zeros(3)))
        k += 1
    p = source.pose((k - 1) * TICK_S)
    assert not p.valid
    integrated_s = 0.6 - DEAD_RECKON_AFTER_S
    assert p.velocity_ned_mps[2] == pytest.approx(-0.5 - integrated_s, abs=0.01)
    assert p.position_ned_m[2] == pytest.approx(-1.0 - 0.5 * 0.6 - 0.5 * integrated_s ** 2, abs=0.01)


def test_the_failure_detector_cuts_the_motors_after_its_trigger_time_beyond_the_limit():
    texts = []
    c, _ = flying_commander()
    detector = FailureDetector(c.params, c, lambda severity, text: texts.append(text))
    rolled = np.array(frames.rotmat_of_euler_zyx(math.radians(70.0), 0.0, 0.0))
    t = 1.0
    while t < 1.0 + c.params["FD_FAIL_R_TTRI"] - TICK_S:
        detector.update(t, rolled)
        t += TICK_S
    detector.update(t, np.eye(3))  # back within the limit: the trigger time starts again
    assert c.armed
    for _ in range(int(c.params["FD_FAIL_R_TTRI"] / TICK_S) + 2):
        t += TICK_S
        detector.update(t, rolled)
    assert not c.armed and texts == ["Critical failure: roll 70 deg, motors cut"]


def test_the_failure_injector_fails_what_it_supports_and_refuses_the_rest():
    failures = FailureInjector(ParamStore())
    assert failures.inject(mavlink.FAILURE_UNIT_SENSOR_GPS, mavlink.FAILURE_TYPE_OFF, 0) == mavlink.MAV_RESULT_UNSUPPORTED
    assert failures.inject(mavlink.FAILURE_UNIT_SENSOR_VIO, mavlink.FAILURE_TYPE_WRONG, 0) == mavlink.MAV_RESULT_UNSUPPORTED
    assert failures.inject(mavlink.FAILURE_UNIT_SYSTEM_MOTOR, mavlink.FAILURE_TYPE_OFF, 3) == mavlink.MAV_RESULT_ACCEPTED
    assert failures.motors(np.full(4, 0.5)).tolist() == [0.5, 0.5, 0.0, 0.5]
    assert failures.inject(mavlink.FAILURE_UNIT_SENSOR_GYRO, mavlink.FAILURE_TYPE_STUCK, 0) == mavlink.MAV_RESULT_ACCEPTED
    first = failures.imu(ImuSample(0, np.zeros(3), np.array([0.1, 0.0, 0.0])))
    later = failures.imu(ImuSample(4000, np.ones(3), np.array([0.9, 0.9, 0.9])))
    assert later.time_us == 4000 and later.gyro_frd_radps is first.gyro_frd_radps and later.accel_frd_mps2.tolist() == [1, 1, 1]
    vision = ((0.0, 0.0, -1.0), (0.0, 0.0, 0.0), 0.0)
    assert failures.vision(vision) == vision
    failures.inject(mavlink.FAILURE_UNIT_SENSOR_VIO, mavlink.FAILURE_TYPE_OFF, 0)
    assert failures.vision(vision) is None
    failures.inject(mavlink.FAILURE_UNIT_SENSOR_VIO, mavlink.FAILURE_TYPE_OK, 0)
    assert failures.vision(vision) == vision


@pytest.mark.parametrize("level,threshold,mode", [(2, "BAT_CRIT_THR", Px4Mode.RTL), (3, "BAT_EMERGEN_THR", Px4Mode.LAND)])
def test_a_battery_failed_wrong_reads_below_its_level_and_the_battery_failsafe_acts(level, threshold, mode):
    """PX4's failure injection: the pack reads just below the threshold SYS_FAIL_BAT_LVL selects, so that stage of
    the low-battery failsafe acts (COM_LOW_BAT_ACT 3: Return at critical, Land at emergency); the reading stays
    wrong after a swap, so the mission computer never sees a fresh pack (docs/reliability.md)."""
    c, texts = flying_commander()
    params = c.params
    params.set("SYS_FAIL_BAT_LVL", level)
    failures = FailureInjector(params)
    full = BatterySample(16.0, 5.0, 10.0, 0.93, 4)
    assert failures.battery(full) == full
    assert failures.inject(mavlink.FAILURE_UNIT_SYSTEM_BATTERY, mavlink.FAILURE_TYPE_WRONG, 0) == mavlink.MAV_RESULT_ACCEPTED
    wrong = failures.battery(full)
    assert wrong.remaining_fraction == pytest.approx(params[threshold] - 0.01) and wrong.voltage_v == full.voltage_v
    BatteryFailsafe(params, c, lambda severity, text: texts.append(text)).update(1.0, wrong.remaining_fraction)
    assert c.mode == mode


def test_the_vision_back_after_dead_reckoning_is_a_reset_that_moves_the_hold_with_it():
    """As EKF2's reset deltas and PX4's flight tasks: a hold stays where it physically was."""
    source = VisionPositionSource()
    g = frames.STANDARD_GRAVITY_MPS2
    still = np.array([0.0, 0.0, -g])
    for k in range(200):  # vision for the first 0.2 s, then 0.6 s without
        if k < 50:
            source.on_vision(k * TICK_S, (0.0, 0.0, -1.0), (0.0, 0.0, 0.0), 0.0)
        source.on_imu(ImuSample(int(k * TICK_S * 1e6), still, np.zeros(3)))
    assert source.position_resets == 0
    source.on_vision(200 * TICK_S, (0.05, 0.0, -1.0), (0.0, 0.0, 0.0), 0.0)  # 5 cm off the dead reckoning
    assert source.position_resets == 1 and source.last_reset_ned_m == pytest.approx([0.05, 0.0, 0.0], abs=1e-6)
    c, _ = flying_commander(Px4Mode.LOITER)
    hold = c.hold_ned.copy()
    c.position_reset(source.last_reset_ned_m)
    assert c.hold_ned == pytest.approx(hold + [0.05, 0.0, 0.0])
