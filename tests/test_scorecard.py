"""The scorecard's arithmetic and reasons, on made-up results (tools/lab/scorecard.py)."""
from __future__ import annotations

import json

from tools.lab import campaign, scorecard
from dotpaint import paper as published
from tools.lab.scorecard import flat_bias_cm, render, unestimated_offset_cm


def _result(row: str, case: str, rmse_cm: float, seed: int = 1) -> dict:
    return {"row": row, "case": case, "seed": seed, "exit": 0, "phase": "complete", "rmse_cm": rmse_cm,
            "localizer_in_wall_plane_rmse_cm": 3.0, "provenance": {"commit": "abc"},
            "estimate": {"delta_x_m": 0.01 * seed}}


def test_every_cell_is_scored_and_every_miss_has_a_reason():
    results = {1: [], 2: []}
    for gamma, paper in published.TABLE_1.items():
        for case, value in zip(("paper+vo", "paper+gt", "none+gt"), paper):
            ours = value if gamma == 0 else 2.0 * value  # every gamma != 0 cell a miss
            results[1] += [_result(f"{gamma:+d}", case, ours, s) for s in (1, 2)]
        results[1] += [_result(f"{gamma:+d}", "best+gt", 1.0), _result(f"{gamma:+d}", "best+vo", 2.0)]
    for scenario, paper in published.TABLE_2.items():
        for case, value in zip(("paper+vo", "paper+gt", "none+gt"), paper):
            results[2].append(_result(published.TABLE_2_ANGLES[scenario], case, value * 1.2))
    md = render(results, "B")
    assert "**15 of 27 cells within ×1.5**" in md  # 3 at gamma = 0 and the 12 of Table 2
    misses = [line for line in md.splitlines() if "| ✗ |" in line]
    assert len(misses) == 12 and all(not line.endswith("|  |") for line in misses)
    assert f"{flat_bias_cm(10):.1f} cm" in md and f"{unestimated_offset_cm(15):.1f} cm" in md
    # paper+gt at -10 deg: the mean delta_x of seeds 1 and 2 (1.5 cm) against the bias alone (-14.2)
    assert f"Our δ̂_x is +1.5 cm (the bias alone: -{flat_bias_cm(10):.1f}): " in md


def test_the_geometry_behind_the_reasons():
    assert flat_bias_cm(10) == flat_bias_cm(-10) and 14.0 < flat_bias_cm(10) < 14.5  # paper-notes: 14.2 cm
    assert 21.5 < flat_bias_cm(15) < 22.0  # paper-notes: 21.7 cm
    assert 19.3 < unestimated_offset_cm(10) < 19.5  # our none+gt at +-10 deg: 19.4 cm in the ideal world


def test_the_scored_runs_are_kept_and_a_later_folder_replaces_its_cells(tmp_path):
    """``--render-only --also``: a cell run again later replaces the earlier run of the same row, case and
    seed, in the card and in the paper-layout tables beside it; the merged runs are written to ``--keep-runs``,
    from which the same card is scored again."""
    def folder(name: str, runs: dict[int, list[dict]]):
        for table, results in runs.items():
            (tmp_path / name / f"table{table}").mkdir(parents=True)
            (tmp_path / name / f"table{table}" / "results.json").write_text(json.dumps(results))
        return str(tmp_path / name)

    first = folder("first", {1: [_result("+0", "none+gt", 4.0), _result("+0", "paper+gt", 5.0)], 2: []})
    later = folder("later", {1: [_result("+0", "none+gt", 4.5)]})
    kept, card = tmp_path / "kept", tmp_path / "card.md"
    scorecard.main(["--render-only", "--out", first, "--also", later, "--keep-runs", str(kept), "--result", str(card),
                    "--golden", "committed"])
    merged = json.loads((kept / "table1" / "results.json").read_text())
    assert sorted((r["case"], r["rmse_cm"]) for r in merged) == [("none+gt", 4.5), ("paper+gt", 5.0)]
    table1 = (tmp_path / "table1.md").read_text()  # the same merged runs, as the paper lays Table 1 out
    assert "4.50" in table1 and "4.00" not in table1 and "5.00" in table1
    again = tmp_path / "again.md"
    scorecard.main(["--render-only", "--out", str(kept), "--keep-runs", str(kept), "--result", str(again),
                    "--golden", "committed"])
    assert again.read_text() == card.read_text()


