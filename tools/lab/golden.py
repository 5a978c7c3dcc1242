"""``python -m tools.lab.golden``: the golden runs, whose dots decide whether the project's flown results still hold.

Five short missions (a few dots each, seconds of wall time) that between them take the branches a result
depends on: the project's estimator on ground truth and on the drifting tracker, the paper's method in still
air, the paper's method on the tracker across battery swaps (its localiser, its frame resets), a segmented wall on
the tracker.  Their ``dots.csv`` files, hashed, are
the code's *behaviour*: committed in ``results/golden.json``, checked by the test suite, stamped by a
campaign on every run it makes (``tools.lab.campaign`` reuses a finished run when its stamp is the code's
behaviour now and its inputs are the same).  A change that keeps the five files byte-identical leaves every
flown result valid (a comment, a rename, a refactor); one that moves any of them says which, and what must
be flown again.

What it cannot see: a change that moves no golden run but moves another scene (another angle, a long
drawing, real PX4: ``results/px4.md`` is flown by PX4, not by the own autopilot).  Five scenes are a sample.

Byte-identical dots hold on one class of CPU: NumPy picks its SIMD kernels at run time (e.g. AVX-512 ones for
float64 transcendentals), and those may differ from the AVX2 ones in the last bit.  The fingerprints therefore
name the host class that made them (:func:`host_class`); on another class the runs are flown but not compared.
"""
from __future__ import annotations

import argparse
import concurrent.futures
import functools
import hashlib
import json
import platform
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from tools.lab.instances import allocate_instance
from tools.provenance import REPO, code_provenance

FINGERPRINTS = REPO / "results" / "golden.json"
FIRST_INSTANCE = 400  # tried upwards on this host (tools.lab.instances): clear of the suite's fixed instances
THREE_DOTS = ((0.5, 1.2), (-0.5, 1.0), (0.0, 1.5))
ACROSS_THREE_SEGMENTS = ((-1.3, 1.2), (-0.4, 1.0), (0.4, 1.5), (1.3, 1.2))
# what a moved fingerprint makes stale: every result flown by the own autopilot (results/README.md)
FLOWN_RESULTS = ("results/scorecard.md, table1.md, table2.md and scorecard_runs/ (python -m tools.lab.scorecard; "
                 "only the cases whose golden runs moved: tools.lab.campaign --cases CASE, then --render-only --also)",
                 "results/table2_fresco.md, random_walls.md, calibration.md, tracker_calibration.md (their headers)")


@dataclass(frozen=True)
class GoldenRun:
    name: str
    drawing: tuple[tuple[float, float], ...]
    run_args: tuple[str, ...]


GOLDEN_RUNS = (
    GoldenRun("best-gt", THREE_DOTS, ("--gamma", "10", "--estimator", "best", "--localization", "gt", "--seed", "1")),
    GoldenRun("best-vo", THREE_DOTS, ("--gamma", "10", "--estimator", "best", "--localization", "vo", "--seed", "1")),
    GoldenRun("paper-ideal", THREE_DOTS, ("--gamma", "-10", "--estimator", "paper", "--localization", "gt",
                                          "--seed", "2", "--ideal")),
    GoldenRun("paper-vo-sorties", THREE_DOTS, ("--estimator", "paper", "--localization", "vo", "--seed", "3",
                                               "--battery-capacity", "40", "--swap-time", "5")),
    GoldenRun("segmented-vo", ACROSS_THREE_SEGMENTS, ("--scenario", "wall3-m10-0-p10", "--estimator", "best",
                                                      "--localization", "vo", "--seed", "1")),
)


class GoldenRunFailed(RuntimeError):
    pass


def host_class() -> dict:
    """What decides whether this host's floats are the fingerprints' bit for bit: the machine and the SIMD kernels
    NumPy dispatches to here (numba compiles without fast-math, so its code rounds alike on any x86-64)."""
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__  # what np.show_runtime reads
    return {"machine": platform.machine(), "numpy_simd": [f for f in __cpu_dispatch__ if __cpu_features__.get(f)]}


def _fly_one(run: GoldenRun, root: Path, plots: bool) -> tuple[str, str]:
    """(name, sha256 of its dots.csv); a run that does not complete is an error, not a fingerprint.  Plots
    (the report's figures and replay) are made after the flight: they cannot move the dots."""
    drawing = root / f"{run.name}.csv"
    drawing.write_text("x_m,z_m\n" + "".join(f"{x},{z}\n" for x, z in run.drawing))
    out = root / run.name
    with allocate_instance(FIRST_INSTANCE, 200) as instance:
        proc = subprocess.run([sys.executable, "-m", "tools.cli", "run", *run.run_args, "--drawing", str(drawing),
                               "--instance", str(instance), "--out", str(out), "--quiet",
                               *([] if plots else ["--no-plots"])],
                              capture_output=True, text=True, timeout=600, cwd=REPO)
    if proc.returncode != 0:
        raise GoldenRunFailed(f"golden run {run.name} exited {proc.returncode}: {proc.stderr.strip()[-400:]}")
    return run.name, hashlib.sha256((out / "dots.csv").read_bytes()).hexdigest()


