"""What the painter is configured with, the phases it goes through, and the setpoints it asks for."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dotpaint.airframe import PAD_DIAMETER_M
from dotpaint.choices import Estimator, Localization


@dataclass(frozen=True)
class PainterConfig:
    standoff_m: float = 1.0  # Delta: waiting point distance before the target
    approach_speed_mps: float = 0.3
    # COM_OF_LOSS_T while flying at the wall, and otherwise (PX4's default): a mission computer that stalls there
    # leaves the approach's velocity setpoint pushing for this long before the autopilot holds (seen at 1 s: the
    # pad bounced along the wall, a dot painted twice)
    contact_offboard_loss_s: float = 0.2
    offboard_loss_s: float = 1.0
    hold_gain_per_s: float = 1.5  # x/z correction while approaching
    arrive_tolerance_m: float = 0.05
    arrive_speed_mps: float = 0.08
    arrive_yaw_tolerance_rad: float = math.radians(2.0)
    settle_time_s: float = 0.6
    retreat_distance_m: float = 0.3  # back-off before heading for the next dot
    approach_overshoot_m: float = 0.8  # give up if this far past the expected contact
    imu_interval_us: int = 4000  # HIGHRES_IMU requested at 250 Hz
    position_interval_us: int = 20000
    return_battery_fraction: float = 0.25  # the reserve: go home for a fresh pack before a dot would take it below
    full_battery_fraction: float = 0.95  # a swapped pack
    swap_timeout_s: float = 900.0  # give up waiting for the crew
    position_timeout_s: float = 30.0  # give up waiting, on the pad with a fresh pack, for the autopilot's position
    aim_pad: bool = False  # aim the pad, not the centre of gravity, through the attitude (mission/pad_lever.py)
    pad_lever_filter_s: float = 0.5
    # An approach whose pad is farther than ``abort_cross_track_m`` off the line when ``abort_decision_m`` from
    # the expected touch is broken off (None: never) and flown again from ``retreat_distance_m`` before the
    # touch; at most ``max_aborts_per_dot`` times a dot.
    abort_cross_track_m: float | None = None
    abort_decision_m: float = 0.10  # the velocity loop (4 /s) stops 0.3 m/s within ~8 cm: it never touches
    max_aborts_per_dot: int = 3


# ``best``'s painter, for moving air (the paper's painter keeps the defaults: it steers the centre of gravity
# back onto the approach line at 1.5 /s).  In turbulence the pad's error across the line at the touch is the
# autopilot's velocity integral chasing a changing drag: about (rate of change of the gust's acceleration) /
# (MPC_XY_VEL_I_ACC x hold gain) -- sigma_u sqrt(2) / tau_u x drag / mass = 0.07 m/s^3 at sigma_w = 1 m/s over
# 1.5 x 1.5 /s^2 is 3 cm, beside the 3.3 cm measured along the wall for none+gt --, so a stiffer cross-track
# hold shrinks it, up to where the loop meets the
# autopilot's own velocity bandwidth (MPC_XY_VEL_P_ACC = 4 /s).  Measured in the rough world, flat wall,
# gamma = 0, best+gt, seed 1 (RMSE, cm): defaults 5.07; hold 3 /s 3.18, with the pad aimed (mission/pad_lever.py)
# 2.70 (its z part 2.07 -> 1.36); 4.5 /s aimed 2.13; 6 /s 4.05 and 8 /s 13.2 (the along-wall loop rings).
# 4.5 /s keeps a margin of 1.3 in gain to the ringing; the same on the -15/0/+15 wall: 2.16.
# The last stretch, timed by the error: a touch predicted to miss by more than the pad's radius (its blot
# would not cover the dot's centre) is broken off 10 cm before the wall and flown again from 30 cm.  Measured in
# the rough world, best+gt, seed 1 / seed 2 (RMSE cm; simulated mission s): without it 2.24 / 2.50 (1481 /
# 1496 s); judged on the error now 1.97 / 2.10 (2047 / 2156 s); on the error carried on at its rate to the
# touch 1.65 / 1.80 (2677 / 2659 s), and the same without settling before a stretch flown again 1.79 / 1.60
# (2295 / 2283 s, about one break-off a dot: kept); gamma +15 1.86, wall -15/0/+15 1.88 (seed 1).  A touch while
# backing off is the dot's contact (mission/painter.py ``_breaking_off``): the break-off is decided where the
# estimate puts the wall 10 cm ahead, and the first dots of a segment whose angle no contact has measured yet
# may find it nearer (wall -10/0/-10, seed 1, 1de2de9: two such touches, then unrecorded stray marks).  Not in
# vo (:func:`painter_config`): there the wall the tracker's frame expects is centimetres off, and a break-off
# 10 cm before the expected touch touched the wall 18 times in one run (gamma 0, seed 1: stray marks).
BEST_PAINTER = {"aim_pad": True, "hold_gain_per_s": 4.5, "abort_cross_track_m": PAD_DIAMETER_M / 2.0}
# ``best`` on the tracker steers on the fused estimate, whose errors the loop feeds back: the autopilot's estimate
# in vo lags the truth by ~28 ms (gt: 4 ms) and errs by 1.4-1.7 cm (rough world, flat +10, seed 1), which takes
# phase margin (the loop already rings at 6 /s: 11.8 cm) and turns a stiffer hold into noise.  Chosen on the four
# random walls (results/random_walls/random-s7-*.toml, not the tables' walls), best+vo seed 1, mean RMSE (cm):
# 2.5 /s 4.29, 3.0 /s 3.93, 3.5 /s 3.87, 4.5 /s 4.41 (3.0 and 3.5 within one seed's noise of each other).  With
# the localiser's tilt states (mission/localizer.py, walk 0.004), whose estimate errs less but jitters more, 4.5 /s
# on the s7 walls 0 and 1: 5.30 and 4.83 against 3.96 and 3.84 at 3.5 /s: kept.
BEST_VO_HOLD_GAIN_PER_S = 3.5


def painter_config(estimator: Estimator, localization: Localization, **fields) -> PainterConfig:
    """The painter for an estimator and a localisation: ``best``'s (:data:`BEST_PAINTER`), whose break-off needs
    the touch's distance known to millimetres where the painter steers: ground truth, not vo."""
    best = dict(BEST_PAINTER) if estimator == Estimator.BEST else {}
    if best and localization != Localization.GT:
        best.pop("abort_cross_track_m")
        best["hold_gain_per_s"] = BEST_VO_HOLD_GAIN_PER_S
    return PainterConfig(**fields, **best)


@dataclass
class Setpoint:
    """Offboard setpoint in R_rho: position or velocity, with yaw psi; neither: hold where it is (NaN)."""

    psi_rad: float
    position_rho_m: np.ndarray | None = None
    velocity_rho_mps: np.ndarray | None = None


@dataclass(frozen=True)
class Hold:
    """Where OFFBOARD holds between approaches (R_rho) and with what yaw; ``backing_off``: a take-over's hold,
    backed off from the wall, from which the painting goes on through RETREAT."""

    position_rho_m: np.ndarray
    psi_rad: float
    backing_off: bool = False
