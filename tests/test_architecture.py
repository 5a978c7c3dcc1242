"""The card's import rules, checked on the source (ast), not by convention."""
import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent
OURS = {"dotpaint", "autopilot", "sim_bridge", "mission", "tools"}
ALLOWED = {
    "dotpaint": set(),
    "autopilot": {"dotpaint"},
    "sim_bridge": {"dotpaint", "autopilot"},
    "mission": {"dotpaint"},
    "tools": {"dotpaint", "tools"},
}
FORBIDDEN_THIRD_PARTY = {"autopilot": {"mujoco"}, "mission": {"mujoco"}, "tools": {"mujoco"}, "dotpaint": {"mujoco"}}


def imported_roots(path: Path) -> set[str]:
    roots = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            roots |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            roots.add(node.module.split(".")[0])
    return roots


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_package_imports_follow_the_rules(package):
    for path in (ROOT / package).rglob("*.py"):
        roots = imported_roots(path)
        ours = (roots & OURS) - {package}
        assert ours <= ALLOWED[package], f"{path.relative_to(ROOT)} imports {sorted(ours - ALLOWED[package])}"
        bad = roots & FORBIDDEN_THIRD_PARTY.get(package, set())
        assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


def imported_modules(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names |= {node.module} | {f"{node.module}.{a.name}" for a in node.names}
    return names


def test_what_a_user_runs_never_imports_the_lab():
    """tools/lab (campaigns, scorecard, calibration, benches) builds on the user's tools, never the reverse:
    a run's code is the same with or without the lab's extra dependencies."""
    for path in (ROOT / "tools").rglob("*.py"):
        if "lab" not in path.relative_to(ROOT / "tools").parts:
            lab = {m for m in imported_modules(path) if m == "tools.lab" or m.startswith("tools.lab.")}
            assert not lab, f"{path.relative_to(ROOT)} imports {sorted(lab)}"


# Frame conversions and shared constants have one home (dotpaint/frames.py, dotpaint/airframe.py):
# the tell-tale spellings of a yaw extraction, a heading rotation or gravity appear nowhere else.
ONE_HOME = {r"atan2\(r\[1(, |\]\[)0\], r\[0(, |\]\[)0\]\)": "dotpaint/frames.py", r"9\.8066?5?\b": "dotpaint/frames.py",
            r"\[\[c, -s, 0\.0\], \[s, c, 0\.0\]": "dotpaint/frames.py", r"pad_reach_m: float = 0\.3": None}


@pytest.mark.parametrize("pattern", sorted(ONE_HOME))
def test_conversions_and_constants_have_one_home(pattern):
    import re
    home = ONE_HOME[pattern]
    for package in ("autopilot", "mission", "sim_bridge", "dotpaint", "tools"):
        for path in (ROOT / package).rglob("*.py"):
            rel = str(path.relative_to(ROOT))
            if rel != home:
                assert not re.search(pattern, path.read_text()), f"{rel} spells out {pattern!r}: use {home or 'dotpaint'}"
