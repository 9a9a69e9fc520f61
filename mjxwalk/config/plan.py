"""What a run derives from its config for a backend and a device count: ``derive`` -> ``Plan``.

``derive(cfg, backend, devices)`` fixes what the config leaves open (``num_envs: auto``, the
replay groups) and checks that the batch splits over the devices. An env's own numbers (its
timing and reward scale) are the env's: ``mjxwalk.env.atlas_env.EnvPlan``. The command period's
whole number of physics steps is already checked when the config is validated
(``EnvConfig.validate``).
"""

from __future__ import annotations

import dataclasses
import math

from mjxwalk import sim_impl
from mjxwalk.config.schema import Config
from mjxwalk.errors import ConfigError

#: What ``num_envs: auto`` becomes on each JAX backend.
AUTO_NUM_ENVS = {"cpu": 16, "gpu": 4096, "cuda": 4096, "rocm": 4096, "tpu": 4096}


@dataclasses.dataclass(frozen=True)
class Plan:
    """What a run derives from its config for a backend and a device count (``derive``)."""

    num_envs: int  # env.num_envs, "auto" resolved for the backend
    devices: int  # the devices the trainer spreads over
    replay_groups: int  # the replay memory's env groups (``replay_groups``)


def resolve(config: Config, backend: str) -> Config:
    """The config with every ``auto`` value fixed for ``backend`` (``jax.default_backend()``).

    Every command resolves its config here before it writes anything, so this is also where the
    config meets the machine: ``sim.impl: warp`` without Warp or an NVIDIA GPU is refused.
    """
    sim_impl.check(config.sim.impl)
    if config.env.num_envs != "auto":
        return config
    env = dataclasses.replace(config.env, num_envs=AUTO_NUM_ENVS.get(backend, 16))
    return dataclasses.replace(config, env=env)


def replay_groups(cfg: Config) -> int:
    """The replay memory's env groups (``train.replay_groups``; 1 in ``paper`` mode)."""
    t = cfg.train
    if t.mode != "replay":
        return 1
    if t.replay_groups == "auto":
        return math.gcd(int(cfg.env.num_envs), t.minibatch, t.replay_capacity)
    if int(cfg.env.num_envs) % t.replay_groups:
        raise ConfigError(
            f"config.train.replay_groups ({t.replay_groups}) must divide env.num_envs"
            f" ({cfg.env.num_envs})"
        )
    return t.replay_groups


def check_divisible(cfg: Config, devices: int) -> None:
    """One-line errors for a batch that does not split evenly over ``devices``."""
    t = cfg.train
    sizes = [("env.num_envs", int(cfg.env.num_envs))]
    if t.mode == "replay":
        sizes += [("train.minibatch", t.minibatch), ("train.replay_capacity", t.replay_capacity)]
    for name, size in sizes:
        if size % devices:
            raise ConfigError(
                f"config.{name} ({size}) must divide by the device count ({devices});"
                " change it or set train.devices"
            )
    groups = replay_groups(cfg)
    if t.mode == "replay" and groups % devices:
        raise ConfigError(
            f"config.train.replay_groups ({groups}) must divide by the device count ({devices})"
        )


def derive(cfg: Config, backend: str, devices: int = 1) -> Plan:
    """The run's plan on ``backend`` (``jax.default_backend()``) over ``devices`` devices.

    Raises:
        ConfigError: The replay groups do not divide the batch, or the batch does not split
            evenly over the devices.
    """
    cfg = resolve(cfg, backend)
    check_divisible(cfg, devices)
    return Plan(
        num_envs=int(cfg.env.num_envs),
        devices=devices,
        replay_groups=replay_groups(cfg),
    )
