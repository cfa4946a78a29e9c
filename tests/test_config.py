"""Configuration: defaults, user file, overrides; bad keys and values are named."""

from __future__ import annotations

import tomllib

import pytest

from botlab.cli import main
from botlab.config import DEFAULT_FILE, ConfigError, default_config, load_config


def test_the_toml_is_the_one_source_of_defaults():
    """Every key of default.toml is a field of the configuration and every field is in the file,
    with the file's value: no default lives elsewhere."""
    data = tomllib.loads(DEFAULT_FILE.read_text())
    cfg = default_config().to_dict()
    assert set(data) == set(cfg)
    for section, values in data.items():
        assert set(values) == set(cfg[section]), section
        for key, value in values.items():
            assert cfg[section][key] == value, f"{section}.{key}"


def test_a_config_written_out_reads_back_the_same(tmp_path):
    f = tmp_path / "all.toml"
    f.write_text(default_config().replace(slam={"num_particles": 321}).to_toml())
    assert load_config(f) == default_config().replace(slam={"num_particles": 321})


def test_user_file_then_overrides(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text("[slam]\nnum_particles = 300\n[planner]\nrobot_radius = 0.075\n")
    cfg = load_config(f, ["slam.num_particles=500", "motion_controller.mode=smooth"])
    assert cfg.slam.num_particles == 500 and cfg.planner.robot_radius == 0.075
    assert cfg.motion_controller.mode == "smooth"


@pytest.mark.parametrize("override, message", [
    ("slam.nope=1", "unknown config key slam.nope"),
    ("nope.x=1", "unknown config key nope"),
    ("slam.num_particles=many", "config key slam.num_particles: expected an integer, got 'many'"),
    ("slam.num_particles=0", "config key slam.num_particles: must be > 0.0, got 0"),
    ("slam.z_hit=1.5", "config key slam.z_hit: must be <= 1.0, got 1.5"),
    ("slam.sigma_hit=nan", "config key slam.sigma_hit: expected a finite number, got nan"),
    ("odometry.use_gyrodometry=1", "config key odometry.use_gyrodometry: expected true or false, got 1"),
    ("slam.sensor_model=beam", "config key slam.sensor_model: must be one of likelihood-field, endpoint, got 'beam'"),
    ("slam", "config override 'slam': expected section.key=value"),
])
def test_bad_overrides_name_the_key(override, message):
    with pytest.raises(ConfigError) as err:
        load_config(overrides=[override])
    assert str(err.value) == message


def test_bad_user_file(tmp_path, capsys):
    f = tmp_path / "c.toml"
    f.write_text("[slam]\nnum_partcles = 3\n")
    with pytest.raises(ConfigError, match=f"{f}: unknown config key slam.num_partcles"):
        load_config(f)
    f.write_text("[slam\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(f)
    assert main(["--config", str(f), "config"]) == 2
    assert "not valid TOML" in capsys.readouterr().err


def test_replace_validates():
    cfg = default_config().replace(slam={"num_particles": 42})
    assert cfg.slam.num_particles == 42
    with pytest.raises(ConfigError):
        default_config().replace(slam={"num_particles": -1})
