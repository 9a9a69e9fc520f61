"""The greedy policy of a config: what acting needs, and nothing of training.

``make_policy(cfg, env)`` builds the Q-network of ``agent.*``, the phase's action space (the
greedy per-joint builder of Sec. 3.6.3 at the low level) and the safeguard (Sec. 3.3.2.7, 4.2),
on the env's observation scaling. ``GreedyPolicy.act(params, env_state, key)`` is the action of
a batch of envs. The trainer acts through it (adding its explorer and shaping between the greedy
choice and the safeguard), and the evaluation restores a checkpoint's parameters into it
(``abstract_params``) without building a trainer: no replay memory, optimiser or env batch.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from mjxwalk import phases
from mjxwalk.agent import factorised
from mjxwalk.agent.network import QNetwork
from mjxwalk.agent.spaces import ActionSpace
from mjxwalk.config import Config


class Acted(NamedTuple):
    """The choice of an action for a batch of envs (``GreedyPolicy.act``, ``Trainer.act``), and
    where it came from."""

    action: jax.Array
    explored: jax.Array  # bool: not the greedy action, by the explorer's or shaping's choice
    attempted: jax.Array  # bool: the safeguard judged the chosen action dangerous
    shaped: jax.Array  # bool: a shaping demonstration's action (possibly mutated)
    demo_match: jax.Array  # bool: on a shaped step, the greedy action equals the demonstration's
    demo_joint_match: jax.Array  # float32: on a shaped step, the fraction of joints that agree


@dataclasses.dataclass(frozen=True)
class GreedyPolicy:
    """The greedy action of ``env``'s states under a config's network and action space."""

    env: Any  # mjxwalk.env.base.Env: its observation scaling, and the safeguard's judgement
    space: ActionSpace
    network: Any  # a flax module: (params, network input, action values) -> Q
    obs_scale: jax.Array
    obs_clip: float
    safe_mode: bool  # steps.safe_mode: a dangerous action becomes the best safe one by Q

    def network_input(self, obs: jax.Array) -> jax.Array:
        """The raw state, scaled to O(1) and clipped: the env's ``observation_scale`` and
        ``observation_clip``."""
        return jnp.clip(obs * self.obs_scale, -self.obs_clip, self.obs_clip)

    def q_values(self, params, obs: jax.Array, action_values: jax.Array) -> jax.Array:
        """Q(s, a) for a batch of raw observations and network action inputs."""
        return jax.vmap(self.network.apply, in_axes=(None, 0, 0))(
            params, self.network_input(obs), action_values
        )

    def greedy(self, params, obs: jax.Array, key: jax.Array, allowed: jax.Array | None = None):
        """The greedy action and its Q for a batch of raw observations (one key each); with a
        batch of ``allowed`` masks (the safeguard's), the best allowed action."""
        keys = jax.random.split(key, obs.shape[0])
        if allowed is None:
            return jax.vmap(self.space.greedy, in_axes=(None, None, 0, 0))(
                self.network, params, self.network_input(obs), keys
            )
        return jax.vmap(self.space.greedy, in_axes=(None, None, 0, 0, 0))(
            self.network, params, self.network_input(obs), keys, allowed
        )

    def safeguard(self, params, env_state, action: jax.Array, key: jax.Array):
        """``(action, attempted)``: whether the env judges each chosen action dangerous, and
        with ``safe_mode`` the best safe action by Q in place of a dangerous one. ``key`` is the
        greedy choice's own, so that the safe choice breaks ties as it did."""
        attempted = jax.vmap(self.env.dangerous)(env_state, action)
        if self.safe_mode:
            allowed = jax.vmap(self.env.allowed)(env_state)
            safe, _, _ = self.greedy(params, env_state.obs, key, allowed)
            action = jnp.where(attempted, safe, action)
        return action, attempted

    def act(self, params, env_state, key: jax.Array, updates=None, explore_on: bool = False):
        """The greedy action of a batch of envs, through the safeguard, as an ``Acted``.
        ``updates`` and ``explore_on`` (False) take the trainer's signature: a policy never
        explores."""
        del updates
        if explore_on:
            raise ValueError("a GreedyPolicy does not explore; the trainer's act does")
        act_key, _ = jax.random.split(key)  # the trainer's split: the same ties broken alike
        greedy, _, _ = self.greedy(params, env_state.obs, act_key)
        action, attempted = self.safeguard(params, env_state, greedy, act_key)
        none = jnp.zeros(env_state.obs.shape[0], bool)
        return Acted(action, none, attempted, none, none, jnp.zeros(none.shape, jnp.float32))

    def init_params(self, key: jax.Array):
        """Fresh network parameters (what the trainer's ``init`` starts from)."""
        dummy_obs = jnp.zeros(self.env.observation_size, jnp.float32)
        return self.network.init(key, dummy_obs, jnp.zeros(self.space.num_values))

    def abstract_params(self):
        """The parameters' shapes and dtypes: a checkpoint's restore template."""
        return jax.eval_shape(self.init_params, jax.random.PRNGKey(0))


def make_network(cfg: Config):
    """The Q-network of ``agent.*``: factorised (one head per joint) or the paper's."""
    a = cfg.agent
    kind = factorised.FactorisedQNetwork if a.value == "factorised" else QNetwork
    return kind(hidden=tuple(a.hidden), activation=a.activation, layer_norm=a.layer_norm)


def make_policy(cfg: Config, env) -> GreedyPolicy:
    """The greedy policy of a resolved config on ``env`` (``mjxwalk.phases.make_env``, or a
    test's env). The parameters are ``act``'s first argument: one policy serves any checkpoint
    of the config."""
    return GreedyPolicy(
        env=env,
        space=phases.action_space(cfg),
        network=make_network(cfg),
        obs_scale=jnp.asarray(env.observation_scale()),
        obs_clip=env.observation_clip,
        safe_mode=cfg.steps.safe_mode,
    )
