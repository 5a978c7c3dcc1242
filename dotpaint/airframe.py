"""What the operator and the mission computer know of the airframe: nominal values, one home.

The simulator's true airframe (sim_bridge/world.py) may differ; tests check that today they agree.
"""
from __future__ import annotations

PAD_REACH_M = 0.30  # centre of gravity to the pad's touching surface along +y_b (0.28 m boom + 2 cm pad)
PAD_DIAMETER_M = 0.04  # the paint pad's mark: closer dots overlap
HOME_HEIGHT_M = 0.04  # the centre of gravity's height on the home pad
