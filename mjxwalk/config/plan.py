"""Every number a run derives from its config, in one place: ``derive`` -> a frozen ``Plan``.

``derive(cfg, backend, devices)`` fixes what the config leaves open (``num_envs: auto``, the
replay groups) and checks that the batch splits over the devices; ``env_plan(cfg)`` is the env's
part (its timing and reward scale), which every env derives from its config the same way. The
command period's whole number of physics steps is already checked when the config is validated
(``EnvConfig.validate``).
"""

from __future__ import annotations

import dataclasses
import math

from mjxwalk import sim_impl
from mjxwalk.config.schema import Config, scene_timestep, whole_steps
from mjxwalk.env import stepgen
from mjxwalk.errors import ConfigError

#: What ``num_envs: auto`` becomes on each JAX backend.
AUTO_NUM_ENVS = {"cpu": 16, "gpu": 4096, "cuda": 4096, "rocm": 4096, "tpu": 4096}


@dataclasses.dataclass(frozen=True)
class EnvPlan:
    """What an env derives from its config: its timing and its reward's scale."""

    dt: float  # s, one physics step
    substeps: int  # physics steps per env step
    period: float  # s of simulated time per env step
    max_steps: int  # env steps per episode: the time limit
    #: The learner's reward is ``unscaled * reward_scale / reward_span`` (``reward.scaled``): the
    #: unscaled reward spans [-reward_span, reward_span] (the low level's ``max_total``, 1 at the
    #: high and mixed levels), the learner's [-reward_scale, reward_scale] (Sec. 3.6.6: +-0.25).
    reward_scale: float
    reward_span: float


@dataclasses.dataclass(frozen=True)
class Plan:
    """What a run derives from its config for a backend and a device count (``derive``)."""

    num_envs: int  # env.num_envs, "auto" resolved for the backend
    devices: int  # the devices the trainer spreads over
    replay_groups: int  # the replay memory's env groups (``replay_groups``)
    env: EnvPlan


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


def gait_params(cfg: Config) -> stepgen.GaitParams:
    """The step generator's gait from the config's ``gait`` section."""
    g = cfg.gait
    return stepgen.GaitParams(
        step_length=g.step_length,
        step_height=g.step_height,
        stance_width=g.stance_width,
        turn_angle=math.radians(g.turn_deg),
        turn_creep=math.radians(g.turn_creep_deg),
        shift=g.shift,
        lift=g.lift,
        swing=g.swing,
        place=g.place,
        shift_back=g.shift_back,
    )


def env_plan(cfg: Config, dt: float | None = None) -> EnvPlan:
    """The env's timing and reward scale for physics steps of ``dt`` s (the scene's when None).

    At the low level one env step is one command period (``1 / env.control_hz``) and an episode
    lasts ``env.episode_seconds``; at the high and mixed levels one env step is one whole-step
    action (``stepgen.action_steps`` of the gait) and an episode ``steps.max_actions`` of them.
    """
    dt = scene_timestep() if dt is None else float(dt)
    if cfg.phase == "low_level":
        substeps = whole_steps("config.env", 1.0 / cfg.env.control_hz, dt)
        period = substeps * dt
        max_steps = math.ceil(cfg.env.episode_seconds / period - 1e-9)
        span = cfg.reward.max_total
    else:
        substeps = stepgen.action_steps(gait_params(cfg), dt)
        period = substeps * dt
        max_steps = cfg.steps.max_actions
        span = 1.0
    return EnvPlan(dt, substeps, period, max_steps, cfg.reward.scale, span)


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
        env=env_plan(cfg),
    )
