"""Lab: the position step response of each autopilot on the same vehicle (``results/step_response.md``).

``python -m tools.lab.step_response --px4-dir ../shared/px4-sitl --out results/step_response.md``: for the own
autopilot and for real PX4 (the airframe of sim_bridge/px4_romfs), the MuJoCo world without a wall and in the
ideal world (no gusts: the response, not the weather), ground-truth localisation, real time.  A client flies
as an offboard computer does (plain pymavlink): take-off, OFFBOARD hold at 2 m, then a 0.5 m step
along the local x axis and a 0.3 m step up; the autopilot's own LOCAL_POSITION_NED gives the response.
"""
from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path


from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from dotpaint.lifecycle import LAUNCHER_PID_ENV
from dotpaint.px4 import TYPE_MASK_POSITION_YAW, LinkPorts, Px4Mode, find_px4_dir
from tools.provenance import code_provenance

WALL_LIMIT_S = 120.0
TICK_S = 0.02
HOLD_ALTITUDE_M = 2.0
STEPS_M = (("x", 0, 0.5), ("z", 2, -0.3))  # (name, NED axis, step): z is down, -0.3 is up
RECORD_S = 6.0
SETTLE_BAND_M = 0.02


class OffboardClient:
    """A plain pymavlink client on the autopilot's API link, flying as an offboard computer does: commands
    answered by COMMAND_ACK and judged by HEARTBEAT, setpoints streamed every 20 ms."""

    def __init__(self, port: int):
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=1, source_component=191)
        self.armed = False
        self.mode: Px4Mode | None = None
        self.time_s = 0.0
        self.samples: list[tuple[float, tuple[float, float, float]]] = []  # LOCAL_POSITION_NED (time, x y z)

    def pump(self, seconds: float, setpoint_ned: tuple[float, float, float] | None = None) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            while (msg := self.conn.recv_match(blocking=False)) is not None:
                if msg.get_srcSystem() != 1 or msg.get_srcComponent() != 1:
                    continue
                if msg.get_type() == "HEARTBEAT":
                    self.armed, self.mode = bool(msg.base_mode & 128), Px4Mode.from_custom_mode(msg.custom_mode)
                elif msg.get_type() == "LOCAL_POSITION_NED":
                    self.time_s = msg.time_boot_ms * 1e-3
                    self.samples.append((self.time_s, (msg.x, msg.y, msg.z)))
            if setpoint_ned is not None:
                self.conn.mav.set_position_target_local_ned_send(
                    int(self.time_s * 1000), 1, 1, mavlink.MAV_FRAME_LOCAL_NED, TYPE_MASK_POSITION_YAW,
                    *setpoint_ned, 0, 0, 0, 0, 0, 0, 0.0, 0.0)
            time.sleep(TICK_S)

    def until(self, done, what: str, setpoint_ned=None, resend=None) -> None:
        """Until ``done()``, sending ``resend()`` every second meanwhile (a command not yet seen done)."""
        deadline = time.monotonic() + WALL_LIMIT_S
        next_send = 0.0
        while not done():
            if time.monotonic() > deadline:
                raise TimeoutError(f"{what}: not seen in {WALL_LIMIT_S:.0f} s")
            if resend is not None and time.monotonic() >= next_send:
                resend()
                next_send = time.monotonic() + 1.0
            self.pump(0.1, setpoint_ned)

    def command(self, command: int, *params: float) -> None:
        self.conn.mav.command_long_send(1, 1, command, 0, *(list(params) + [0.0] * 7)[:7])

    def close(self) -> None:
        self.conn.close()


@dataclass(frozen=True)
class StepMetrics:
    rise_s: float  # 10 % to 90 % of the step
    overshoot_pct: float
    settle_s: float  # into +-SETTLE_BAND_M for good
    final_error_m: float


def metrics(samples: list[tuple[float, float]], t0_s: float, start_m: float, step_m: float) -> StepMetrics:
    """Of one axis's (time, position) after a step at ``t0_s`` from ``start_m`` by ``step_m``."""
    after = [(t - t0_s, (p - start_m) / step_m) for t, p in samples if t >= t0_s]
    t10 = next(t for t, f in after if f >= 0.1)
    t90 = next(t for t, f in after if f >= 0.9)
    peak = max(f for _, f in after)
    band = SETTLE_BAND_M / abs(step_m)
    settle = next((t for k, (t, _) in enumerate(after) if all(abs(f - 1.0) <= band for _, f in after[k:])), float("nan"))
    return StepMetrics(t90 - t10, max(0.0, peak - 1.0) * 100.0, settle, abs(after[-1][1] - 1.0) * abs(step_m))


