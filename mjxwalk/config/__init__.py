"""Typed run configuration: YAML loading, ``--set`` overrides and validation, all up front, and
the plan every derived number comes from.

- ``schema``: the sections (``Config`` and its parts), each key with its default and checks;
- ``loading``: ``load`` / ``from_dict`` (YAML and ``--set`` overrides, type checks, validation)
  and ``to_dict``;
- ``plan``: ``derive(cfg, backend, devices)`` -> ``Plan`` (envs, devices, replay groups; an env's
  own timing is its own, ``mjxwalk.env.atlas_env.EnvPlan``).

An unknown key, a value of the wrong type or a value out of range raises ``ConfigError`` with a
one-line message naming the key, which the CLIs print without a traceback.
"""

from mjxwalk.config.loading import DuplicateKeyError, from_dict, load, parse_yaml, to_dict
from mjxwalk.config.plan import (
    AUTO_NUM_ENVS,
    Plan,
    check_divisible,
    derive,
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
    whole_steps,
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
    "GaitConfig",
    "Plan",
    "RewardConfig",
    "ShapingConfig",
    "SimConfig",
    "StepsConfig",
    "TrainConfig",
    "check_divisible",
    "derive",
    "from_dict",
    "load",
    "parse_yaml",
    "replay_groups",
    "resolve",
    "scene_timestep",
    "to_dict",
    "whole_steps",
]
