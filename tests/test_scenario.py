import pytest

from dotpaint.scenario import ScenarioError, load_scenario


def test_builtin_flat_documents_every_parameter():
    s = load_scenario("flat")
    assert s.get("placement", "delta_y_m") == -1.1 and s.get("world", "walls") is True
    assert {"rate_hz", "latency_s", "drift_m_per_sqrt_s", "scale_sigma", "loss_rate_per_s"} <= set(s.section("vo"))
    assert load_scenario("open").get("world", "walls") is False


def test_the_papers_three_segment_walls_ship_as_named_scenarios():
    for name, angles in (("wall3-m10-0-p10", [-10, 0, 10]), ("wall3-m15-0-p15", [-15, 0, 15]),
                         ("wall3-p10-0-p10", [10, 0, 10]), ("wall3-m10-0-m10", [-10, 0, -10])):
        s = load_scenario(name)
        assert [seg.angle_deg for seg in s.wall().segments] == angles
        assert s.get("wall", "model") == "segments" and s.get("placement", "gamma_deg") == 0.0


def test_a_user_file_changes_only_what_it_names(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text("[placement]\ngamma_deg = -15\n[vo]\ndrift_m_per_sqrt_s = 0.001\n")
    s = load_scenario(str(path))
    assert s.get("placement", "gamma_deg") == -15.0 and s.get("vo", "drift_m_per_sqrt_s") == 0.001
    assert s.get("vo", "rate_hz") == 30.0 and s.name == "mine"


@pytest.mark.parametrize("text, message", [
    ("[walls]\nx = 1\n", "unknown section [walls]"),
    ("[wall]\nsegment_angles_deg = [0, 40]\nsegment_widths_m = [2, 2]\n", "[wall] segment 1: angle_deg must be within"),
    ("[wall]\nsegment_angles_deg = [0, 10]\n", "[wall] 1 segment widths but 2 angles"),
    ("[wall]\nsegment_widths_m = [\"a\"]\n", "[wall] segment_widths_m: expected a list of numbers"),
    ("[wall]\nprojection = \"side\"\n", "[wall] projection: 'side' is not one of viewer, fresco"),
    ("[vo]\nrate = 3\n", "[vo] rate: unknown key"),
    ("[world]\nwalls = 3\n", "[world] walls: expected bool"),
    ("[vo\n", "mine.toml"),
])
def test_bad_files_name_file_section_and_key(tmp_path, text, message):
    path = tmp_path / "mine.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as err:
        load_scenario(str(path))
    assert message in str(err.value) and str(path) in str(err.value)
