"""The simulated vehicle: MuJoCo physics behind the autopilot's HAL."""
from __future__ import annotations

import math

import mujoco
import numba
import numpy as np

from autopilot.hal import BatterySample, ImuSample, PoseSample
from dotpaint import frames
from dotpaint.scenario import DisturbancesSection, load_scenario
from dotpaint.wall import WallGeometry
from sim_bridge import world
from sim_bridge.battery import Battery, BatteryParams
from sim_bridge.disturbances import Disturbances
from sim_bridge.paint import PaintEvents, PaintRecorder
from sim_bridge.sensors import ImuModel, ImuNoise, with_errors

ROTOR_DRAG_NS_PER_M = 0.12  # linear rotor drag, N per m/s
CONTROL_DT_S = 0.004  # the autopilot's period: what step() is called with
AT_REST_M_S, AT_REST_RAD_S = 0.02, 0.05  # below these the drone lies still (a disarmed one falls faster)


class SimVehicle:
    """Implements :class:`autopilot.hal.VehicleHal`; owns the simulated clock.

    The ground-truth position source reports the pose in R_rho (the pose at
    start-up, paper's "GT" case) converted to LOCAL_NED.
    """

    def __init__(self, placement: world.Placement, seed: int, battery: BatteryParams, imu_noise: ImuNoise | None = None,
                 wall: WallGeometry | None = None,
                 ground_truth_source: bool = True, disturbances: DisturbancesSection | None = None):
        """``ground_truth_source=False`` (on-board localisation): the HAL offers no pose at all,
        so nothing in control or estimation can read ground truth.  ``disturbances``: the rough
        world's section (None or not enabled: the ideal world, whose numbers are exact)."""
        self.ground_truth_source = ground_truth_source
        self.placement = placement
        self.model = mujoco.MjModel.from_xml_string(world.build_mjcf(placement, wall))
        self.data = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, self.data)
        self.rng = np.random.default_rng(seed)
        self.imu_model = ImuModel(imu_noise or ImuNoise.from_section(load_scenario("flat").imu), self.rng)
        self.battery = Battery(battery)
        rough = disturbances is not None and disturbances.enabled
        # their own generator: the IMU's noise is the same draw in the ideal and the rough world
        self.disturbances = (Disturbances(disturbances, wall, CONTROL_DT_S, np.random.default_rng([seed, 3]),
                                          world.ARM_LENGTH_M) if rough else None)
        self.paint = PaintRecorder(at_centroid=rough and disturbances.paint_at_centroid)
        self._pad = self.model.geom("pad").id
        self._walls = {self.model.geom(name).id: name for name in world.wall_geom_names(wall)}
        self._body = self.model.body("drone").id
        accel_adr, gyro_adr = self.model.sensor("accel").adr[0], self.model.sensor("gyro").adr[0]
        if gyro_adr != accel_adr + 3:
            raise ValueError("the IMU expects the gyro's sensor data right after the accelerometer's")
        self._imu_slice = slice(accel_adr, accel_adr + 6)
        # views into MjData, made once: each attribute access of MjData makes a new array (250 Hz, several a step)
        self._xfrc_force = self.data.xfrc_applied[self._body, :3]  # written every step
        self._position_w = self.data.xpos[self._body]
        self._r_w_flu = self.data.xmat[self._body].reshape(3, 3)
        self._velocity_w = self.data.qvel[0:3]
        self._imu_flu = self.data.sensordata[self._imu_slice]
        self._actuator_force = self.data.actuator_force
        self._motor_gain = self.model.actuator_gainprm[:, 0]  # MjModel's, the same way
        self.origin_w = self._position_w.copy()  # O_rho: where R_rho starts
        self.gamma_rad = placement.gamma_rad
        self._ned_from_w = frames.ned_from_wall(self.gamma_rad)
        self._flu_to_frd_signs = frames.flu_to_frd(np.ones(3))  # the body flip as frames defines it, for the kernels
        self._imu_sum = np.zeros(6)
        self._motors = [0.0] * 4
        self._timestep_s = float(self.model.opt.timestep)
        self._contact_force = np.zeros(6)
        self._clock_changed()
        self._imu = self._measure_imu(self._imu_flu, 1)
        self._pose = self.true_pose_ned()

    # -- clock -------------------------------------------------------------
    def time_s(self) -> float:
        return float(self.data.time)

    def time_us(self) -> int:
        return self._time_us

    def _clock_changed(self) -> None:
        self._time_us = int(round(self.data.time * 1e6))  # read by every stream and check: computed once a step

    # -- HAL ---------------------------------------------------------------
    def read_imu(self) -> ImuSample:
        return self._imu

    def read_pose(self) -> PoseSample:
        if not self.ground_truth_source:
            raise RuntimeError("ground truth is for scoring only: this vehicle localises with vision")
        return self._pose

    def true_pose_ned(self) -> PoseSample:
        """Ground truth in R_rho as LOCAL_NED: the "GT" position source, and real PX4's external vision and truth."""
        position, velocity, r = np.empty(3), np.empty(3), np.empty((3, 3))  # new ones: a sample is kept by readers
        _pose_ned(self._ned_from_w, self._position_w, self.origin_w, self._velocity_w, self._r_w_flu,
                  self._flu_to_frd_signs, position, velocity, r)
        return PoseSample(self._time_us, position, velocity, r)

    def read_battery(self) -> BatterySample:
        return self.battery.sample()

    def write_motors(self, thrust_fraction) -> None:
        # floats first (one call): max/min on numpy scalars cost three times as much, at 250 Hz
        self._motors = [min(max(m, 0.0), 1.0) for m in np.asarray(thrust_fraction, dtype=float).tolist()]

    # -- stepping ----------------------------------------------------------
    def step(self, dt_s: float) -> PaintEvents:
        """Advance physics by ``dt_s``; sample the IMU; record paint (the marks begun and made final).

        Runs at 250 Hz: the Python around the two physics steps is a few
        calls; the arithmetic (rough-world forces, IMU, pose) is compiled
        (the pose is built only when a ground-truth position source exists).
        """
        d, m = self.data, self.model
        d.ctrl[:] = self._motors
        if self.disturbances is None:
            self._xfrc_force[:] = self._velocity_w * -ROTOR_DRAG_NS_PER_M
        else:  # drag on the air-relative velocity, the wall's suction, each motor's thrust factor on its gain
            self.disturbances.period_forces(self._position_w, self._velocity_w, self._actuator_force,
                                            ROTOR_DRAG_NS_PER_M, world.MAX_THRUST_PER_MOTOR_N, self._xfrc_force,
                                            self._motor_gain)
        nstep = max(1, int(round(dt_s / self._timestep_s)))
        events = PaintEvents()
        imu_sum = self._imu_sum
        for k in range(nstep):
            mujoco.mj_step(m, d)
            if k == 0:
                imu_sum[:] = self._imu_flu
            else:
                np.add(imu_sum, self._imu_flu, out=imu_sum)
            if d.ncon:  # without a contact there is no paint to record
                self.paint.observe(d.time, *self._pad_contact_w(), events=events)
        self.paint.finished(d.time, events)
        self._clock_changed()
        self.battery.drain(self._motors, dt_s)
        self._imu = self._measure_imu(imu_sum, nstep)
        if self.ground_truth_source:
            self._pose = self.true_pose_ned()
        return events

    def pad_gap_m(self) -> float:
        """The pad's distance to the nearest wall segment (negative: pressed into it); 1 m or more: far."""
        return min((mujoco.mj_geomDistance(self.model, self.data, self._pad, wall, 1.0, None) for wall in self._walls),
                   default=1.0)

    def _pad_contact_w(self) -> tuple[np.ndarray | None, str, float]:
        """Where the pad touches a wall segment, that segment's geom name and the normal force."""
        d = self.data
        for i in range(d.ncon):
            c = d.contact[i]
            for pad, other in ((c.geom1, c.geom2), (c.geom2, c.geom1)):
                if pad == self._pad and other in self._walls:
                    force = 1.0
                    if self.paint.at_centroid:
                        mujoco.mj_contactForce(self.model, d, i, self._contact_force)
                        force = float(self._contact_force[0])
                    return c.pos.copy(), self._walls[other], force
        return None, "", 0.0

    def _measure_imu(self, accel_gyro_flu_sum: np.ndarray, samples: int) -> ImuSample:
        """IMU sample from (accel, gyro) averaged over the sample interval (the sum of ``samples`` readings)."""
        m = np.empty(6)  # a new one: a sample is kept by readers
        _imu_frd(accel_gyro_flu_sum, float(samples), self.imu_model.bias6, self.imu_model.sigma6,
                 self.imu_model.next_noise(), self._flu_to_frd_signs, m)
        return ImuSample(self._time_us, m[:3], m[3:])

    def true_pose_w(self) -> tuple[np.ndarray, np.ndarray]:
        """Position and body-FLU attitude in R_w: for sensor models and scoring, never for control."""
        return self._position_w.copy(), self._r_w_flu.copy()

    def place_on_pad(self, dx_m: float, dy_m: float, dyaw_rad: float) -> None:
        """The ground crew puts the drone back on its pad after a swap, a little off."""
        q = self.data.qpos
        q[0], q[1], q[2] = self.origin_w[0] + dx_m, self.origin_w[1] + dy_m, self.origin_w[2]
        yaw = self.gamma_rad + dyaw_rad
        q[3:7] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
        self.data.qvel[:] = 0.0
        mujoco.mj_forward(self.model, self.data)
        self._pose = self.true_pose_ned()

    def at_rest(self) -> bool:
        """Ground truth, for the simulated ground crew: lying still, wherever it came down and however (on its
        legs, or tipped against the wall after a failsafe landing there)."""
        return bool(np.linalg.norm(self._velocity_w) < AT_REST_M_S and np.linalg.norm(self.data.qvel[3:6]) < AT_REST_RAD_S)


