"""``dotpaint sim --autopilot px4``: the MuJoCo world as a real PX4's simulator.

The same vehicle, wall, paint, rough world, battery, crew and tracker as with the own autopilot; the
flight code is PX4 SITL (:mod:`sim_bridge.px4_process`), reached through its simulator interface
(:mod:`sim_bridge.px4_link`).  Every 4 ms of simulated time the world sends HIL_SENSOR (the same IMU
model, and a barometer at 50 Hz), waits for PX4's HIL_ACTUATOR_CONTROLS of that step (lockstep: PX4's
clock is the world's), puts the four motor commands into the same motor and rotor model and steps.
Besides: the true pose as external vision ODOMETRY (gt, 50 Hz) and HIL_STATE_QUATERNION (the truth, PX4
logs it, 50 Hz) on the same connection; the pack's BATTERY_STATUS (10 Hz) on PX4's peripheral link,
as a MAVLink battery monitor reports it (PX4's own battery simulator is off); in vo, the tracker's
ODOMETRY straight to the mission computer's camera port, as a camera beside the companion computer.

The mission computer and the ground station talk to PX4 itself (its API and GCS links).  They run on
the wall clock, so the world runs at ``--speed`` times real time (PX4 scales its link-loss timeouts by it).
"""
from __future__ import annotations

import argparse
import math
import socket
import sys
import time

import numpy as np
import zenoh

from autopilot import telemetry
from autopilot.params import BY_NAME
from dotpaint import bus, frames
from dotpaint.mavlink_udp import new_parser, pack_message
from dotpaint.ports import Port
from dotpaint.px4 import AUTOPILOT_SYSID, LinkPorts
from sim_bridge.px4_link import Px4Gone, Px4SimulatorLink, mavlink
from sim_bridge.px4_process import Px4Process
from sim_bridge.sensors import Barometer
from sim_bridge.vehicle import CONTROL_DT_S
from sim_bridge.world_host import WorldHost

BARO_EVERY = 5  # steps: 50 Hz
VISION_EVERY = 5  # steps: external vision and truth at 50 Hz
BATTERY_EVERY = 25  # steps: 10 Hz
TEMPERATURE_DEGC = 20.0
CONTROLS_WAIT_S = 2.0  # wall clock without PX4's answer to a step: say so in the log (and keep waiting)
# BATTERY_STATUS.charge_state is the monitor's opinion only: PX4 judges the charge by its own BAT_*_THR
CHARGE_STATE_THRESHOLDS = {name: BY_NAME[name].default for name in ("BAT_LOW_THR", "BAT_CRIT_THR", "BAT_EMERGEN_THR")}
BATTERY_COMPID = 180  # MAV_COMP_ID_BATTERY: PX4 takes BATTERY_STATUS of its own system from another component


def px4_params(args: argparse.Namespace) -> dict[str, float]:
    """The scenario's part of PX4's parameters (the airframe has the vehicle's)."""
    return {"BAT1_CAPACITY": args.world.battery.capacity_mah}


