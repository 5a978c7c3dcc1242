"""The simulator's flight record (``--flight-log``, format in :mod:`dotpaint.flight_log`): truth
beside what the autopilot believes, for reports and replays; nothing reads it during a run."""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from autopilot.hal import PoseSample
from dotpaint import frames
from dotpaint.flight_log import COLUMNS, PERIOD_S
from dotpaint.records import RecordFile


class FlightLog:
    def __init__(self, path: Path):
        path.parent.mkdir(parents=True, exist_ok=True)
        self._file = RecordFile(path)  # a full disk stops the record, not the flight
        self._writer = csv.writer(self._file)
        self._writer.writerow(COLUMNS)
        self._next_s = 0.0

    def due(self, time_s: float) -> bool:
        return time_s >= self._next_s - 1e-9

    def write(self, time_s: float, position_w: np.ndarray, r_w_flu: np.ndarray, truth_rho: np.ndarray,
              autopilot_pose: PoseSample, battery_fraction: float, armed: bool, mode: str) -> None:
        self._next_s = time_s + PERIOD_S
        estimate = frames.ned_to_rho(autopilot_pose.position_ned_m)
        self._writer.writerow([f"{time_s:.3f}", *(f"{v:.5f}" for v in position_w),
                               f"{frames.yaw_of_rotmat(r_w_flu):.5f}", *(f"{v:.5f}" for v in truth_rho),
                               *(f"{v:.5f}" for v in estimate), int(bool(autopilot_pose.valid)),
                               f"{battery_fraction:.4f}", int(armed), mode])

    def close(self) -> None:
        self._file.close()