# typed: compiled (or loaded from the cache) at import, not at its first call in flight (README, "Speed")
@numba.njit("(float64[:], float64, float64[:], float64[:], float64[:], float64[:], float64[:])", cache=True)
def _imu_frd(accel_gyro_flu_sum, samples, bias6, sigma6, noise6, flu_to_frd_signs, m):
    """The measured (accel, gyro) of the mean reading, both flipped from body FLU to FRD, into ``m``.

    Outputs are the caller's arrays: an array made here costs more to hand back to Python than the sum."""
    with_errors(accel_gyro_flu_sum, samples, bias6, sigma6, noise6, m)
    for k in range(3):
        m[k] *= flu_to_frd_signs[k]
        m[k + 3] *= flu_to_frd_signs[k]


# typed: compiled (or loaded from the cache) at import, not at its first call in flight (README, "Speed")
@numba.njit("(float64[:, :], float64[:], float64[:], float64[:], float64[:, :], float64[:], float64[:], "
            "float64[:], float64[:, :])", cache=True)
def _pose_ned(ned_from_w, position_w, origin_w, velocity_w, r_w_flu, flu_to_frd_signs, position, velocity, r):
    """Ground truth in R_rho as LOCAL_NED, into the last three: ``A (p_w - O_rho)``, ``A v_w`` and ``A R_w_flu``
    with its body axes flipped to FRD (:func:`dotpaint.frames.ned_from_wall`)."""
    a = ned_from_w
    dx, dy, dz = position_w[0] - origin_w[0], position_w[1] - origin_w[1], position_w[2] - origin_w[2]
    for i in range(3):
        position[i] = a[i, 0] * dx + a[i, 1] * dy + a[i, 2] * dz
        velocity[i] = a[i, 0] * velocity_w[0] + a[i, 1] * velocity_w[1] + a[i, 2] * velocity_w[2]
        for j in range(3):
            r[i, j] = (a[i, 0] * r_w_flu[0, j] + a[i, 1] * r_w_flu[1, j] + a[i, 2] * r_w_flu[2, j]) * flu_to_frd_signs[j]
