"""``dotpaint replay RUN``: a run folder as an MCAP file for Foxglove (``replay.mcap``).

Why MCAP and Foxglove: Foxglove opens it as it is (desktop app or the
browser, drag and drop) with a 3D panel, plots and a timeline, it is the
format ROS 2 bags and many robotics logs already use, and its writer
(foxglove-sdk, 19 MB) and reader (mcap) install from PyPI; Rerun, the other
candidate, installs 540 MB.  Time is simulated time from the run's start.

Topics (frame ``world`` is R_w: x along the wall, y into it, z up):
- ``/tf``: world -> drone, the true pose (10 Hz, from flight.csv);
- ``/scene/world``: the wall segments and the home pad; ``/scene/drone``:
  the hull and the pad, locked to frame ``drone``;
- ``/scene/desired``: every desired dot; ``/scene/paint``: each paint mark
  (a pad contact with the wall) as it is made;
- ``/scene/trajectory/true`` and ``/scene/trajectory/estimated``: the flown
  path, one line per second; the estimate is the autopilot's position (the
  mission's localiser in vo), its error turned from R_rho into R_w by the
  placement angle;
- ``/scene/wall_model``: the mission's wall model (segments) or, for the
  paper's flat-wall estimator, its estimated wall, replaced at each update;
- ``/battery``, ``/vehicle`` and ``/mission`` (JSON, for plots): state of
  charge, armed and mode, phase and dots painted.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import foxglove
import numpy as np
from foxglove.channels import FrameTransformChannel, SceneUpdateChannel
from foxglove.messages import (Color, CubePrimitive, FrameTransform, LinePrimitive, LinePrimitiveLineType, Point3,
                               Pose, Quaternion, SceneEntity, SceneUpdate, SpherePrimitive, Timestamp, Vector3)

from dotpaint import wall as wall_geometry
from tools.run_report import RunRecord, estimated_flat_wall_w, load_run

WORLD = "world"
TRAJECTORY_CHUNK_S = 1.0
JSON_TOPICS = {  # topic -> (schema name, properties)
    "/battery": ("dotpaint.Battery", {"fraction": {"type": "number"}}),
    "/vehicle": ("dotpaint.Vehicle", {"armed": {"type": "boolean"}, "mode": {"type": "string"}}),
    "/mission": ("dotpaint.Mission", {"phase": {"type": "string"}, "dots_painted": {"type": "integer"},
                                      "sortie": {"type": "integer"}}),
}


def _json_channel(topic: str, context: foxglove.Context) -> foxglove.Channel:
    name, properties = JSON_TOPICS[topic]
    schema = foxglove.Schema(name=name, encoding="jsonschema",
                             data=json.dumps({"type": "object", "properties": properties}).encode())
    return foxglove.Channel(topic, schema=schema, message_encoding="json", context=context)


def _ns(time_s: float) -> int:
    return int(round(time_s * 1e9))


def _stamp(time_s: float) -> Timestamp:
    ns = _ns(time_s)
    return Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def _yaw_quaternion(yaw_rad: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw_rad / 2), w=math.cos(yaw_rad / 2))


def _pose(position, yaw_rad: float = 0.0) -> Pose:
    return Pose(position=Vector3(x=float(position[0]), y=float(position[1]), z=float(position[2])),
                orientation=_yaw_quaternion(yaw_rad))


def _color(r: float, g: float, b: float, a: float = 1.0) -> Color:
    return Color(r=r, g=g, b=b, a=a)


def _sphere(position, diameter_m: float, color: Color) -> SpherePrimitive:
    return SpherePrimitive(pose=_pose(position), size=Vector3(x=diameter_m, y=diameter_m, z=diameter_m), color=color)


def _line(points: np.ndarray, color: Color, thickness_px: float = 2.0) -> LinePrimitive:
    return LinePrimitive(type=LinePrimitiveLineType.LineStrip, pose=_pose((0, 0, 0)), thickness=thickness_px,
                         scale_invariant=True, points=[Point3(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in points],
                         color=color)


def _entity(entity_id: str, time_s: float, frame: str = WORLD, **primitives) -> SceneEntity:
    return SceneEntity(timestamp=_stamp(time_s), frame_id=frame, id=entity_id, **primitives)


def _world_entities(run: RunRecord) -> list[SceneEntity]:
    cubes = []
    vertices = run.wall.vertices_xy()
    for k, seg in enumerate(run.wall.segments):
        centre = vertices[k] + seg.width_m / 2 * seg.direction + 0.05 * seg.normal
        cubes.append(CubePrimitive(pose=_pose((centre[0], centre[1], wall_geometry.HEIGHT_M / 2), math.radians(-seg.angle_deg)),
                                   size=Vector3(x=seg.width_m, y=0.1, z=wall_geometry.HEIGHT_M),
                                   color=_color(0.9, 0.9, 0.85, 0.9)))
    d = run.placement
    pad = CubePrimitive(pose=_pose((d["delta_x_m"], d["delta_y_m"], 0.005)), size=Vector3(x=0.5, y=0.5, z=0.01),
                        color=_color(0.2, 0.5, 0.2))
    return [_entity("wall", 0.0, cubes=cubes), _entity("home_pad", 0.0, cubes=[pad])]


def _drone_entity() -> SceneEntity:
    hull = CubePrimitive(pose=_pose((0, 0, 0)), size=Vector3(x=0.24, y=0.24, z=0.06), color=_color(0.9, 0.4, 0.1))
    pad = _sphere((0, 0.28, 0), 0.04, _color(1.0, 0.9, 0.0))
    return SceneEntity(timestamp=_stamp(0.0), frame_id="drone", id="drone", frame_locked=True, cubes=[hull],
                       spheres=[pad])


def _estimated_w(run: RunRecord) -> np.ndarray:
    """The autopilot's position in R_w: the truth plus its error in R_rho turned by the placement angle
    (the tracker's frame in vo starts within a degree or two of it)."""
    f = run.flight
    error_rho = np.stack([f[f"est_{a}_rho_m"] - f[f"{a}_rho_m"] for a in "xyz"], axis=1)
    g = math.radians(run.placement["gamma_deg"])
    turn = np.array([[math.cos(g), -math.sin(g), 0.0], [math.sin(g), math.cos(g), 0.0], [0.0, 0.0, 1.0]])
    return np.stack([f["x_w_m"], f["y_w_m"], f["z_w_m"]], axis=1) + error_rho @ turn.T


def _wall_model_updates(run: RunRecord) -> list[tuple[float, SceneEntity]]:
    red = _color(0.85, 0.1, 0.1)
    updates = []
    for model in run.wall_models:
        lines = [_line(np.array([[*s.start_w[:2], h], [*s.end_w[:2], h]]), red, 3.0)
                 for s in model.segments for h in (0.3, 2.7)]
        updates.append((model.time_s, _entity("wall_model", model.time_s, lines=lines)))
    if not run.wall_models:
        v = run.wall.vertices_xy()
        xs = np.linspace(v[0, 0], v[-1, 0], 2)
        for e in run.estimates:
            xy = estimated_flat_wall_w(run, e, xs)
            lines = [_line(np.array([[*xy[0], h], [*xy[1], h]]), red, 3.0) for h in (0.3, 2.7)]
            updates.append((e.time_s, _entity("wall_model", e.time_s, lines=lines)))
    return updates


def write_replay(folder: Path, path: Path | None = None) -> Path:
    run = load_run(folder)
    if run.flight is None:
        raise FileNotFoundError(2, "no flight.csv", str(folder / "flight.csv"))
    path = path or folder / "replay.mcap"
    context = foxglove.Context()  # this file only: nothing else the process logs ends up in it
    with foxglove.open_mcap(path, allow_overwrite=True, context=context):
        tf = FrameTransformChannel("/tf", context=context)
        scene = {name: SceneUpdateChannel(f"/scene/{name}", context=context)
                 for name in ("world", "drone", "desired", "paint", "trajectory/true", "trajectory/estimated",
                              "wall_model")}
        battery, vehicle, mission = (_json_channel(topic, context) for topic in ("/battery", "/vehicle", "/mission"))
        f = run.flight
        events: list[tuple[float, int, callable]] = []  # (time, order, log call): the file in time order

        def at(time_s: float, log) -> None:
            events.append((time_s, len(events), log))

        at(0.0, lambda: scene["world"].log(SceneUpdate(entities=_world_entities(run)), log_time=0))
        at(0.0, lambda: scene["drone"].log(SceneUpdate(entities=[_drone_entity()]), log_time=0))
        grey = _color(0.45, 0.45, 0.5)
        at(0.0, lambda: scene["desired"].log(SceneUpdate(entities=[_entity("desired", 0.0, spheres=[
            _sphere(d["ref"], 0.015, grey) for d in run.dots])]), log_time=0))
        for i, t in enumerate(f["time_s"]):
            position, yaw = (f["x_w_m"][i], f["y_w_m"][i], f["z_w_m"][i]), f["yaw_w_rad"][i]
            at(t, lambda t=t, p=position, y=yaw: tf.log(FrameTransform(
                timestamp=_stamp(t), parent_frame_id=WORLD, child_frame_id="drone",
                translation=Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])), rotation=_yaw_quaternion(float(y))),
                log_time=_ns(t)))
            at(t, lambda t=t, i=i: battery.log({"fraction": float(f["battery_fraction"][i])}, log_time=_ns(t)))
            if i == 0 or f["mode"][i] != f["mode"][i - 1] or f["armed"][i] != f["armed"][i - 1]:
                at(t, lambda t=t, i=i: vehicle.log({"armed": bool(f["armed"][i] > 0.5), "mode": str(f["mode"][i])},
                                                   log_time=_ns(t)))
        true_w = np.stack([f["x_w_m"], f["y_w_m"], f["z_w_m"]], axis=1)
        estimated_w, valid = _estimated_w(run), f["est_valid"] > 0.5
        chunk = np.floor(f["time_s"] / TRAJECTORY_CHUNK_S).astype(int)
        for k in np.unique(chunk):
            idx = np.flatnonzero(chunk == k)
            idx = np.append(idx, idx[-1] + 1) if idx[-1] + 1 < len(chunk) else idx  # joined to the next line
            t_end = float(f["time_s"][idx[-1]])
            for name, points, color in (("trajectory/true", true_w[idx], _color(0.1, 0.4, 0.9)),
                                        ("trajectory/estimated", estimated_w[idx][valid[idx]], _color(0.9, 0.3, 0.1))):
                if len(points) >= 2:
                    entity = _entity(f"{k}", t_end, lines=[_line(points, color)])
                    at(t_end, lambda n=name, e=entity, t=t_end: scene[n].log(SceneUpdate(entities=[e]), log_time=_ns(t)))
        red = _color(0.55, 0.05, 0.1)
        for mark in run.marks:
            entity = _entity(f"mark{mark['mark']}", mark["time_s"], spheres=[_sphere(mark["pos_w"], 0.04, red)])
            at(mark["time_s"], lambda e=entity, t=mark["time_s"]: scene["paint"].log(SceneUpdate(entities=[e]),
                                                                                       log_time=_ns(t)))
        for t, entity in _wall_model_updates(run):
            at(t, lambda e=entity, t=t: scene["wall_model"].log(SceneUpdate(entities=[e]), log_time=_ns(t)))
        for s in run.statuses:
            at(s.time_s, lambda s=s: mission.log({"phase": s.phase, "dots_painted": s.dots_painted, "sortie": s.sortie},
                                                 log_time=_ns(s.time_s)))
        for _, _, log in sorted(events, key=lambda e: (e[0], e[1])):
            log()
    return path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="dotpaint replay", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", type=Path, help="a run folder (dotpaint run --out)")
    p.add_argument("--out", type=Path, help="MCAP file to write (default: RUN/replay.mcap)")
    args = p.parse_args(argv)
    try:
        print(write_replay(args.run, args.out))
    except FileNotFoundError as exc:
        print(f"dotpaint replay: error: {args.run}: {exc.filename} is missing", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
