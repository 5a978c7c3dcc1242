"""``python -m sim_bridge.render``: the painted wall in 3D, rendered off-screen by MuJoCo (paper Figs. 12, 17).

The run's world (the scenario's wall, the placement, the drone on its pad)
with every paint mark as a dark disc on the surface and every desired dot as
a small grey sphere, seen from the room at an angle.  Needs an OpenGL
context without a display: ``MUJOCO_GL`` chooses it before MuJoCo is imported
(``dotpaint run`` starts this with EGL unless told otherwise); without one it
exits 3 saying why.
"""
from __future__ import annotations

import argparse
import csv
import os
import sys
from pathlib import Path


import mujoco
import numpy as np

from dotpaint.scenario import ScenarioError, load_scenario
from sim_bridge import world

MARK_RADIUS_M = 0.02  # the pad's print
DESIRED_RADIUS_M = 0.008
EXIT_NO_GL = 3


def read_points(dots_csv: Path) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """(desired, painted) points in R_w from a run's dots.csv."""
    desired, painted = [], []
    with open(dots_csv, newline="", encoding="utf-8") as f:
        for row in csv.DictReader(f):
            desired.append(np.array([float(row[f"ref_{a}_m"]) for a in "xyz"]))
            if row["painted"] == "1":
                painted.append(np.array([float(row[f"hit_{a}_m"]) for a in "xyz"]))
    return desired, painted


def _add_sphere(scene: mujoco.MjvScene, pos: np.ndarray, radius: float, rgba: tuple[float, ...],
                squash_y: float = 1.0) -> None:
    if scene.ngeom >= scene.maxgeom:
        return
    mujoco.mjv_initGeom(scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_ELLIPSOID,
                        np.array([radius, radius * squash_y, radius]), np.asarray(pos, float), np.eye(3).flatten(),
                        np.array(rgba, np.float32))
    scene.ngeom += 1


def render(scenario: str, gamma_deg: float | None, delta_x_m: float | None, delta_y_m: float | None, dots_csv: Path,
           out: Path,
           width: int = 960, height: int = 600) -> None:
    config = load_scenario(scenario).overridden("placement", gamma_deg=gamma_deg, delta_x_m=delta_x_m,
                                               delta_y_m=delta_y_m)
    wall = config.wall_geometry()
    model = mujoco.MjModel.from_xml_string(world.build_mjcf(world.Placement.from_section(config.placement), wall))
    model.vis.global_.offwidth, model.vis.global_.offheight = max(width, 640), max(height, 480)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    desired, painted = read_points(dots_csv)
    camera = mujoco.MjvCamera()
    xs = [p[0] for p in desired] or [0.0]
    camera.lookat[:] = [(min(xs) + max(xs)) / 2.0, 0.0, 1.2]
    camera.distance = max(3.5, 1.3 * (max(xs) - min(xs)) + 1.5)
    camera.azimuth, camera.elevation = 90.0 - 25.0, -12.0  # from the room (-y), turned 25 degrees
    with mujoco.Renderer(model, height, width) as renderer:
        renderer.update_scene(data, camera)
        for p in desired:
            _add_sphere(renderer.scene, p, DESIRED_RADIUS_M, (0.45, 0.45, 0.5, 1.0))
        for p in painted:
            _add_sphere(renderer.scene, p, MARK_RADIUS_M, (0.55, 0.05, 0.1, 1.0), squash_y=0.15)
        image = renderer.render()
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    plt.imsave(out, image)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sim_bridge.render", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", default="flat")
    p.add_argument("--gamma", type=float, help="degrees (default: the scenario's)")
    p.add_argument("--delta-x", type=float, help="m (default: the scenario's)")
    p.add_argument("--delta-y", type=float, help="m (default: the scenario's)")
    p.add_argument("--dots", type=Path, required=True, help="a run's dots.csv")
    p.add_argument("--out", type=Path, required=True, help="PNG to write")
    p.add_argument("--width", type=int, default=960)
    p.add_argument("--height", type=int, default=600)
    args = p.parse_args(argv)
    try:
        render(args.scenario, args.gamma, args.delta_x, args.delta_y, args.dots, args.out, args.width, args.height)
    except ScenarioError as exc:
        print(f"sim_bridge.render: error: {exc}", file=sys.stderr)
        return 2
    except (mujoco.FatalError, RuntimeError, AttributeError, ImportError) as exc:  # no OpenGL context here
        print(f"sim_bridge.render: no off-screen OpenGL (MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r}; egl needs "
              f"no display): {exc}", file=sys.stderr)
        return EXIT_NO_GL
    return 0


if __name__ == "__main__":
    sys.exit(main())
