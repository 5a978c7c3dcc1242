"""Choosing an estimator by name and by what the operator knows of the wall."""
from __future__ import annotations

from dotpaint.airframe import PAD_REACH_M
from dotpaint.choices import Estimator, WallModel, values
from mission.segments_best import BestSegmentsEstimator
from mission.segments_paper import PaperSegmentsEstimator
from mission.estimators import NoEstimator, PaperEstimator, RigidEstimate, WallEstimator, WallPlaneEstimator


def make_estimator(name: Estimator, initial: RigidEstimate, wall_model: WallModel = WallModel.FLAT,
                   projection: str = "viewer",
                   pad_reach_m: float = PAD_REACH_M, contact_sigma_m: float = 0.002) -> WallEstimator:
    """``wall_model`` is what the operator knows: a flat wall (section 4) or several flat
    segments of unknown angles (section 5, :mod:`mission.segments`)."""
    if name not in values(Estimator) or wall_model not in values(WallModel):
        raise ValueError(f"unknown estimator '{name}' or wall model '{wall_model}', choose from "
                         f"{values(Estimator)} and {values(WallModel)}")
    if name == Estimator.NONE:
        return NoEstimator(initial)
    if wall_model == WallModel.FLAT:
        return {Estimator.PAPER: PaperEstimator, Estimator.BEST: WallPlaneEstimator}[Estimator(name)](initial)
    if name == Estimator.PAPER:
        return PaperSegmentsEstimator(initial, projection, pad_reach_m)
    return BestSegmentsEstimator(initial, projection, pad_reach_m, contact_sigma_m)