def test_kept_runs_carry_their_files_and_a_campaign_resumes_from_them(tmp_path):
    """--keep-runs copies each scored run's report.json, dots.csv and behaviour stamp; --resume-from puts them
    into a new campaign folder, where the campaign reuses a run whose inputs are what it would run now and whose
    stamp is the code's behaviour (a machine without the run folders goes on where another stopped) and runs a
    stale one again: other inputs, or made by code that behaved otherwise."""
    row = next(r for r in campaign.table_rows(1, [0], None, []) if r.label == "+0")
    out = tmp_path / "out" / "table1"
    fresh, stale, old = (campaign.run_name(row, "none+gt", seed) for seed in (1, 2, 3))
    for seed, name in ((1, fresh), (2, stale), (3, old)):
        provenance = campaign.expected_provenance(campaign.run_argv(row, "none+gt", seed))
        if seed == 2:
            provenance["run_args"]["seed"] = 7  # not what seed 2 runs
        (out / name).mkdir(parents=True)
        (out / name / "report.json").write_text(json.dumps({"phase": "complete", "exactly_once": True,
                                                            "rmse_cm": 4.8, "provenance": provenance}))
        (out / name / "dots.csv").write_text("dot\n")
        (out / name / "flight.tlog").write_bytes(b"big")
        campaign.stamp(out / name, "A" if seed == 3 else "B")  # seed 3: made by code that behaved otherwise
    (out / "results.json").write_text(json.dumps([_result("+0", "none+gt", 4.8, s) for s in (1, 2, 3)]))
    (tmp_path / "out" / "table2").mkdir()
    (tmp_path / "out" / "table2" / "results.json").write_text("[]")
    kept = tmp_path / "kept"
    scorecard.main(["--render-only", "--out", str(tmp_path / "out"), "--keep-runs", str(kept),
                    "--result", str(tmp_path / "card.md"), "--golden", "committed"])
    assert sorted(p.name for p in (kept / "table1" / fresh).iterdir()) == ["behaviour.json", "dots.csv", "report.json"]
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    assert scorecard.restore_kept_runs(kept / "table1", elsewhere) == 3 and scorecard.restore_kept_runs(kept / "table1", elsewhere) == 0
    assert campaign.finished(elsewhere, row, "none+gt", 1, "B")["rmse_cm"] == 4.8
    assert campaign.finished(elsewhere, row, "none+gt", 2, "B") is None
    assert campaign.finished(elsewhere, row, "none+gt", 3, "B") is None


def test_each_cell_says_which_code_made_its_runs():
    """A card merged from several campaigns names, per cell, HEAD (runs of the behaviour of the code that scores
    them) or the commits that made them."""
    head = {**_result("+0", "none+gt", 4.8, 1), "behaviour": "B"}
    results = {1: [head, _result("+0", "none+gt", 4.9, 2), _result("+0", "paper+gt", 5.6, 1),
                   _result("+0", "best+gt", 1.7, 1)], 2: []}
    rows = {line.split(" | ")[2]: line for line in render(results, "B").splitlines() if line.startswith("| 1 | +0 |")}
    assert "| ✓ | HEAD ×1, abc ×1 |" in rows["none+gt"] and "| ✓ | abc |" in rows["paper+gt"]
    best = next(line for line in render(results, "B").splitlines() if line.startswith("| 1 | +0 | 1.7"))
    assert best.endswith("| abc / n/a |")
