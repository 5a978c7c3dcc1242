"""The named choices every process and parser shares, typed once: string enums, so their values travel on the
wire and on command lines as they are (``str(Localization.VO) == "vo"``) and compare equal to them."""
from __future__ import annotations

import enum


class Localization(enum.StrEnum):
    GT = "gt"  # ground truth in R_rho (the paper's GT case; with real PX4, external vision from the world)
    VO = "vo"  # the tracker model + the mission computer's EKF (the paper's PTAM case)


class Estimator(enum.StrEnum):
    NONE = "none"  # the nominal placement, never corrected
    PAPER = "paper"  # the paper's SVD fit and line set, as printed
    BEST = "best"  # the project's estimator


class WallModel(enum.StrEnum):
    """What the operator tells the mission computer of the wall."""

    FLAT = "flat"
    SEGMENTS = "segments"  # flat segments of unknown number and angles


class Autopilot(enum.StrEnum):
    OWN = "own"  # the project's PX4-like autopilot (autopilot/), in the simulator's process
    PX4 = "px4"  # a real PX4 SITL through its simulator interface


class ActionName(enum.StrEnum):
    """The mission computer's vehicle actions (mission/actions.py), by the name their outcome is asked by."""

    ARM = "arming"
    TAKEOFF = "takeoff"
    OFFBOARD = "offboard"
    RETURN = "return to launch"


def values(choice: type[enum.StrEnum]) -> list[str]:
    """For argparse's ``choices``: the values, in definition order."""
    return [c.value for c in choice]
