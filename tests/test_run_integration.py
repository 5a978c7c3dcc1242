"""End to end over loopback UDP and zenoh: sim, mission computer, GCS as processes."""
import csv
import json
import math

import pytest

from conftest import FIXTURES, run_dotpaint, run_dotpaint_all
from tools.results import rmse_cm_from_csv
from dotpaint.bus import MissionPhase

# the module fixture runs once, on one worker: the tests that use it go to that worker, the others anywhere
on_fixture_worker = pytest.mark.xdist_group("test_run_integration")

LEVER_ARM_M = 0.30  # pad centre + radius: the paper's estimate absorbs it into delta_y


@pytest.fixture(scope="module")
def short_runs(tmp_path_factory):
    """The short drawing at 10 degrees with the paper's estimator (plots on) and, at the same time, without
    estimation (no plots): {estimator: (process, run folder)}."""
    root = tmp_path_factory.mktemp("run")
    common = ["run", "--scenario", "flat", "--gamma", "10", "--localization", "gt", "--seed", "1",
              "--drawing", str(FIXTURES / "short_drawing.csv"), "--quiet"]
    procs = run_dotpaint_all([[*common, "--estimator", "paper", "--instance", "3", "--out", str(root / "paper")],
                              [*common, "--estimator", "none", "--instance", "7", "--out", str(root / "none"),
                               "--no-plots"]])
    return {"paper": (procs[0], root / "paper"), "none": (procs[1], root / "none")}


@pytest.fixture(scope="module")
def short_run(short_runs):
    return short_runs["paper"]


@on_fixture_worker
def test_short_mission_paints_every_dot_exactly_once(short_run):
    proc, out = short_run
    assert proc.returncode == 0, proc.stderr
    rows = list(csv.DictReader(open(out / "dots.csv")))
    assert len(rows) == 13 and rows[0]["kind"] == "registration"
    assert all(r["painted"] == "1" for r in rows)
    report = json.loads((out / "report.json").read_text())
    assert report["dots_planned"] == report["dots_painted"] == 13
    assert report["stray_marks"] == 0 and report["phase"] == MissionPhase.COMPLETE
    assert report["rmse_cm"] == pytest.approx(rmse_cm_from_csv(out / "dots.csv"), abs=1e-3)
    for key in ("sim_time_s", "wall_time_s", "real_time_factor", "scenario", "seed", "estimator", "localization"):
        assert key in report
    assert (out / "drawing.png").stat().st_size > 10_000


@on_fixture_worker
def test_estimate_converges_to_the_placement(short_run):
    _, out = short_run
    est = json.loads((out / "report.json").read_text())["estimate"]
    assert est["gamma_deg"] == pytest.approx(10.0, abs=0.5)
    # delta_y: the contact points are the drone's centre, one lever arm before the wall.
    assert est["delta_y_m"] == pytest.approx(-1.1 + LEVER_ARM_M, abs=0.03)
    # delta_x is not observable from contacts on a flat wall (see README "Results").
    assert abs(est["delta_x_m"]) < 0.3


def test_lockstep_runs_are_deterministic(tmp_path):
    """The same seed twice, at once: each run's processes compete with the other's (and the suite's) for the
    cores, so their timing differs; the dots may not."""
    procs = run_dotpaint_all([["run", "--gamma", "-10", "--seed", "7", "--drawing", str(FIXTURES / "three_dots.csv"),
                               "--instance", str(instance), "--out", str(tmp_path / f"r{instance}"), "--quiet",
                               "--no-plots"] for instance in (4, 5)])
    for proc in procs:
        assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "r4" / "dots.csv").read_text() == (tmp_path / "r5" / "dots.csv").read_text()


def test_bad_drawing_fails_cleanly_and_writes_nothing(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("x_m,z_m\n0.1,1.0\n0.2,oops\n")
    out = tmp_path / "never"
    proc = run_dotpaint("run", "--drawing", str(bad), "--out", str(out), "--instance", "6")
    assert proc.returncode == 2
    assert f"{bad}:3: field z_m: 'oops' is not a number" in proc.stderr
    assert not out.exists()


@on_fixture_worker
def test_no_estimation_misses_by_more_at_ten_degrees(short_runs):
    _, out_paper = short_runs["paper"]
    proc, out = short_runs["none"]
    assert proc.returncode == 0, proc.stderr
    none = json.loads((out / "report.json").read_text())["rmse_cm"]
    paper = json.loads((out_paper / "report.json").read_text())["rmse_cm"]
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


@on_fixture_worker
def test_report_html_shows_every_figure_in_a_browser(short_run, tmp_path):
    import re

    from conftest import open_in_chromium
    from tools.run_report import FIGURES
    _, out = short_run
    page = out / "report.html"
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


@on_fixture_worker
def test_replay_opens_in_foxglove_s_reader(short_run):
    """replay.mcap read back with Foxglove's own MCAP reader and protobuf decoder."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory
    _, out = short_run
    report = json.loads((out / "report.json").read_text())
    with open(out / "replay.mcap", "rb") as f:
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
    assert len(entities["/scene/paint"]) == report["dots_painted"] + report["stray_marks"] == 13
    assert entities["/scene/world"] == {"wall", "home_pad"} and entities["/scene/drone"] == {"drone"}
    start_s, end_s = summary.statistics.message_start_time * 1e-9, summary.statistics.message_end_time * 1e-9
    assert start_s == 0.0 and report["sim_time_s"] - 1.0 <= end_s <= report["sim_time_s"] + 1.0
