"""The low-level env with continuous actions: the stand pose plus a bounded offset per joint.

A continuous action is 15 real numbers, one per walking joint in the order of
``mjxwalk.atlas.WALKING_JOINT_NAMES``. Each is clipped to [-1, 1] (a non-finite one reads as 0,
as an invalid field of a code reads as keep) and used as that joint's direction in
``LowLevelEnv.command``: with ``env.command_base: stand`` the joint's target is its stand angle
plus the direction times ``env.step_fraction`` of its range, clipped to the range. So +1, 0 and
-1 are exactly the discrete commands increase, keep and decrease, and every value between is an
offset between them; the reward, the episode ends, the auto-reset and the observation are the
low-level env's own (``LowLevelEnv.step_directions``). The action history in the observation
holds the clipped directions, real-valued here where the Q-learner's are in {-1, 0, 1}.

``ContinuousLowLevel`` has what the evaluation reads of an env (``mjxwalk.evaluation.rollout``)
and Brax's adapter builds on it (``mjxwalk.baselines.brax_env``); it needs no Brax.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mjxwalk import actions
from mjxwalk.config import Config
from mjxwalk.env import observe
from mjxwalk.env.low_level import EnvState, LowLevelEnv
from mjxwalk.errors import ConfigError

#: Entries in a continuous action: one per walking joint, 15.
ACTION_SIZE = actions.NUM_JOINTS


def check_config(config: Config) -> None:
    """Refuses a config whose actions are not the stand pose plus an offset.

    Raises:
        ConfigError: ``phase`` is not ``low_level`` or ``env.command_base`` is not ``stand``.
    """
    if config.phase != "low_level":
        raise ConfigError(
            f"the continuous-action baseline needs phase: low_level, got {config.phase}"
        )
    if config.env.command_base != "stand":
        raise ConfigError(
            "the continuous-action baseline needs env.command_base: stand (targets are the stand"
            f" pose plus a bounded offset), got {config.env.command_base}"
        )


class ContinuousLowLevel:
    """``LowLevelEnv`` stepped by continuous actions (15,) in [-1, 1]; pure and unbatched."""

    def __init__(self, low: LowLevelEnv):
        check_config(low.config)
        self.low = low
        self.config = low.config
        self.atlas = low.atlas
        self.dt, self.substeps, self.period = low.dt, low.substeps, low.period
        self.max_steps = low.max_steps
        self.reward_metrics = low.reward_metrics
        self.obs_scale = jnp.asarray(low.observation_scale())

    @property
    def observation_size(self) -> int:
        return self.low.observation_size

    def observation_scale(self):
        return self.low.observation_scale()

    @staticmethod
    def directions(action: jax.Array) -> jax.Array:
        """float32 (15,) joint directions: ``action`` clipped to [-1, 1], non-finite as 0."""
        action = jnp.asarray(action, jnp.float32)
        return jnp.clip(jnp.where(jnp.isfinite(action), action, 0.0), -1.0, 1.0)

    def network_input(self, obs: jax.Array) -> jax.Array:
        """The raw state scaled to O(1) and clipped, as the Q-learner's network sees it
        (``GreedyPolicy.network_input``)."""
        return jnp.clip(obs * self.obs_scale, -observe.OBS_CLIP, observe.OBS_CLIP)

    def reset(self, key: jax.Array) -> EnvState:
        return self.low.reset(key)

    def dangerous(self, state: EnvState, action: jax.Array) -> jax.Array:
        """Whether ``action`` moves a walking joint further past its Eq. 15 threshold (the
        safeguard's count; ``LowLevelEnv.dangerous_directions``)."""
        return self.low.dangerous_directions(state, self.directions(action))

    def step(
        self, state: EnvState, action: jax.Array, attempted_dangerous: jax.Array | None = None
    ) -> EnvState:
        """One command period under ``action``; a finished episode restarts in place."""
        return self.low.step_directions(state, self.directions(action), attempted_dangerous)

    def step_traced(
        self,
        state: EnvState,
        action: jax.Array,
        every: int,
        attempted_dangerous: jax.Array | None = None,
    ) -> tuple[EnvState, jax.Array]:
        """``step``, and ``qpos`` after every ``every``-th physics sub-step (``step_traced``)."""
        return self.low.step_directions(
            state, self.directions(action), attempted_dangerous, every=every
        )
