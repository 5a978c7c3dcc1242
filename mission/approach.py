"""Where the drone waits for a dot, how it flies at it, and how a journal re-feeds an estimator.

For each dot (paper section 3.2) the waiting point is Q_i = P_i* - Delta d_i in R_rho, d_i the
estimator's approach direction (+y_rho in the paper); the approach flies along d_i at the approach
speed and, across it, back onto the line through Q_i.
"""
from __future__ import annotations

import numpy as np

from mission.estimators import WallEstimator
from mission.journal import JournalState
from mission.painter_types import PainterConfig
from mission.plan import PlannedDot


def waiting_point(estimator: WallEstimator, ref_w: np.ndarray, standoff_m: float) -> np.ndarray:
    return estimator.target_rho(ref_w) - standoff_m * estimator.approach_direction_rho(ref_w)


def approach_velocity(estimator: WallEstimator, ref_w: np.ndarray, position_rho_m: np.ndarray,
                      config: PainterConfig) -> np.ndarray:
    """Along the approach direction at the approach speed; across it, a P loop on the cross-track error."""
    direction = estimator.approach_direction_rho(ref_w)
    offset = waiting_point(estimator, ref_w, config.standoff_m) - position_rho_m
    cross = offset - (offset @ direction) * direction
    return config.approach_speed_mps * direction + config.hold_gain_per_s * cross


def replay_journal(saved: JournalState, estimator: WallEstimator, odometry_resets: bool) -> list[PlannedDot]:
    """The plan of a journaled mission, its contacts re-fed to ``estimator`` in painting order (a new
    odometry frame between sorties, and one more if a sortie began after the last contact)."""
    plan = [PlannedDot(d.index, d.kind, np.array(d.ref_w), seq) for d, seq in zip(saved.dots, saved.item_seqs)]
    sortie = None
    for index in saved.painted_order:
        state = saved.dots[index]
        if odometry_resets and sortie is not None and state.sortie != sortie:
            estimator.new_frame()
        sortie = state.sortie
        estimator.add_contact(plan[index].ref_w, np.array(state.contact_rho), state.contact_psi_rad or 0.0)
    if odometry_resets and sortie is not None and sortie != saved.sortie:
        estimator.new_frame()
    return plan