def fly_steps(port: int) -> dict[str, StepMetrics]:
    client = OffboardClient(port)
    try:
        client.until(lambda: client.mode is not None, "the autopilot's heartbeat")
        client.until(lambda: client.armed, "armed", resend=lambda: client.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1))
        client.until(lambda: client.samples and -client.samples[-1][1][2] > HOLD_ALTITUDE_M - 0.3, "take-off height",
                     resend=lambda: client.command(mavlink.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7))
        x, y, _ = client.samples[-1][1]
        hold = [x, y, -HOLD_ALTITUDE_M]
        client.pump(1.0, tuple(hold))
        main_mode, sub_mode = Px4Mode.OFFBOARD.value
        client.until(lambda: client.mode == Px4Mode.OFFBOARD, "OFFBOARD", tuple(hold),
                     resend=lambda: client.command(mavlink.MAV_CMD_DO_SET_MODE, 1 | 128, main_mode, sub_mode))
        client.pump(RECORD_S, tuple(hold))
        results = {}
        for name, axis, step in STEPS_M:
            start = hold[axis]
            hold[axis] += step
            t0 = client.time_s
            first = len(client.samples)
            client.pump(RECORD_S, tuple(hold))
            results[name] = metrics([(t, p[axis]) for t, p in client.samples[first:]], t0, start, step)
        client.until(lambda: not client.armed, "landed and disarmed",
                     resend=lambda: client.command(mavlink.MAV_CMD_NAV_LAND))
        return results
    finally:
        client.close()


def world(autopilot: str, instance: int, px4_dir: Path | None, state_dir: Path, log: Path) -> subprocess.Popen:
    extra = ["--autopilot", "px4", "--px4-dir", str(px4_dir)] if autopilot == "px4" else []
    return subprocess.Popen([sys.executable, "-m", "sim_bridge", "--scenario", "open", "--ideal", "--instance",
                             str(instance), "--state-dir", str(state_dir), *extra], stdout=open(log, "w"),
                            stderr=subprocess.STDOUT, env={**os.environ, LAUNCHER_PID_ENV: str(os.getpid())})


def render(results: dict[str, dict[str, StepMetrics]], command: str, commit: str) -> str:
    lines = ["# Position step response: the own autopilot and real PX4 on the same vehicle", "",
             f"Made by `{command}` at {commit} (one flight each, real time, the ideal world, gt). Steps from an OFFBOARD hold "
             f"at {HOLD_ALTITUDE_M:g} m, read from each autopilot's LOCAL_POSITION_NED; settled = within "
             f"{SETTLE_BAND_M * 100:g} cm for good.", "",
             "| autopilot | step | rise 10-90 % s | overshoot % | settled after s | error at the end cm |",
             "|---|---|---|---|---|---|"]
    for autopilot, steps in results.items():
        for (name, _, step), m in zip(STEPS_M, steps.values()):
            lines.append(f"| {autopilot} | {name} {step:+g} m | {m.rise_s:.2f} | {m.overshoot_pct:.0f} | "
                         f"{m.settle_s:.2f} | {m.final_error_m * 100:.1f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    os.environ["MAVLINK20"] = "1"  # before mavutil picks its dialect module: MAVLink 2 framing
    p = argparse.ArgumentParser(prog="python -m tools.lab.step_response", description=__doc__)
    p.add_argument("--px4-dir", help="PX4 SITL build folder (default $DOTPAINT_PX4_DIR)")
    p.add_argument("--instance", type=int, default=30)
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    px4_dir = find_px4_dir(args.px4_dir)
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for autopilot in ("own", "px4"):
            proc = world(autopilot, args.instance, px4_dir, Path(tmp) / autopilot, Path(tmp) / f"{autopilot}.log")
            try:
                results[autopilot] = fly_steps(LinkPorts.for_instance(args.instance).api_remote)
            finally:
                proc.terminate()
                proc.wait(10)
    code = code_provenance()
    commit = code["commit"][:9] + ("+dirty" if code["dirty"] else "")
    args.out.write_text(render(results, f"python -m tools.lab.step_response --px4-dir ../shared/px4-sitl --out {args.out}",
                               commit))
    print(args.out.read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
