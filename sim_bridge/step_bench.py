"""``python -m sim_bridge.step_bench``: the physical limit of the simulator, as JSON.

Times bare ``mj_step`` of the very model ``dotpaint sim`` builds for a
scenario and ``SimVehicle.step`` of one 4 ms control period (physics, IMU,
pose, battery, paint), in the ideal world and in the scenario's rough one
(its disturbances: the default a run flies), with the drone in free flight 1 m above its pad at
about hover thrust (started again every simulated second, so it stays
there): the state of most of a mission.  ``tools.lab.bench_rtf`` reports the stack's speed against these.
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import mujoco
import numpy as np

from dotpaint.scenario import load_scenario
from sim_bridge import world
from sim_bridge.battery import BatteryParams
from sim_bridge.sensors import ImuNoise
from sim_bridge.vehicle import CONTROL_DT_S, SimVehicle

HOVER_FRACTION = 0.42  # about hover thrust: it drifts little within a second


def _vehicle(scenario_name: str, rough: bool) -> SimVehicle:
    scenario = load_scenario(scenario_name)
    return SimVehicle(world.Placement.from_section(scenario.placement), seed=1,
                      battery=BatteryParams(capacity_mah=scenario.battery.capacity_mah),
                      wall=scenario.wall_geometry() if scenario.world.walls else None,
                      imu_noise=ImuNoise.from_section(scenario.imu),
                      disturbances=scenario.disturbances if rough else None)


def _per_call_us(vehicle: SimVehicle, fn, calls: int, per_second: int) -> float:
    """Mean time of ``fn`` in microseconds, excluding the restart every ``per_second`` calls."""
    start_qpos = vehicle.data.qpos.copy()
    start_qpos[2] += 1.0
    total_s = 0.0
    for done in range(0, calls, per_second):
        vehicle.data.qpos[:] = start_qpos
        vehicle.data.qvel[:] = 0.0
        mujoco.mj_forward(vehicle.model, vehicle.data)
        vehicle.write_motors(np.full(4, HOVER_FRACTION))
        start = time.perf_counter()
        for _ in range(min(per_second, calls - done)):
            fn()
        total_s += time.perf_counter() - start
    return total_s / calls * 1e6


def measure(scenario_name: str, calls: int) -> dict:
    vehicle = _vehicle(scenario_name, rough=False)
    steps_per_s = int(round(1.0 / vehicle.model.opt.timestep))
    step_us = _per_call_us(vehicle, lambda: mujoco.mj_step(vehicle.model, vehicle.data), calls, steps_per_s)
    timestep_s = vehicle.model.opt.timestep
    result = {"scenario": scenario_name, "timestep_s": timestep_s, "mj_step_us": step_us,
              "mj_step_rtf": timestep_s / (step_us * 1e-6)}
    for world_name, rough in (("ideal", False), ("rough", True)):
        v = vehicle if not rough else _vehicle(scenario_name, rough=True)
        vehicle_us = _per_call_us(v, lambda v=v: v.step(CONTROL_DT_S), calls // 2, int(round(1.0 / CONTROL_DT_S)))
        result[f"vehicle_step_{world_name}_us"] = vehicle_us
        result[f"vehicle_step_{world_name}_rtf"] = CONTROL_DT_S / (vehicle_us * 1e-6)
    return result


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sim_bridge.step_bench", description=__doc__)
    p.add_argument("--scenario", default="flat")
    p.add_argument("--calls", type=int, default=20000)
    args = p.parse_args(argv)
    print(json.dumps(measure(args.scenario, args.calls)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
