"""``python -m mission.localizer_replay RUN_DIR``: a vo run's messages fed again through the mission's localiser,
with the attitude it rotates the IMU by taken from the autopilot (as the mission does) or from the tracker.

The run's ``flight.tlog`` holds what the mission computer heard: HIGHRES_IMU and ATTITUDE_QUATERNION from the
autopilot, ODOMETRY from the tracker (compid 197).  Replayed offline through :class:`OnboardLocalization` the
estimate is the run's own (same messages, same filter); the truth in the sortie's frame is ``flight.csv``'s,
interpolated to each estimate's time.  ``--attitude tracker``: the tracker's attitude at its image's time, carried
to the IMU sample's time by the gyro (what a visual-inertial tracker gives; the tracker model has no roll or pitch
error, so this is the best an attitude can do, not a sensor).  ``--estimator``: whose localiser (default: the run's;
``best``'s estimates the attitude's tilt error, the paper's takes it as is).  Prints the estimate's RMS error per
axis of R_rho and the range of its map scale.

What it cannot say: the replay is open loop (the vehicle flew on the original estimate), so it measures the
localiser's error, not what the dots would have been.
"""
from __future__ import annotations

import argparse
import collections
import enum
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink
from scipy.spatial.transform import Rotation

from dotpaint import frames
from dotpaint.choices import Estimator
from dotpaint.flight_log import read_flight_log
from mission.localizer import LocalizerParams, localizer_params
from mission.onboard_localization import OnboardLocalization
from mission.vehicle_state import VehicleState

GYRO_HISTORY_S = 0.5  # the tracker's latency (0.1 s) and more
SAMPLE_EVERY_S = 0.1


class AttitudeSource(enum.Enum):
    AUTOPILOT = "autopilot"
    TRACKER = "tracker"


@dataclass(frozen=True)
class ReplayError:
    rms_cm: tuple[float, float, float]  # x, y, z of R_rho, airborne
    mean_cm: tuple[float, float, float]
    scale_range: tuple[float, float]


def _rotation_of(rate_dt: np.ndarray) -> np.ndarray:
    """The rotation of a body turning by the vector ``rate_dt`` (rad)."""
    return Rotation.from_rotvec(rate_dt).as_matrix()


def replay(run_dir: Path, attitude: AttitudeSource, tilt_noise_rad: float = 0.0, seed: int = 1,
           params: LocalizerParams | None = None) -> ReplayError:
    """``tilt_noise_rad``: white roll and pitch error (1 sigma) added to each tracker attitude, drawn from ``seed``:
    what an attitude of that quality would give.  ``params``: the localiser's (default: the paper's)."""
    rng = np.random.default_rng(seed)
    log = mavutil.mavlink_connection(str(run_dir / "flight.tlog"), dialect="common")
    onboard, vehicle = OnboardLocalization(params), VehicleState()
    gyro: collections.deque = collections.deque()  # (time_s, dt_s, rate FRD)
    carried = None  # the tracker's attitude carried to the last IMU sample by the gyro
    tracker_r, tracker_time_s = None, -1.0
    last_imu_us, previous_s = -1, None
    estimates = []  # (time_s, position R_rho, scale)
    while (msg := log.recv_match(type=["HIGHRES_IMU", "ATTITUDE_QUATERNION", "ODOMETRY"])) is not None:
        kind = msg.get_type()
        if kind == "ODOMETRY":
            if msg.get_srcComponent() == mavlink.MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY:
                onboard.tracker(msg)
                tilt = np.append(rng.normal(0.0, tilt_noise_rad, 2), 0.0) if tilt_noise_rad > 0 else np.zeros(3)
                tracker_r = frames.quat_wxyz_to_rotmat(tuple(msg.q)) @ _rotation_of(tilt)
                tracker_time_s, carried = msg.time_usec * 1e-6, None
            continue
        if msg.get_srcComponent() != 1 or kind == "HIGHRES_IMU" and msg.time_usec <= last_imu_us:
            continue
        if kind == "ATTITUDE_QUATERNION" and attitude == AttitudeSource.TRACKER and tracker_r is not None:
            continue
        vehicle.update(msg)
        if kind != "HIGHRES_IMU":
            continue
        last_imu_us, time_s = msg.time_usec, msg.time_usec * 1e-6
        if attitude == AttitudeSource.TRACKER:  # the gyro carries the tracker's attitude; the autopilot's needs none
            if previous_s is not None:
                gyro.append((time_s, time_s - previous_s, np.array([msg.xgyro, msg.ygyro, msg.zgyro])))
            while gyro and gyro[0][0] < time_s - GYRO_HISTORY_S:
                gyro.popleft()
        previous_s = time_s
        if attitude == AttitudeSource.TRACKER and tracker_r is not None:
            if carried is None:  # a new tracker attitude: carried over the samples since its image
                carried = tracker_r
                for sample_s, dt_s, rate in gyro:
                    if sample_s > tracker_time_s:
                        carried = carried @ _rotation_of(rate * dt_s)
            elif gyro:
                carried = carried @ _rotation_of(gyro[-1][2] * gyro[-1][1])
            vehicle.update(mavlink.MAVLink_attitude_quaternion_message(0, *frames.rotmat_to_quat_wxyz(carried), 0.0,
                                                                        0.0, 0.0, [0.0] * 4))
        onboard.imu(msg, vehicle)
        loc = onboard.localizer
        if loc.reset_counter is not None and (not estimates or time_s - estimates[-1][0] >= SAMPLE_EVERY_S):
            estimates.append((time_s, frames.ned_to_rho(loc.position_ned), loc.scale))
    truth = read_flight_log(run_dir / "flight.csv")
    times = np.array([e[0] for e in estimates])
    airborne = np.interp(times, truth["time_s"], truth["z_w_m"]) > 0.3
    true_rho = np.column_stack([np.interp(times, truth["time_s"], truth[f"{a}_rho_m"]) for a in "xyz"])
    error_cm = 100.0 * (np.array([e[1] for e in estimates]) - true_rho)[airborne]
    scales = [e[2] for e in estimates]
    return ReplayError(tuple(np.sqrt((error_cm ** 2).mean(axis=0)).round(2)), tuple(error_cm.mean(axis=0).round(2)),
                       (min(scales), max(scales)))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m mission.localizer_replay", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", type=Path, help="a vo run's folder (flight.tlog, flight.csv)")
    p.add_argument("--attitude", choices=[a.value for a in AttitudeSource], nargs="+",
                   default=[a.value for a in AttitudeSource])
    p.add_argument("--tilt-noise-deg", type=float, default=0.0,
                   help="white roll and pitch error on each tracker attitude (1 sigma, seeded by --seed)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--estimator", type=Estimator, choices=[Estimator.PAPER, Estimator.BEST],
                   help="whose localiser (default: the run's, from its report.json)")
    args = p.parse_args(argv)
    estimator = args.estimator or Estimator(json.loads((args.run_dir / "report.json").read_text())["estimator"])
    for name in args.attitude:
        e = replay(args.run_dir, AttitudeSource(name), math.radians(args.tilt_noise_deg), args.seed,
                   localizer_params(estimator))
        print(f"{args.run_dir.name} {estimator} localiser, attitude {name} (tilt noise {args.tilt_noise_deg} deg): RMS x {e.rms_cm[0]:.2f} y {e.rms_cm[1]:.2f} z {e.rms_cm[2]:.2f} cm, "
              f"mean {e.mean_cm[0]:+.2f} {e.mean_cm[1]:+.2f} {e.mean_cm[2]:+.2f} cm, scale "
              f"{e.scale_range[0]:.4f}..{e.scale_range[1]:.4f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
