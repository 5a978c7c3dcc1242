"""End to end over loopback UDP and zenoh: sim, mission computer, GCS as processes."""
import csv
import json
import math

import pytest

from conftest import FIXTURES, GOLDEN_WITH_PLOTS, on_golden_worker, run_dotpaint
from tools.results import rmse_cm_from_csv
from dotpaint.bus import MissionPhase

LEVER_ARM_M = 0.30  # pad centre + radius: the paper's estimate absorbs it into delta_y


@pytest.fixture(scope="module")
def short_run(golden_runs):
    """The golden run of the paper's estimator (gamma -10 deg, still air, three dots and a registration dot,
    flown with its report's figures): its folder."""
    root, _ = golden_runs
    return root / GOLDEN_WITH_PLOTS


@on_golden_worker
def test_short_mission_paints_every_dot_exactly_once(short_run):
    out = short_run
    rows = list(csv.DictReader(open(out / "dots.csv")))
    assert len(rows) == 4 and rows[0]["kind"] == "registration"
    assert all(r["painted"] == "1" for r in rows)
    report = json.loads((out / "report.json").read_text())
    assert report["dots_planned"] == report["dots_painted"] == 4
    assert report["stray_marks"] == 0 and report["phase"] == MissionPhase.COMPLETE
    assert report["rmse_cm"] == pytest.approx(rmse_cm_from_csv(out / "dots.csv"), abs=1e-3)
    for key in ("sim_time_s", "wall_time_s", "real_time_factor", "scenario", "seed", "estimator", "localization"):
        assert key in report
    assert (out / "drawing.png").stat().st_size > 10_000


@on_golden_worker
def test_estimate_converges_to_the_placement(short_run):
    est = json.loads((short_run / "report.json").read_text())["estimate"]
    assert est["gamma_deg"] == pytest.approx(-10.0, abs=0.5)
    # delta_y: the contact points are the drone's centre, one lever arm before the wall.
    assert est["delta_y_m"] == pytest.approx(-1.1 + LEVER_ARM_M, abs=0.03)
    # delta_x is not observable from contacts on a flat wall (docs/results.md).
    assert abs(est["delta_x_m"]) < 0.3


def test_bad_drawing_fails_cleanly_and_writes_nothing(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("x_m,z_m\n0.1,1.0\n0.2,oops\n")
    out = tmp_path / "never"
    proc = run_dotpaint("run", "--drawing", str(bad), "--out", str(out), "--instance", "6")
    assert proc.returncode == 2
    assert f"{bad}:3: field z_m: 'oops' is not a number" in proc.stderr
    assert not out.exists()


@on_golden_worker
def test_no_estimation_misses_by_more_than_the_paper_s_estimate(short_run, tmp_path):
    """The golden paper run's scene again, without estimation: the drawing lands |delta_y| tan(gamma) along the wall."""
    out = tmp_path / "none"
    proc = run_dotpaint("run", "--gamma", "-10", "--estimator", "none", "--localization", "gt", "--seed", "2", "--ideal",
                        "--drawing", str(short_run.parent / f"{GOLDEN_WITH_PLOTS}.csv"), "--instance", "7",
                        "--out", str(out), "--quiet", "--no-plots")
    assert proc.returncode == 0, proc.stderr
    none = json.loads((out / "report.json").read_text())["rmse_cm"]
    paper = json.loads((short_run / "report.json").read_text())["rmse_cm"]
    assert none > paper and math.isfinite(paper)


def test_vo_mission_flies_on_board_localisation_only(tmp_path):
    """With --localization vo the vehicle's HAL has no pose (read_pose raises): completing proves
    that control and estimation never read ground truth; it is used for scoring only.  In the ideal
    world (vo in the rough world is the scorecard's), on five dots and a pack that lasts four of them (two
    sorties: the tracker's frame starts again at the second arming)."""
    out = tmp_path / "vo"
    proc = run_dotpaint("run", "--gamma", "-10", "--estimator", "best", "--localization", "vo", "--drawing",
                        str(FIXTURES / "three_dots.csv"), "--battery-capacity", "40", "--swap-time", "5", "--instance", "2",
                        "--out", str(out), "--quiet", "--ideal")
    assert proc.returncode == 0, proc.stderr
    report = json.loads((out / "report.json").read_text())
    assert report["localization"] == "vo" and report["exactly_once"] and report["sorties"] >= 2
    assert 0 < report["localizer_rmse_cm"] < 10
    assert 0 < report["localizer_in_wall_plane_rmse_cm"] <= report["localizer_rmse_cm"]
    assert (out / "localizer.csv").read_text().startswith("index,contact_time_s,err_along_wall_m")
    assert report["rmse_cm"] < 10
    for plot in ("drawing.png", "estimates.png", "errors.png"):
        assert (out / plot).exists()


@on_golden_worker
def test_report_html_shows_every_figure_in_a_browser(short_run, tmp_path):
    import re

    from conftest import open_in_chromium
    from tools.run_report import FIGURES
    page = short_run / "report.html"
    shot = tmp_path / "report.png"
    dom = open_in_chromium(page, shot)
    figures = 1 + len(FIGURES)  # the MuJoCo picture and the plots
    assert f'data-loaded="{figures}/{figures}"' in dom  # every image decoded: none broken
    assert len(re.findall(r"<figure>", dom)) == figures and "No 3D picture" not in dom
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    pixels = plt.imread(shot)
    assert pixels.shape[0] > 3000 and pixels.std() > 0.05  # a page of pictures, not a blank one


@on_golden_worker
def test_replay_opens_in_foxglove_s_reader(short_run):
    """replay.mcap read back with Foxglove's own MCAP reader and protobuf decoder."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory
    report = json.loads((short_run / "report.json").read_text())
    with open(short_run / "replay.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        entities = {}
        for _, channel, _, decoded in reader.iter_decoded_messages(
                topics=["/scene/world", "/scene/desired", "/scene/paint", "/scene/drone"]):
            for entity in decoded.entities:
                entities.setdefault(channel.topic, set()).add(entity.id)
    assert topics["/tf"] == "foxglove.FrameTransform" and topics["/scene/paint"] == "foxglove.SceneUpdate"
    assert {"/battery", "/vehicle", "/mission", "/scene/trajectory/true", "/scene/trajectory/estimated",
            "/scene/wall_model"} <= set(topics)
    assert len(entities["/scene/paint"]) == report["dots_painted"] + report["stray_marks"] == 4
    assert entities["/scene/world"] == {"wall", "home_pad"} and entities["/scene/drone"] == {"drone"}
    start_s, end_s = summary.statistics.message_start_time * 1e-9, summary.statistics.message_end_time * 1e-9
    assert start_s == 0.0 and report["sim_time_s"] - 1.0 <= end_s <= report["sim_time_s"] + 1.0
