"""tools.lab.compare_tables: which cells of a re-flown campaign moved beyond their old spread."""
import json

from tools.lab.compare_tables import main


def write_campaign(folder, rmse_by_run, dots_by_run=None):
    folder.mkdir()
    (folder / "results.json").write_text(json.dumps(
        [{"row": row, "case": case, "seed": seed, "rmse_cm": rmse} for (row, case, seed), rmse in rmse_by_run.items()]))
    for name, text in (dots_by_run or {}).items():
        (folder / name).mkdir()
        (folder / name / "dots.csv").write_text(text)


def test_a_cell_moved_beyond_its_spread_is_named_and_a_partial_cell_compares_its_common_seeds(tmp_path, capsys):
    old = {("+0", "paper+vo", 1): 5.0, ("+0", "paper+vo", 2): 6.0, ("+0", "paper+vo", 3): 7.0,  # spread 1.0
           ("+0", "none+gt", 1): 4.90, ("+0", "none+gt", 2): 4.95, ("+0", "none+gt", 3): 5.00}  # spread 0.05
    new = {("+0", "paper+vo", 1): 5.5, ("+0", "paper+vo", 2): 6.5, ("+0", "paper+vo", 3): 7.5,  # +0.5: inside
           ("+0", "none+gt", 1): 5.30}  # seed 1 only: +0.40 against seed 1's 4.90, beyond 0.05
    write_campaign(tmp_path / "old", old, {"a": "1,2\n", "b": "3,4\n"})
    write_campaign(tmp_path / "new", new, {"a": "1,2\n", "b": "3,5\n"})
    assert main([str(tmp_path / "new"), str(tmp_path / "old")]) == 0
    out = capsys.readouterr().out
    assert "| +0 | paper+vo | 1, 2, 3 | 6.00 ± 1.00 | 6.50 ± 1.00 | +0.50 | 1.00 |  |" in out
    assert "| +0 | none+gt | 1 | 4.90 ± 0.00 | 5.30 ± 0.00 | +0.40 | 0.05 | yes |" in out
    assert "1 of 2 cells moved by more than their old spread." in out
    assert "dots.csv byte-identical in 1 of 2 runs." in out


def test_a_missing_results_file_is_named(tmp_path, capsys):
    write_campaign(tmp_path / "old", {("+0", "none+gt", 1): 4.9})
    assert main([str(tmp_path / "nowhere"), str(tmp_path / "old")]) == 2
    assert f"{tmp_path / 'nowhere'}: no results.json there" in capsys.readouterr().err
