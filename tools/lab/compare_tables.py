"""``python -m tools.lab.compare_tables NEW OLD``: which cells of a campaign moved, and by how much.

NEW and OLD are campaign ``results.json`` files (or the folders that hold them; ``results/scorecard_runs/tableN/results.json``
is one).  For every (row, case) in both: the mean ± std over seeds of each, the change, and whether it
is larger than OLD's spread (the seed-to-seed std: a move inside it says nothing), then how many runs
painted byte-identical ``dots.csv`` where both run folders are at hand.  A re-flown table is quoted
with this list: every cell that moved by more than its spread, and why.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path


def results_file(path: Path) -> Path:
    """A campaign's results.json: ``path`` itself, or the one in the folder ``path``."""
    return path / "results.json" if path.is_dir() else path


def load(path: Path) -> list[dict]:
    return json.loads(results_file(path).read_text())


def cells(results: list[dict]) -> dict[tuple[str, str], dict[int, float]]:
    """(row, case): {seed: RMSE cm}."""
    out: dict[tuple[str, str], dict[int, float]] = {}
    for r in results:
        if r.get("rmse_cm") is not None:
            out.setdefault((r["row"], r["case"]), {})[r["seed"]] = r["rmse_cm"]
    return out


def spread(values: list[float]) -> float:
    return statistics.stdev(values) if len(values) > 1 else 0.0


def compare(new: list[dict], old: list[dict]) -> list[dict]:
    """One entry per cell with seeds in both, in OLD's order: the change of the mean over the seeds both
    have (a campaign still flying has some), against the spread of all of OLD's seeds."""
    new_cells, rows = cells(new), []
    for key, old_by_seed in cells(old).items():
        seeds = sorted(set(new_cells.get(key, {})) & set(old_by_seed))
        if not seeds:
            continue
        old_values, new_values = [old_by_seed[s] for s in seeds], [new_cells[key][s] for s in seeds]
        change, old_spread = statistics.mean(new_values) - statistics.mean(old_values), spread(list(old_by_seed.values()))
        rows.append({"row": key[0], "case": key[1], "seeds": seeds, "old": old_values, "new": new_values,
                     "change_cm": change, "moved": abs(change) > old_spread, "old_spread_cm": old_spread})
    return rows


def identical_dots(new_dir: Path, old_dir: Path) -> tuple[int, int]:
    """(byte-identical, compared): run folders with a dots.csv on both sides."""
    same = compared = 0
    for dots in sorted(new_dir.glob("*/dots.csv")):
        other = old_dir / dots.parent.name / "dots.csv"
        if other.exists():
            compared += 1
            same += dots.read_bytes() == other.read_bytes()
    return same, compared


def render(rows: list[dict]) -> str:
    def cell(values):
        return f"{statistics.mean(values):.2f} ± {spread(values):.2f}"
    lines = ["| row | case | seeds | old (cm) | new (cm) | change (cm) | old spread (cm) | beyond it |",
             "|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r['row']} | {r['case']} | {', '.join(map(str, r['seeds']))} | {cell(r['old'])} | {cell(r['new'])} | "
              f"{r['change_cm']:+.2f} | {r['old_spread_cm']:.2f} | {'yes' if r['moved'] else ''} |" for r in rows]
    moved = sum(r["moved"] for r in rows)
    return "\n".join(lines) + f"\n\n{moved} of {len(rows)} cells moved by more than their old spread.\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tools.lab.compare_tables", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("new", type=Path, help="the new campaign's results.json or folder")
    p.add_argument("old", type=Path, help="the table it replaces: results.json, tableN_runs.json or a folder")
    p.add_argument("--dots", type=Path, metavar="DIR", help="the old run folders, to count byte-identical dots.csv "
                   "(default: OLD, when it is a folder)")
    args = p.parse_args(argv)
    for path in (args.new, args.old):
        if not results_file(path).is_file():
            print(f"tools.lab.compare_tables: error: {path}: no results.json there", file=sys.stderr)
            return 2
    print(render(compare(load(args.new), load(args.old))), end="")
    old_dir = args.dots or (args.old if args.old.is_dir() else None)
    if args.new.is_dir() and old_dir is not None:
        same, compared = identical_dots(args.new, old_dir)
        print(f"dots.csv byte-identical in {same} of {compared} runs.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
