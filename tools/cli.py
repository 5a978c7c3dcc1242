"""The ``dotpaint`` command: one entry point, one process per subcommand.

``sim`` and ``mission`` replace this process with ``python -m sim_bridge`` /
``python -m mission`` so that tools never import them (architecture rule).
"""
from __future__ import annotations

import os
import sys

SUBCOMMANDS = {
    "sim": ("module", "sim_bridge", "the MuJoCo vehicle with the virtual autopilot"),
    "mission": ("module", "mission", "the mission computer"),
    "gcs": ("module", "tools.gcs", "ground station: upload a drawing, start, follow"),
    "monitor": ("module", "tools.monitor", "live dot state from zenoh"),
    "run": ("module", "tools.run", "a whole mission end to end, with results"),
    "demo": ("module", "tools.demo", "the paper's estimator and best on the same wall and seed, side by side"),
    "report": ("module", "tools.run_report", "a run folder's report.html (again)"),
    "replay": ("module", "tools.replay", "a run folder as an MCAP file for Foxglove (3D, plots, timeline)"),
}


def usage() -> str:
    lines = ["usage: dotpaint {" + ",".join(SUBCOMMANDS) + "} [options]", "", "subcommands:"]
    lines += [f"  {name:<8} {help_}" for name, (_, _, help_) in SUBCOMMANDS.items()]
    lines.append("\n'dotpaint SUBCOMMAND --help' for its options.")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ("-h", "--help"):
        print(usage())
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in SUBCOMMANDS:
        print(f"dotpaint: unknown subcommand '{name}'\n\n{usage()}", file=sys.stderr)
        return 2
    _, module, _ = SUBCOMMANDS[name]
    os.execv(sys.executable, [sys.executable, "-m", module, *rest])
    return 0  # not reached


if __name__ == "__main__":
    sys.exit(main())
