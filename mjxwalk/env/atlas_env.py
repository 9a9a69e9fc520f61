"""What both Atlas envs are built from: the shared ``Scene`` and the env's own timing plan.

``AtlasEnv(config, mj_model=None, mjx_model=None)`` builds the ``Scene`` (models, sensors, start,
goals, measurement) and the env's ``EnvPlan``; ``LowLevelEnv`` and ``StepLevelEnv`` derive from it
and add how an action moves the robot and what they observe and reward. An env's timing is its
own: ``timing`` says how many physics steps one env step takes and how many env steps an episode
may last (one command period and ``env.episode_seconds`` at the low level, one whole-step action
and ``steps.max_actions`` at the high and mixed levels), so the config, which sits below the envs,
knows nothing of the step generator.
"""

from __future__ import annotations

import dataclasses

import mujoco
from mujoco import mjx

from mjxwalk.config import Config, scene_timestep
from mjxwalk.env import base, observe
from mjxwalk.env.scene import Scene


@dataclasses.dataclass(frozen=True)
class EnvPlan:
    """What an Atlas env derives from its config: its timing and its reward's scale."""

    dt: float  # s, one physics step
    substeps: int  # physics steps per env step
    period: float  # s of simulated time per env step
    max_steps: int  # env steps per episode: the time limit
    #: The learner's reward is ``unscaled * reward_scale / reward_span`` (``reward.scaled``): the
    #: unscaled reward spans [-reward_span, reward_span] (the low level's ``max_total``, 1 at the
    #: high and mixed levels), the learner's [-reward_scale, reward_scale] (Sec. 3.6.6: +-0.25).
    reward_scale: float
    reward_span: float


class AtlasEnv:
    """The scene and the plan of an Atlas env; a subclass gives its ``timing``."""

    #: The scaled state is clipped to this magnitude before it reaches the network
    #: (``observe.OBS_CLIP``: says why).
    observation_clip = observe.OBS_CLIP
    observation_size = base.cached_observation_size

    def __init__(
        self,
        config: Config,
        mj_model: mujoco.MjModel | None = None,
        mjx_model: mjx.Model | None = None,
    ):
        self.config = config
        self.scene = scene = Scene(config, mj_model, mjx_model)
        self.mj_model, self.mjx_model, self.atlas = scene.mj_model, scene.mjx_model, scene.atlas
        self.plan = plan = self.env_plan(config, scene.dt)
        self.dt, self.substeps, self.period = plan.dt, plan.substeps, plan.period
        self.max_steps = plan.max_steps

    @staticmethod
    def timing(config: Config, dt: float) -> tuple[int, int, float]:
        """``(substeps, max_steps, reward_span)`` for physics steps of ``dt`` s: the physics
        steps of one env step, the env steps of an episode, and the unscaled reward's bound."""
        raise NotImplementedError

    @classmethod
    def env_plan(cls, config: Config, dt: float | None = None) -> EnvPlan:
        """The env's plan for physics steps of ``dt`` s (the scene's when None): no model is
        built, so a config's timing can be read without one."""
        dt = scene_timestep() if dt is None else float(dt)
        substeps, max_steps, span = cls.timing(config, dt)
        return EnvPlan(dt, substeps, substeps * dt, max_steps, config.reward.scale, span)
