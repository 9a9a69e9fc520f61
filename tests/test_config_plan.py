"""The derived plans: the run's (``mjxwalk.config.derive``) and each Atlas env's own timing
(``AtlasEnv.env_plan``, read from the config without building a model)."""

from __future__ import annotations

import re

import pytest

from mjxwalk import config as config_lib
from mjxwalk.env import stepgen
from mjxwalk.env.low_level import LowLevelEnv
from mjxwalk.env.step_level import StepLevelEnv, gait_params

from .conftest import REPO, TINY_CONFIG

TINY_HIGH = REPO / "tests" / "data" / "tiny_high.yaml"


def test_the_tiny_run_plan(tiny_config):
    plan = config_lib.derive(tiny_config, "cpu", 1)
    assert (plan.num_envs, plan.devices, plan.replay_groups) == (4, 1, 4)
    env = LowLevelEnv.env_plan(tiny_config)
    assert (env.dt, env.substeps, env.period, env.max_steps) == (0.005, 100, 0.5, 1200)
    assert (env.reward_scale, env.reward_span) == (0.25, 150.0)


def test_the_step_levels_take_one_whole_action_per_env_step():
    cfg = config_lib.load(TINY_HIGH)
    env = StepLevelEnv.env_plan(cfg)
    gait = gait_params(cfg)
    assert env.substeps == stepgen.action_steps(gait, 0.005) == 1280
    assert env.period == pytest.approx(6.4) and env.max_steps == cfg.steps.max_actions == 3
    assert (env.reward_scale, env.reward_span) == (0.25, 1.0)


def test_auto_envs_follow_the_backend_and_the_batch_must_split_over_the_devices():
    cfg = config_lib.load(TINY_CONFIG, ["env.num_envs=auto"])
    assert config_lib.derive(cfg, "cpu").num_envs == 16
    assert config_lib.derive(cfg, "gpu", 4).num_envs == 4096
    with pytest.raises(config_lib.ConfigError, match=r"env.num_envs \(16\) must divide by the"):
        config_lib.derive(cfg, "cpu", 3)


def test_the_command_period_must_be_whole_physics_steps_when_the_config_loads():
    message = (
        "config.env.control_hz: the command period 0.3333333333333333 s must be a whole number of"
        " physics steps of 0.005 s"
    )
    with pytest.raises(config_lib.ConfigError, match=re.escape(message)):
        config_lib.load(TINY_CONFIG, ["env.control_hz=3"])
    assert config_lib.load(TINY_CONFIG, ["env.control_hz=100"]).env.control_hz == 100.0


def test_the_scene_timestep_is_the_models_and_the_env_plans_without_a_model(low_env, mj_model):
    assert config_lib.scene_timestep() == mj_model.opt.timestep
    env = low_env.env
    assert env.plan == LowLevelEnv.env_plan(env.config)
    assert (env.substeps, env.period, env.max_steps) == (100, 0.5, 1200)
