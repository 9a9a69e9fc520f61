"""Config validation, and the train CLI: one-line errors for bad input, the demo on good input."""

from __future__ import annotations

import pytest
import yaml

from mjxwalk import config as config_lib

from .conftest import REPO, TINY_CONFIG, run_python


def test_shipped_configs_load():
    cfg = config_lib.load(REPO / "configs" / "low_level.yaml")
    assert cfg.phase == "low_level"
    assert cfg.env.num_envs == 256 and cfg.sim.contacts == "full"


def test_overrides_are_parsed_as_yaml_and_validated():
    cfg = config_lib.load(TINY_CONFIG, ["env.num_envs=16", "sim.joint_noise=0", "demo.seconds=3"])
    assert cfg.env.num_envs == 16
    assert cfg.sim.joint_noise == 0.0 and isinstance(cfg.sim.joint_noise, float)
    assert cfg.demo.seconds == 3.0
    assert config_lib.to_dict(cfg)["env"] == {"num_envs": 16}


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["env.num_envs=0"], "config.env.num_envs must be >= 1, got 0"),
        (["env.num_envs=1.5"], "config.env.num_envs must be int, got 1.5"),
        (["env.num_envs=true"], "config.env.num_envs must be int, got True"),
        (["sim.contacts=hands"], "config.sim.contacts must be one of"),
        (["phase=walking"], "config.phase must be one of"),
        (["env.nums=3"], "unknown key config.env.nums"),
        (["env=3"], "config.env must be a mapping"),
        (["num_envs"], "--set expects key=value"),
        (["seed.x=1"], "--set seed.x: seed is not a section"),
    ],
)
def test_bad_values_name_the_key(overrides, message):
    with pytest.raises(config_lib.ConfigError, match=message.replace(".", r"\.")):
        config_lib.load(TINY_CONFIG, overrides)


def test_bad_files(tmp_path):
    with pytest.raises(config_lib.ConfigError, match="config file not found"):
        config_lib.load(tmp_path / "missing.yaml")
    broken = tmp_path / "broken.yaml"
    broken.write_text("env: [1,\n")
    with pytest.raises(config_lib.ConfigError, match="is not valid YAML at line"):
        config_lib.load(broken)
    listed = tmp_path / "list.yaml"
    listed.write_text(yaml.safe_dump([1, 2]))
    with pytest.raises(config_lib.ConfigError, match="must hold a mapping"):
        config_lib.load(listed)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--config", "no/such.yaml"], "mjxwalk.train: error: config file not found: no/such.yaml"),
        (
            ["--config", str(TINY_CONFIG), "--set", "env.num_envs=-2"],
            "mjxwalk.train: error: config.env.num_envs must be >= 1, got -2",
        ),
    ],
)
def test_train_cli_bad_input_is_one_line_exit_2(args, message):
    result = run_python("-m", "mjxwalk.train", *args)
    assert result.returncode == 2
    assert result.stderr.strip() == message
    assert "Traceback" not in result.stderr


def test_train_cli_runs_the_standing_demo_on_the_tiny_config():
    result = run_python("-m", "mjxwalk.train", "--config", str(TINY_CONFIG))
    assert result.returncode == 0, result.stderr[-2000:]
    out = result.stdout
    assert "trainer is not implemented yet" in out
    assert "t=   1.0 s  standing 4/4" in out
    assert "done: 4/4 standing" in out and "all states finite: True" in out
