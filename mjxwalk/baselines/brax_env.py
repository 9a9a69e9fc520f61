"""The low-level env as a Brax env, for Brax's PPO trainer (``brax.training.agents.ppo.train``).

``BraxLowLevelEnv`` presents ``ContinuousLowLevel`` (the low-level env of a config with
continuous actions: the stand pose plus a bounded offset per walking joint, the same 15 joints
within the same ``env.step_fraction`` of their range as the discrete commands) through Brax's
``Env`` interface. Everything the learner meets is the low-level env's own: the body-frame
observation, the reward terms with the progress term (scaled as the Q-learner's), the falls,
goals and time limit, the 50 Hz of ``env.control_hz``, the starts and goals drawn afresh for
every episode. Where it must differ from the Q-learner's env:

- **State.** Brax's ``State``: ``pipeline_state`` is the low-level ``EnvState``, ``obs`` the
  state vector scaled to O(1) and clipped as the Q-learner's network sees it
  (``GreedyPolicy.network_input``; Brax's running normalisation then applies on top), ``reward`` the
  env's scaled reward, ``done`` 1.0 where the step ended an episode (terminal, truncated or
  invalid), as float32.
- **Auto-reset.** The low-level env restarts a finished episode itself, with a fresh start pose
  and goal; so Brax's ``EpisodeWrapper`` and ``AutoResetWrapper`` (which would cut episodes at
  its own ``episode_length`` and restart every episode of an env from the same first state) are
  not used: ``wrap_for_training`` only vmaps. Its bookkeeping is filled in here:
  ``info["truncation"]``, ``info["episode_done"]`` and ``info["episode_metrics"]`` (the ended
  episode's return, length, goal and fall, for Brax's training-metrics logger).
- **Ends.** Brax has no final observation to bootstrap from. A truncated step (the time limit,
  or the goal with ``env.goal_terminal`` false) and an invalid one (non-finite physics) are
  Brax's truncation: that step leaves the PPO loss, and nothing is bootstrapped from the next
  episode's first observation. A fall (and the goal with ``env.goal_terminal`` true) is a
  termination, as for the Q-learner.
- **Actions.** Brax's tanh-normal policy acts in (-1, 1)^15; ``ContinuousLowLevel`` clips to
  [-1, 1] and scales by the joint's ``step_fraction`` of its range. The action history in the
  observation holds these real-valued directions (the Q-learner's are in {-1, 0, 1}), and
  Eq. 13 counts a sign change between two actions as a switch, as it does for codes.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs import base as brax_base
from brax.envs.wrappers.training import VmapWrapper

from mjxwalk.baselines.continuous import ACTION_SIZE, ContinuousLowLevel


class _LowLevelActions(brax_base.Env):
    """What the two envs here share: the stand offsets as actions, on MJX."""

    @property
    def action_size(self) -> int:
        return ACTION_SIZE

    @property
    def backend(self) -> str:
        return "mjx"


class BraxLowLevelEnv(_LowLevelActions):
    """``ContinuousLowLevel`` behind Brax's ``Env``: pure and unbatched, as Brax's envs are."""

    def __init__(self, env: ContinuousLowLevel):
        self.env = env

    def reset(self, rng: jax.Array) -> brax_base.State:
        return self._state(self.env.reset(rng))

    def step(self, state: brax_base.State, action: jax.Array) -> brax_base.State:
        return self._state(self.env.step(state.pipeline_state, action))

    def _state(self, inner) -> brax_base.State:
        f32 = jnp.float32
        done = inner.done.astype(f32)
        info = inner.info  # after a finished step: the totals of the episode that ended
        return brax_base.State(
            pipeline_state=inner,
            obs=self.env.network_input(inner.obs),
            reward=inner.reward,
            done=done,
            metrics={},
            info={
                "truncation": (inner.truncated | inner.invalid).astype(f32),
                "episode_done": done,
                "episode_metrics": {
                    "sum_reward": info.total_return.astype(f32),
                    "length": info.steps.astype(f32),
                    "goal": info.reached_goal.astype(f32),
                    "fell": info.fell.astype(f32),
                },
            },
        )

    @property
    def observation_size(self) -> int:
        return self.env.observation_size


class IdleEvalEnv(_LowLevelActions):
    """A stand-in for Brax's evaluation env, whose reset costs nothing to compile.

    Brax's trainer builds its evaluator, and resets the evaluator's env, even when it never
    evaluates (``run_evals=False``); handed the real env, that would compile one more MJX
    program for nothing. Its ``reset`` returns zeros of the real observation's size and ``step``
    returns the state as it was: it is never stepped.
    """

    def __init__(self, observation_size: int):
        self._observation_size = observation_size

    def reset(self, rng: jax.Array) -> brax_base.State:
        del rng
        zero = jnp.float32(0)
        return brax_base.State(
            pipeline_state=None,
            obs=jnp.zeros(self._observation_size, jnp.float32),
            reward=zero,
            done=zero,
            metrics={},
            info={},
        )

    def step(self, state: brax_base.State, action: jax.Array) -> brax_base.State:
        del action
        return state

    @property
    def observation_size(self) -> int:
        return self._observation_size


def wrap_for_training(env, episode_length=None, action_repeat=1, randomization_fn=None):
    """Brax's ``wrap_env_fn``: the env vmapped, and nothing else (see the module docstring).

    ``episode_length`` is ignored: the env's own ``env.episode_seconds`` ends episodes.

    Raises:
        ValueError: ``action_repeat`` other than 1 or a ``randomization_fn``: neither is
            supported here.
    """
    del episode_length
    if action_repeat != 1 or randomization_fn is not None:
        raise ValueError("the low-level env supports neither action_repeat nor randomization_fn")
    return VmapWrapper(env)
