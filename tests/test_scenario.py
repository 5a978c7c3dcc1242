import pytest

from dotpaint.scenario import ScenarioError, load_scenario


def test_builtin_flat_documents_every_parameter():
    s = load_scenario("flat")
    assert s.placement.delta_y_m == -1.1 and s.world.walls is True
    assert load_scenario("open").world.walls is False


def test_every_key_of_the_file_is_a_typed_field():
    import tomllib
    from dataclasses import fields
    from dotpaint.scenario import SECTIONS, builtin_path
    with open(builtin_path("flat"), "rb") as f:
        document = tomllib.load(f)
    assert set(document) == set(SECTIONS)
    for section, cls in SECTIONS.items():
        assert set(document[section]) == {f.name for f in fields(cls)}, section


def test_options_override_the_file_in_one_place():
    s = load_scenario("flat").overridden("placement", gamma_deg=-5.0, delta_x_m=None)
    assert (s.placement.gamma_deg, s.placement.delta_x_m) == (-5.0, 0.0)
    assert load_scenario("flat").placement.gamma_deg == 10.0  # frozen: the file's scenario is unchanged


def test_the_papers_three_segment_walls_ship_as_named_scenarios():
    for name, angles in (("wall3-m10-0-p10", [-10, 0, 10]), ("wall3-m15-0-p15", [-15, 0, 15]),
                         ("wall3-p10-0-p10", [10, 0, 10]), ("wall3-m10-0-m10", [-10, 0, -10])):
        s = load_scenario(name)
        assert [seg.angle_deg for seg in s.wall_geometry().segments] == angles
        assert s.wall.model == "segments" and s.placement.gamma_deg == 0.0


def test_a_user_file_changes_only_what_it_names(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text("[placement]\ngamma_deg = -15\n[vo]\ndrift_m_per_sqrt_s = 0.001\n")
    s = load_scenario(str(path))
    assert s.placement.gamma_deg == -15.0 and s.vo.drift_m_per_sqrt_s == 0.001
    assert s.vo.rate_hz == 30.0 and s.name == "mine"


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


def test_the_resolved_scenario_file_reads_back_to_the_same_world(tmp_path):
    """dotpaint run hands every process one resolved file: it must mean exactly the run's world."""
    from dotpaint.scenario import BUILTIN, SECTIONS, scenario_toml
    for name in BUILTIN:
        world = (load_scenario(name).overridden("placement", gamma_deg=-7.3, delta_y_m=-1.0999999999999999)
                 .overridden("disturbances", enabled=False))
        path = tmp_path / f"{name}.toml"
        path.write_text(scenario_toml(world))
        back = load_scenario(str(path))
        for section in SECTIONS:
            assert getattr(back, section) == getattr(world, section), (name, section)
