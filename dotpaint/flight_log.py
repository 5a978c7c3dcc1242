"""The format of a run's ``flight.csv`` (written by the simulator, read by reports and replays).

One row per ``PERIOD_S`` of simulated time: the true pose in R_w, the truth
in the sortie's odometry frame R_rho (the frame the mission computer works
in: gt's fixed start frame, or the tracker's, reset each sortie), the
position the autopilot flies on (its LOCAL_POSITION_NED in R_rho: ground
truth in gt, external vision in vo), battery, armed state and mode.
"""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

PERIOD_S = 0.1
COLUMNS = ["time_s", "x_w_m", "y_w_m", "z_w_m", "yaw_w_rad", "x_rho_m", "y_rho_m", "z_rho_m",
           "est_x_rho_m", "est_y_rho_m", "est_z_rho_m", "est_valid", "battery_fraction", "armed", "mode"]


def read_flight_log(path: Path) -> dict[str, np.ndarray]:
    """Column name -> values (``mode`` as strings, the rest as floats)."""
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    return {name: np.array([r[name] for r in rows]) if name == "mode" else np.array([float(r[name]) for r in rows])
            for name in COLUMNS}
