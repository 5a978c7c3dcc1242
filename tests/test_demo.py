"""``dotpaint demo``: both estimators on one wall and seed, and the page that compares them."""
import json

from conftest import FIXTURES, run_dotpaint


def test_the_demo_puts_both_estimators_beside_the_paper_s_number(tmp_path):
    out = tmp_path / "demo"
    proc = run_dotpaint("demo", "--out", str(out), "--instance", "60", "--gamma", "10", "--ideal", "--no-plots",
                        "--quiet", "--drawing", str(FIXTURES / "three_dots.csv"))
    assert proc.returncode == 0, proc.stderr
    reports = {e: json.loads((out / e / "report.json").read_text()) for e in ("paper", "best")}
    assert {r["estimator"] for r in reports.values()} == {"paper", "best"}
    assert {r["seed"] for r in reports.values()} == {1} and all(r["exactly_once"] for r in reports.values())
    page = (out / "index.html").read_text()
    assert page.count("<img") == 2 and "4.67 cm" in page  # Table 1, +10 deg, estimation + GT
    for report in reports.values():
        assert f"{report['rmse_cm']:.2f} cm" in page


def test_the_demo_sets_the_estimator_itself(tmp_path):
    proc = run_dotpaint("demo", "--out", str(tmp_path / "demo"), "--estimator", "best")
    assert proc.returncode == 2 and "--estimator" in proc.stderr and not (tmp_path / "demo").exists()
