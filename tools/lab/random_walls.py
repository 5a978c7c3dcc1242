"""``python -m tools.lab.random_walls``: seeded random segmented walls as scenario files.

Walls no estimator was tuned on, for the generalisation check: write them,
then run them like Table 2, e.g.::

    python -m tools.lab.random_walls --count 6 --seed 1 --out runs/random_walls
    python -m tools.lab.campaign --table 2 --scenarios runs/random_walls/*.toml --cases best+gt best+vo
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from dotpaint.wall import WallGeometry, random_wall


def scenario_text(wall: WallGeometry, title: str) -> str:
    widths = ", ".join(f"{s.width_m:g}" for s in wall.segments)
    angles = ", ".join(f"{s.angle_deg:g}" for s in wall.segments)
    return (f"# dotpaint scenario: {title} (read over flat.toml)\n\n[placement]\ngamma_deg = 0.0\n\n"
            f"[wall]\nsegment_widths_m = [{widths}]\nsegment_angles_deg = [{angles}]\nmodel = \"segments\"\n")


def write_random_walls(out: Path, count: int, seed: int) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for k in range(count):
        wall = random_wall(np.random.default_rng([seed, k]))
        path = out / f"random-s{seed}-{k}.toml"
        path.write_text(scenario_text(wall, f"random wall {k} of seed {seed}"))
        paths.append(path)
    return paths


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tools.lab.random_walls", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--count", type=int, default=6)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--out", type=Path, default=Path("runs/random_walls"))
    args = p.parse_args(argv)
    for path in write_random_walls(args.out, args.count, args.seed):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
