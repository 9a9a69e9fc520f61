"""Typed run configuration: YAML loading, ``--set`` overrides and validation, all up front, and
the plan every derived number comes from.

- ``schema``: the sections (``Config`` and its parts), each key with its default and checks;
- ``loading``: ``load`` / ``from_dict`` (YAML and ``--set`` overrides, type checks, validation)
  and ``to_dict``;
- ``plan``: ``derive(cfg, backend, devices)`` -> ``Plan`` (envs, devices, replay groups, and the
  env's ``EnvPlan``: substeps, period, max steps, reward scale).

An unknown key, a value of the wrong type or a value out of range raises ``ConfigError`` with a
one-line message naming the key, which the CLIs print without a traceback.
"""

from mjxwalk.config.loading import DuplicateKeyError, from_dict, load, parse_yaml, to_dict
from mjxwalk.config.plan import (
    AUTO_NUM_ENVS,
    EnvPlan,
    Plan,
    check_divisible,
    derive,
    env_plan,
    gait_params,
    replay_groups,
    resolve,
)
from mjxwalk.config.schema import (
    ACTIVATIONS,
    COMMAND_BASES,
    EXPLORERS,
    KEEP_TARGETS,
    OPTIMIZERS,
    PHASES,
    SHAPING_PER,
    UPDATE_MODES,
    AgentConfig,
    Config,
    EnvConfig,
    GaitConfig,
    RewardConfig,
    ShapingConfig,
    SimConfig,
    StepsConfig,
    TrainConfig,
    scene_timestep,
)
from mjxwalk.errors import ConfigError

__all__ = [
    "ACTIVATIONS",
    "AUTO_NUM_ENVS",
    "COMMAND_BASES",
    "EXPLORERS",
    "KEEP_TARGETS",
    "OPTIMIZERS",
    "PHASES",
    "SHAPING_PER",
    "UPDATE_MODES",
    "AgentConfig",
    "Config",
    "ConfigError",
    "DuplicateKeyError",
    "EnvConfig",
    "EnvPlan",
    "GaitConfig",
    "Plan",
    "RewardConfig",
    "ShapingConfig",
    "SimConfig",
    "StepsConfig",
    "TrainConfig",
    "check_divisible",
    "derive",
    "env_plan",
    "from_dict",
    "gait_params",
    "load",
    "parse_yaml",
    "replay_groups",
    "resolve",
    "scene_timestep",
    "to_dict",
]
