"""Config validation, and the train CLI's one-line errors for bad input."""

from __future__ import annotations

import re

import pytest
import yaml

from mjxwalk import config as config_lib

from .conftest import REPO, TINY_CONFIG, run_python


def test_shipped_configs_load():
    cfg = config_lib.load(REPO / "configs" / "low_level.yaml")
    assert cfg.phase == "low_level"
    assert cfg.env.num_envs == "auto" and cfg.sim.contacts == "full"
    # the paper's settings (Sec. 3.6, 4.2)
    assert (cfg.env.control_hz, cfg.env.step_fraction, cfg.env.history) == (2.0, 0.05, 10)
    assert (cfg.env.episode_seconds, cfg.env.goal_square) == (600.0, 20.0)
    assert cfg.reward.max_total == 150.0 and cfg.reward.scale == 0.25
    assert cfg.agent.gamma == 0.5 and cfg.train.epsilon_start == 0.75
    assert config_lib.resolve(cfg, "cpu").env.num_envs == 16
    assert config_lib.resolve(cfg, "gpu").env.num_envs == 4096
    assert not cfg.shaping.enabled


def test_the_shaping_config_is_the_low_level_one_plus_shaping():
    low = config_lib.to_dict(config_lib.load(REPO / "configs" / "low_level.yaml"))
    shaping = config_lib.to_dict(config_lib.load(REPO / "configs" / "low_level_shaping.yaml"))
    assert shaping.pop("shaping")["enabled"] is True
    low.pop("shaping")
    assert shaping == low


def test_overrides_are_parsed_as_yaml_and_validated():
    cfg = config_lib.load(
        TINY_CONFIG, ["env.num_envs=16", "sim.joint_noise=0", "agent.hidden=[8, 4]"]
    )
    assert cfg.env.num_envs == 16
    assert cfg.sim.joint_noise == 0.0 and isinstance(cfg.sim.joint_noise, float)
    assert cfg.agent.hidden == (8, 4)
    assert config_lib.to_dict(cfg)["agent"]["hidden"] == [8, 4]
    assert config_lib.to_dict(cfg)["env"]["num_envs"] == 16


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["env.num_envs=0"], "config.env.num_envs must be a positive integer or 'auto', got 0"),
        (["env.num_envs=1.5"], "config.env.num_envs must be a positive integer or 'auto', got 1.5"),
        (
            ["env.num_envs=true"],
            "config.env.num_envs must be a positive integer or 'auto', got True",
        ),
        (
            ["env.num_envs=many"],
            "config.env.num_envs must be a positive integer or 'auto', got 'many'",
        ),
        (["agent.learning_rate=-0.1"], "config.agent.learning_rate must be > 0, got -0.1"),
        (["agent.hidden=[8, x]"], "config.agent.hidden[1] must be int, got 'x'"),
        (["env.keep_target=drift"], "config.env.keep_target must be one of"),
        (["train.min_replay=100", "train.replay_capacity=10"], "must not exceed replay_capacity"),
        (["sim.contacts=hands"], "config.sim.contacts must be one of"),
        (["phase=walking"], "config.phase must be one of"),
        (["env.nums=3"], "unknown key config.env.nums"),
        (["env=3"], "config.env must be a mapping"),
        (["num_envs"], "--set expects key=value"),
        (["seed.x=1"], "--set seed.x: seed is not a section"),
        (["shaping.per=chunk"], "config.shaping.per must be one of ['episode', 'step']"),
        (["shaping.mutation=2"], "config.shaping.mutation must be in [0.0, 1.0], got 2.0"),
        (["shaping.demos=0"], "config.shaping.demos must be in [1, 65536], got 0"),
        (
            ["phase=high_level", "shaping.enabled=true"],
            "config.shaping.enabled is for the low level only (phase is high_level)",
        ),
    ],
)
def test_bad_values_name_the_key(overrides, message):
    with pytest.raises(config_lib.ConfigError, match=re.escape(message)):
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


def test_train_cli_bad_input_in_a_real_process_is_one_line_exit_2_and_no_run_folder(tmp_path):
    """One case through a real ``python -m mjxwalk.train``: the exit status and stderr as a shell
    sees them. Every other bad input is checked in-process (``tests/test_bad_inputs.py``)."""
    run_dir = tmp_path / "run"
    result = run_python(
        "-m", "mjxwalk.train", "--config", "no/such.yaml", "--run-dir", str(run_dir)
    )
    assert result.returncode == 2
    assert result.stderr.strip() == "mjxwalk.train: error: config file not found: no/such.yaml"
    assert "Traceback" not in result.stderr
    assert not run_dir.exists()


def test_bare_config_names_resolve_against_configs():
    from mjxwalk.train import config_path

    assert config_path("low_level.yaml") == REPO / "configs" / "low_level.yaml"
    assert config_path("low_level") == REPO / "configs" / "low_level.yaml"
    assert config_path("nowhere/low_level.yaml").as_posix() == "nowhere/low_level.yaml"


@pytest.mark.parametrize("command", ["train", "evaluate", "demos"])
def test_help_is_plain_text(command, capsys):
    import importlib

    module = importlib.import_module(f"mjxwalk.{command}")
    with pytest.raises(SystemExit) as caught:
        module.parse_args(["--help"])
    assert caught.value.code == 0
    text = capsys.readouterr().out
    assert f"python -m mjxwalk.{command}" in text or command == "demos"
    assert "``" not in text and "`" not in text, text


def test_train_help_shows_that_config_is_required_unless_resuming(capsys):
    from mjxwalk import train

    with pytest.raises(SystemExit):
        train.parse_args(["--help"])
    usage = capsys.readouterr().out.split("\n\n")[0].splitlines()
    assert usage[0].startswith("usage: mjxwalk.train --config FILE ")  # not [--config FILE]
    assert usage[1].strip().startswith("mjxwalk.train --resume --run-dir DIR ")


def test_plain_drops_rest_quotes_only():
    from mjxwalk.cli import plain

    assert plain("``python -m x``: see `mjxwalk.plots`, 10**23") == (
        "python -m x: see mjxwalk.plots, 10**23"
    )
