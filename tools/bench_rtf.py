"""``python -m tools.bench_rtf``: real-time factor of the whole multi-process stack.

Runs ``dotpaint run`` (lockstep, all processes on loopback) for each
localisation and prints simulated time, wall time and their ratio.  A
benchmark, not a test: run it on an idle machine.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tools.bench_rtf", description=__doc__)
    p.add_argument("--drawing", help="drawing CSV (default: the 140-dot drawing)")
    p.add_argument("--localizations", nargs="+", default=["gt", "vo"])
    p.add_argument("--instance", type=int, default=5)
    args = p.parse_args(argv)
    print(f"{'localization':<13}{'sim_s':>8}{'wall_s':>8}{'RTF':>7}{'dots':>6}")
    for loc in args.localizations:
        with tempfile.TemporaryDirectory() as tmp:
            cmd = [sys.executable, "-m", "tools.run", "--localization", loc, "--instance", str(args.instance),
                   "--out", tmp, "--quiet"] + (["--drawing", args.drawing] if args.drawing else [])
            subprocess.run(cmd, check=False)
            r = json.loads((Path(tmp) / "report.json").read_text())
            print(f"{loc:<13}{r['sim_time_s']:8.0f}{r['wall_time_s']:8.1f}{r['real_time_factor']:7.1f}{r['dots_painted']:6d}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
