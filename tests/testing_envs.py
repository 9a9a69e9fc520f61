"""A pure-JAX toy env with the trainer's env interface, for tests that must compile in seconds.

``PointEnv`` walks a point on the plane towards a random goal with the six discrete actions of
the high and mixed levels (``phase: high_level``): each action moves it 0.2 m along one of six
headings, with a little noise drawn from the env's own key. Leaving a 3 m square is a fall,
coming within 0.3 m of the goal reaches it, and ``steps.max_actions`` truncates. An action that
repeats the previous one among the last two headings counts as dangerous, so the safeguard's
plumbing has something to count. Finished episodes reset in place, as the real envs do, through
``mjxwalk.env.base``'s ``first`` and ``finish``; it has no physics, so one step is one "sub-step"
and its trace is the point's position.

``toy_config(**sections)`` is the raw config the toy runs train with (``phase: high_level``, a
small batch, network and replay memory): each keyword names a section whose keys it overrides.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from mjxwalk.config import Config
from mjxwalk.env import base, episode

#: The toy runs' config; ``toy_config`` returns a copy with some keys changed.
TOY_CONFIG = {
    "phase": "high_level",
    "seed": 0,
    "env": {"num_envs": 8},
    "agent": {"hidden": [16, 16], "learning_rate": 0.05, "acting_refresh": 2},
    "train": {
        "total_updates": 8,
        "iterations_per_chunk": 2,
        "updates_per_iteration": 2,
        "minibatch": 16,
        "replay_capacity": 64,
        "min_replay": 8,
        "checkpoint_every": 1,
        "keep_checkpoints": 10,
        "episodes_per_chunk": 8,
        "epsilon_start": 0.5,
        "epsilon_end": 0.5,
    },
    "steps": {"max_actions": 3},
}


def toy_config(**sections: dict) -> dict:
    """A copy of ``TOY_CONFIG`` with each named section's keys overridden, e.g.
    ``toy_config(train={"total_updates": 160})``; a new copy each call, safe to change."""
    raw = {k: dict(v) if isinstance(v, dict) else v for k, v in TOY_CONFIG.items()}
    for section, values in sections.items():
        raw[section] = {**raw[section], **values} if isinstance(values, dict) else values
    return raw


NUM_ACTIONS = 6
_HEADINGS = np.stack(
    [np.cos(np.arange(NUM_ACTIONS) * np.pi / 3), np.sin(np.arange(NUM_ACTIONS) * np.pi / 3)], -1
).astype(np.float32)


@struct.dataclass
class PointState(base.TransitionCore):
    pos: jax.Array  # (2,)
    goal: jax.Array  # (2,)
    last_action: jax.Array  # int32, -1 at the start


class PointEnv:
    """See the module docstring; ``cfg`` supplies ``steps.max_actions``."""

    reward_metrics = ("reward/progress", "reward/fall")
    observation_clip = 5.0
    substeps = 1
    period = 1.0
    observation_size = base.cached_observation_size

    def __init__(self, cfg: Config, *unused):
        self.max_steps = int(cfg.steps.max_actions)

    def observation_scale(self) -> np.ndarray:
        return np.full(self.observation_size, 0.5, np.float32)

    @staticmethod
    def _obs(pos, goal, last_action):
        last = jnp.asarray(last_action, jnp.float32)[None] / NUM_ACTIONS
        return jnp.concatenate([pos, goal, goal - pos, last]).astype(jnp.float32)

    def reset(self, key: jax.Array) -> PointState:
        key, goal_key = jax.random.split(key)
        goal = jax.random.uniform(goal_key, (2,), minval=-2.0, maxval=2.0)
        pos = jnp.zeros(2, jnp.float32)
        return base.first(
            PointState,
            obs=self._obs(pos, goal, -1),
            distance=jnp.linalg.norm(goal),
            metrics={name: jnp.float32(0) for name in self.reward_metrics},
            key=key,
            pos=pos,
            goal=goal,
            last_action=jnp.int32(-1),
        )

    def dangerous(self, state: PointState, action: jax.Array) -> jax.Array:
        return (action == state.last_action) & (action >= 4)

    def allowed(self, state: PointState) -> jax.Array:
        return jax.vmap(lambda a: ~self.dangerous(state, a))(jnp.arange(NUM_ACTIONS))

    def step(self, state: PointState, action: jax.Array, attempted_dangerous=None) -> PointState:
        key, noise_key = jax.random.split(state.key)
        move = jnp.asarray(_HEADINGS)[action] * 0.2 + 0.02 * jax.random.normal(noise_key, (2,))
        pos = state.pos + move
        before = jnp.linalg.norm(state.goal - state.pos)
        distance = jnp.linalg.norm(state.goal - pos)
        fell = jnp.max(jnp.abs(pos)) > 3.0
        reached = (distance < 0.3) & ~fell
        steps = state.steps + 1
        terminal = fell | reached
        truncated = (steps >= self.max_steps) & ~terminal
        progress = before - distance
        reward = jnp.where(fell, -0.25, jnp.clip(progress, -0.25, 0.25)).astype(jnp.float32)
        attempted = (
            self.dangerous(state, action) if attempted_dangerous is None else attempted_dangerous
        )
        no = jnp.bool_(False)
        end = episode.Outcome(
            finite=jnp.bool_(True),
            fell=fell,
            reached=reached,
            terminal=terminal,
            truncated=truncated,
            invalid=no,
            done=terminal | truncated,
        )
        # a finished episode starts over; the transition keeps what it reached and its totals
        return base.finish(
            state.replace(key=key),
            end,
            self.reset,
            obs=self._obs(pos, state.goal, action),
            reward=reward,
            distance=distance,
            attempted=attempted,
            metrics={"reward/progress": progress, "reward/fall": fell.astype(jnp.float32)},
            pos=pos,
            last_action=jnp.asarray(action, jnp.int32),
        )

    def step_traced(self, state: PointState, action: jax.Array, every: int, attempted=None):
        """``step``, and the position it reached (before any reset): (1, 2)."""
        base.trace_every(every, self.substeps)
        after = self.step(state, action, attempted)
        return after, after.final_obs[None, :2]  # the observation opens with the position