class Px4Host(WorldHost):
    def __init__(self, args: argparse.Namespace, session: zenoh.Session):
        super().__init__(args, session, ground_truth_source=True)
        self.ports = LinkPorts.for_instance(args.instance)
        self.barometer = Barometer(np.random.default_rng([args.seed, 4]))
        self.link = Px4SimulatorLink(self.ports.px4_simulator)
        self.battery_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.battery_sock.bind(("127.0.0.1", self.ports.peripheral_remote))
        self.battery_mav = new_parser(AUTOPILOT_SYSID, BATTERY_COMPID)
        self.camera_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM) if self.tracker is not None else None
        self.px4 = Px4Process(args.px4_dir, args.state_dir / "px4", args.instance, self.ports, args.speed, px4_params(args))
        self._step = 0
        self._swaps_tracked = -1  # the first step starts the tracker
        self._sent_us = -1  # the last HIL_SENSOR's time

    def status_text(self, severity: int, text: str) -> None:
        print(f"dotpaint sim: {text}", flush=True)

    def run(self) -> None:
        self.link.accept(self.px4.alive)
        start_wall, start_sim = time.monotonic(), self.vehicle.time_s()
        while not self.stop:
            self._send_sensors()
            self._await_controls()
            controls = self.link.controls
            self.vehicle.write_motors(controls[:4] if self.link.armed else (0.0,) * 4)
            self.crew.step(self.link.armed)
            self.publish_paint(self.vehicle.step(CONTROL_DT_S))
            self.watch_pad_gap()
            self.log_flight(self.vehicle.true_pose_ned(), self.link.armed, "px4")
            self._step += 1
            ahead = (self.vehicle.time_s() - start_sim) / self.args.speed - (time.monotonic() - start_wall)
            if ahead > 0:
                time.sleep(ahead)

    def _send_sensors(self) -> None:
        v = self.vehicle
        imu = v.read_imu()
        k = self._step
        time_us = v.time_us() + int(CONTROL_DT_S * 1e6)  # PX4's clock starts above 0
        pose = v.true_pose_ned()
        pressure = self.barometer.pressure_hpa(-float(pose.position_ned_m[2])) if k % BARO_EVERY == 0 else None
        self.link.sensors(time_us, imu.accel_frd_mps2, imu.gyro_frd_radps, pressure, TEMPERATURE_DEGC)
        if k % VISION_EVERY == 0:
            self.link.send(_hil_state(self.link.mav, time_us, pose, imu))
            if self.tracker is None:
                self.link.send(_vision_odometry(self.link.mav, time_us, pose))
        if k % BATTERY_EVERY == 0:
            msg = telemetry.battery_status(self.battery_mav, v.read_battery(), CHARGE_STATE_THRESHOLDS)
            self.battery_sock.sendto(msg.pack(self.battery_mav), ("127.0.0.1", self.ports.peripheral_local))
        if self.tracker is not None:
            # tracking from the pad on, re-initialised after each battery swap: PX4 arms only with a position
            # (the own autopilot's tracker starts at arming), the step after a swap is its rising edge
            tracking = self.crew.swaps == self._swaps_tracked
            self._swaps_tracked = self.crew.swaps
            for msg in self.tracker.step(v, tracking):
                self.camera_sock.sendto(pack_message(self.tracker.mav, msg), ("127.0.0.1", self.ports.camera))
        self._sent_us = time_us

    def _await_controls(self) -> None:
        """Lockstep: the step's HIL_ACTUATOR_CONTROLS (PX4 answers once its modules ran on the step's
        sensors); before PX4's first answer (its modules still starting) the world goes on."""
        if self.link.controls_time_us < 0:
            self.link.receive(0.0)
            return
        waited_s, warned = 0.0, False
        while self.link.controls_time_us < self._sent_us and not self.stop:
            if self.link.receive(0.2):
                continue
            waited_s += 0.2
            if not self.px4.alive():
                raise Px4Gone("PX4 exited (see px4.log)")
            if waited_s >= CONTROLS_WAIT_S and not warned:
                print(f"dotpaint sim: PX4 has not answered the step at {self._sent_us} us for {waited_s:.0f} s",
                      flush=True)
                warned = True

    def close(self) -> None:
        self.px4.stop()
        self.link.close()
        self.battery_sock.close()
        if self.camera_sock is not None:
            self.camera_sock.close()
        super().close()


def _hil_state(mav, time_us: int, pose, imu):
    q = frames.rotmat_to_quat_wxyz(pose.r_ned_from_frd)
    lat, lon, alt = frames.ned_to_global(pose.position_ned_m)
    v = pose.velocity_ned_mps
    return mav.hil_state_quaternion_encode(
        time_us, [float(x) for x in q], *map(float, imu.gyro_frd_radps), int(lat * 1e7), int(lon * 1e7),
        int(alt * 1000), *(int(round(x * 100)) for x in v), 0, 0, 0, 0, 0)


def _vision_odometry(mav, time_us: int, pose):
    """The true pose as a motion-capture system's external vision: pose and velocity in LOCAL_NED, no
    covariance (PX4 takes EKF2_EVP_NOISE / EKF2_EVV_NOISE / EKF2_EVA_NOISE, the airframe's)."""
    q = frames.rotmat_to_quat_wxyz(pose.r_ned_from_frd)
    unknown = [math.nan] + [0.0] * 20
    return mav.odometry_encode(
        time_us, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_NED, *map(float, pose.position_ned_m),
        [float(x) for x in q], *map(float, pose.velocity_ned_mps), math.nan, math.nan, math.nan, unknown, unknown, 0,
        mavlink.MAV_ESTIMATOR_TYPE_VISION, 100)


def ports_bound(args: argparse.Namespace) -> list[Port]:
    """What this world and its PX4 bind (PX4's own UDP ports too: a PX4 of another run on this instance would
    take our world's place)."""
    ports = LinkPorts.for_instance(args.instance)
    return [Port("tcp", ports.px4_simulator, "PX4 simulator interface"),
            Port("udp", ports.peripheral_remote, "simulated peripherals"),
            Port("udp", ports.gcs_local, "PX4 GCS link"), Port("udp", ports.api_local, "PX4 API link"),
            Port("udp", ports.peripheral_local, "PX4 peripheral link")]


def main(args: argparse.Namespace) -> int:
    """After :func:`ports_bound` were found free (sim_bridge.main)."""
    with zenoh.open(bus.loopback_config(listen_port=args.zenoh_port)) as session:
        host = Px4Host(args, session)
        host.install_signals()
        try:
            host.run()
        except Px4Gone as exc:
            print(f"dotpaint sim: error: {exc}", file=sys.stderr)
            return 5
        finally:
            host.close()
    return 0