def fly(root: Path, jobs: int = 2, plots: frozenset[str] = frozenset()) -> dict[str, str]:
    """Every golden run into ``root`` (a folder each, by name), ``jobs`` at once, those named in ``plots`` with
    their report's figures: {name: sha256 of dots.csv}."""
    with concurrent.futures.ThreadPoolExecutor(jobs) as pool:
        return dict(sorted(pool.map(lambda run: _fly_one(run, root, run.name in plots), GOLDEN_RUNS)))


def behaviour(fingerprints: dict[str, str]) -> str:
    """One name for the code's behaviour: the hash of the golden runs' fingerprints (what a campaign stamps)."""
    return hashlib.sha256(json.dumps(fingerprints, sort_keys=True).encode()).hexdigest()


def committed() -> dict:
    """``results/golden.json``: the fingerprints, their behaviour, the command and commit that made them."""
    if not FINGERPRINTS.exists():
        raise SystemExit(f"golden: no {FINGERPRINTS.relative_to(REPO)}: make it with python -m tools.lab.golden --update")
    return json.loads(FINGERPRINTS.read_text())


def moved(now: dict[str, str], then: dict[str, str]) -> list[str]:
    """The golden runs whose dots differ (or that one side lacks)."""
    return sorted(name for name in set(now) | set(then) if now.get(name) != then.get(name))


@functools.lru_cache(maxsize=1)
def flown_behaviour() -> str:
    """The behaviour of the code as it is (the golden runs flown now, in a temporary folder; once a process)."""
    with tempfile.TemporaryDirectory(prefix="dotpaint-golden-") as root:
        return behaviour(fly(Path(root)))


def add_golden_argument(parser: argparse.ArgumentParser) -> None:
    """The lab's ``--golden``: how a campaign learns the code's behaviour, which decides what runs still hold."""
    parser.add_argument("--golden", choices=["fly", "committed"], default="fly",
                        help="the code's behaviour, which decides which finished runs still hold: fly the golden "
                             "runs now (seconds), or trust results/golden.json (committed code: the suite checks it)")


def behaviour_by(golden: str) -> str:
    """The code's behaviour, as ``--golden`` says to learn it."""
    return committed()["behaviour"] if golden == "committed" else flown_behaviour()


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m tools.lab.golden", description=__doc__.splitlines()[0])
    p.add_argument("--update", action="store_true",
                   help="write the fingerprints flown now into results/golden.json (after a behaviour change)")
    p.add_argument("--keep", metavar="DIR", help="fly into DIR and keep the runs (default: a temporary folder)")
    p.add_argument("--jobs", type=int, default=2, help="golden runs at once")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="dotpaint-golden-") as tmp:
        root = Path(args.keep) if args.keep else Path(tmp)
        root.mkdir(parents=True, exist_ok=True)
        try:
            now = fly(root, args.jobs)
        except GoldenRunFailed as exc:
            print(f"golden: {exc}", file=sys.stderr)
            return 1
    if args.update:
        code = code_provenance()
        FINGERPRINTS.write_text(json.dumps({
            "command": "python -m tools.lab.golden --update", "commit": code["commit"], "dirty": code["dirty"],
            "behaviour": behaviour(now), "host": host_class(), "runs": {run.name: {"run_args": list(run.run_args),
                                                             "drawing": [list(p) for p in run.drawing],
                                                             "dots_sha256": now[run.name]} for run in GOLDEN_RUNS},
        }, indent=2) + "\n")
        print(f"golden: {FINGERPRINTS.relative_to(REPO)} written, behaviour {behaviour(now)[:12]}")
        return 0
    fingerprints, here = committed(), host_class()
    if here != fingerprints.get("host"):
        print(f"golden: the fingerprints were made on {fingerprints.get('host')}, this host is {here}: its "
              "dots are not comparable bit for bit (flown to completion only)", file=sys.stderr)
        return 0
    then = {name: run["dots_sha256"] for name, run in fingerprints["runs"].items()}
    changed = moved(now, then)
    if not changed:
        print(f"golden: the {len(now)} golden runs fly the committed dots (behaviour {behaviour(now)[:12]}): "
              "every flown result holds")
        return 0
    print(f"golden: behaviour moved, golden runs {', '.join(changed)} paint other dots. Stale until flown again:\n  "
          + "\n  ".join(FLOWN_RESULTS) + "\nthen: python -m tools.lab.golden --update", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
