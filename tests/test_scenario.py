import pytest

from dotpaint.scenario import ScenarioError, load_scenario


def test_builtin_flat_documents_every_parameter():
    s = load_scenario("flat")
    assert s.get("placement", "delta_y_m") == -1.1 and s.get("world", "walls") is True
    assert {"rate_hz", "latency_s", "drift_m_per_sqrt_s", "scale_sigma", "loss_rate_per_s"} <= set(s.section("vo"))
    assert load_scenario("open").get("world", "walls") is False


def test_a_user_file_changes_only_what_it_names(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text("[placement]\ngamma_deg = -15\n[vo]\ndrift_m_per_sqrt_s = 0.001\n")
    s = load_scenario(str(path))
    assert s.get("placement", "gamma_deg") == -15.0 and s.get("vo", "drift_m_per_sqrt_s") == 0.001
    assert s.get("vo", "rate_hz") == 30.0 and s.name == "mine"


@pytest.mark.parametrize("text, message", [
    ("[wall]\nx = 1\n", "unknown section [wall]"),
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
