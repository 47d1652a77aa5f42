import pytest

import twintune as tt


def test_toml_round_trip(tmp_path):
    cfg = tt.TwinConfig().replace(
        axis={"J_L": 8.4e-4}, sensing={"feedback": "motor"}, control={"F_C_nom": 0.5}
    )
    path = tmp_path / "axis.toml"
    cfg.save(path)
    assert tt.TwinConfig.from_toml(path) == cfg
    assert tt.Twin.from_toml(path).config == cfg


def test_default_toml_reads_back_to_the_defaults():
    assert tt.TwinConfig.from_toml_string(tt.TwinConfig().to_toml()) == tt.TwinConfig()


def test_preset_paper_is_table_one():
    assert tt.TwinConfig.preset("paper") == tt.TwinConfig()
    with pytest.raises(ValueError, match="unknown configuration preset 'x'; allowed: paper"):
        tt.TwinConfig.preset("x")


def test_partial_file_keeps_other_defaults():
    cfg = tt.TwinConfig.from_toml_string("[axis]\nJ_L = 8.4e-4\n")
    assert cfg.axis.J_L == 8.4e-4 and cfg.axis.J_M == 2.9e-4 and cfg.control == tt.ControlSettings()


@pytest.mark.parametrize(
    "text, message",
    [
        ("[axis]\nJ_X = 1.0\n", "unknown key 'axis.J_X'; allowed keys in \\[axis\\]: D_1, F_C"),
        ("[axes]\nJ_M = 1.0\n", "unknown section \\[axes\\]; allowed sections: axis"),
        ("[axis]\nJ_M = -1.0\n", "axis.J_M must be > 0, got -1.0"),
        ("[axis]\nJ_M = 'big'\n", "axis.J_M must be a finite number, got 'big'"),
        ("[control]\nfriction_ff = 1\n", "control.friction_ff must be true or false, got 1"),
        ("[simulation]\nn_sub = 0\n", "simulation.n_sub must be >= 1, got 0"),
        ("[axis\nJ_M = 1\n", "not valid TOML"),
        ("axis = 3\n", "\\[axis\\] must be a table"),
    ],
)
def test_bad_files_name_the_key_and_value(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(tt.ConfigError, match=message) as info:
        tt.TwinConfig.from_toml(path)
    assert str(path) in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(tt.ConfigError, match="does not exist"):
        tt.TwinConfig.from_toml(tmp_path / "none.toml")


def test_friction_feed_forward_estimate():
    assert tt.TwinConfig().F_C_nom == tt.AxisParameters().F_C
    assert tt.TwinConfig().replace(control={"F_C_nom": 0.4}).F_C_nom == 0.4
    assert tt.TwinConfig().replace(control={"friction_ff": False}).F_C_nom == 0.0
