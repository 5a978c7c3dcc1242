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
