"""The env interface every mjxwalk env implements, and the transition core every env state holds.

An env is unbatched and pure: ``reset(key)`` starts an episode, ``step(state, action)`` runs one
action to its end and resets a finished episode in place, so the trainer can ``vmap`` a batch and
``lax.scan`` it without ever waiting on one env. ``Env`` declares what the trainer, the evaluation
and the tests rely on; nothing else of an env is read outside it.

Every env state is a ``TransitionCore`` subclass: the core holds what the learner and the metrics
read (observations, reward, end flags, the episode's running totals and ``EpisodeInfo``, the
step's metrics, the env's own key), the subclass what only its env needs (physics data, goal,
action history). ``first`` builds an episode's first state, ``finish`` a step's result (auto-reset
included), so no env spells the core out field by field.

A new env: a state class deriving from ``TransitionCore``; ``reset`` ending in ``first`` and
``step`` in ``finish``; the ``Env`` members; its phase in ``mjxwalk.phases``; and a line in
``tests/test_env_interface.py``'s list.
"""

from __future__ import annotations

import functools
import operator
from typing import Protocol, runtime_checkable

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from mjxwalk.env import episode


@struct.dataclass
class EpisodeInfo:
    """Running totals of the current episode; on a finished transition, of the one that ended."""

    steps: jax.Array  # int32, actions performed
    total_return: jax.Array  # float32, sum of scaled rewards
    fell: jax.Array  # bool
    reached_goal: jax.Array  # bool
    distance: jax.Array  # float32, m to the goal at the end of the step
    dangerous: jax.Array  # int32, dangerous actions attempted (the safeguard's count)
    # bool: at some command step, the CoM over one foot with the other off the floor (Sec. 4.4,
    # ``episode.weight_shifted``); measured at the low level only, False at the high and mixed
    weight_shifted: jax.Array


@struct.dataclass
class TransitionCore:
    """What every env state holds for the learner and the metrics (no batch axis).

    After a finished step ``obs`` is the next episode's first observation and ``final_obs`` the
    one the finished episode reached (the learner bootstraps from it); otherwise they are equal.
    """

    obs: jax.Array  # (observation_size,) float32
    final_obs: jax.Array  # (observation_size,) the observation reached, before any auto-reset
    reward: jax.Array  # () float32, scaled (``mjxwalk.env.reward.scaled``)
    terminal: jax.Array  # () bool: fell or reached the goal; no bootstrap
    truncated: jax.Array  # () bool: the time limit; bootstrap from final_obs
    invalid: jax.Array  # () bool: non-finite physics; the transition stays out of replay
    steps: jax.Array  # () int32 actions in this episode
    episode_return: jax.Array  # () float32 so far
    dangerous: jax.Array  # () int32 dangerous actions attempted in this episode
    info: EpisodeInfo  # of the transition just taken
    metrics: dict[str, jax.Array]  # the env's reward_metrics (unscaled terms) and counters
    key: jax.Array  # the env's own random key

    @property
    def done(self) -> jax.Array:
        return self.terminal | self.truncated | self.invalid


def first(cls, *, obs, distance, metrics, key, **fields):
    """An episode's first state, as ``cls`` (a ``TransitionCore`` subclass).

    Args:
        cls: The env's state class.
        obs: The first observation.
        distance: m to the goal (``EpisodeInfo.distance``).
        metrics: Every metric at its zero.
        key: The key the state keeps.
        **fields: The subclass's own fields.
    """
    zero_f, zero_i, false = jnp.float32(0), jnp.int32(0), jnp.bool_(False)
    info = EpisodeInfo(
        steps=zero_i,
        total_return=zero_f,
        fell=false,
        reached_goal=false,
        distance=distance,
        dangerous=zero_i,
        weight_shifted=false,
    )
    return cls(
        obs=obs,
        final_obs=obs,
        reward=zero_f,
        terminal=false,
        truncated=false,
        invalid=false,
        steps=zero_i,
        episode_return=zero_f,
        dangerous=zero_i,
        info=info,
        metrics=metrics,
        key=key,
        **fields,
    )


def finish(
    state: TransitionCore,
    end: episode.Outcome,
    reset,
    *,
    obs,
    reward,
    distance,
    attempted,
    metrics,
    milestone=None,
    **changes,
):
    """The state a step from ``state`` reached, restarted in place where ``end.done``.

    The episode's running totals advance (one more action, ``reward`` added to the return,
    ``attempted`` to the dangerous count); ``state.key`` splits into the key the new state keeps
    and the one ``reset`` starts the next episode with. A non-finite step's observation and goal
    distance are zeroed, so no NaN reaches the learner. The end flags come from ``end``
    (``episode.outcome``), and ``episode.auto_reset`` keeps the finished transition's
    ``final_obs``, reward, flags, info and metrics. The env's own fields are ``state``'s but for
    ``changes``.

    Args:
        state: The state the step started from.
        end: The step's outcome.
        reset: The env's ``reset``, for the next episode.
        obs: The observation reached.
        reward: The scaled reward.
        distance: m to the goal now.
        attempted: bool, whether the action first chosen was dangerous.
        metrics: The step's metrics.
        milestone: ``EpisodeInfo.weight_shifted``, the low level's milestone so far; None: False.
        **changes: The env's own fields that the step changed.
    """
    key, reset_key = jax.random.split(state.key)
    steps = state.steps + 1
    episode_return = state.episode_return + reward
    dangerous = state.dangerous + jnp.asarray(attempted, jnp.int32)
    clean = lambda x: jnp.where(end.finite, x, 0.0)  # noqa: E731
    info = EpisodeInfo(
        steps=steps,
        total_return=episode_return,
        fell=end.fell,
        reached_goal=end.reached,
        distance=clean(distance),
        dangerous=dangerous,
        weight_shifted=jnp.bool_(False) if milestone is None else milestone,
    )
    stepped = state.replace(
        obs=clean(obs),
        final_obs=clean(obs),
        reward=reward,
        terminal=end.terminal,
        truncated=end.truncated,
        invalid=end.invalid,
        steps=steps,
        episode_return=episode_return,
        dangerous=dangerous,
        info=info,
        metrics=metrics,
        key=key,
        **changes,
    )
    # Auto-reset: a finished env starts its next episode now, so a vmapped batch never waits.
    return episode.auto_reset(stepped, reset(reset_key), end.done)


def trace_every(every, substeps: int) -> int:
    """``step_traced``'s ``every`` as a static int, checked to divide ``substeps``."""
    every = operator.index(every)  # a static int: it sets the trace's shape
    if not 1 <= every <= substeps or substeps % every:
        raise ValueError(f"every must divide the {substeps} sub-steps, got {every!r}")
    return every


def observation_size(env) -> int:
    """The length of ``env``'s observation, from the shape ``reset`` returns (nothing runs)."""
    key = jax.ShapeDtypeStruct((2,), jnp.uint32)
    return int(jax.eval_shape(env.reset, key).obs.shape[-1])


#: ``observation_size`` as a class attribute: computed on first use, then kept.
cached_observation_size = functools.cached_property(observation_size)


@runtime_checkable
class Env(Protocol):
    """What every env offers the trainer, the evaluation and the tests (all pure, unbatched)."""

    substeps: int  # physics steps per env step
    period: float  # simulated seconds per env step
    max_steps: int  # env steps per episode (the time limit)
    reward_metrics: tuple[str, ...]  # the metrics the trainer averages: reward/<term>, ...
    observation_clip: float  # the network sees the scaled state clipped to +-this

    @property
    def observation_size(self) -> int:
        """The observation's length (``observation_size``: from ``reset``'s shape)."""
        ...

    def observation_scale(self) -> np.ndarray:
        """float32 (observation_size,): per-entry factors that bring the state to O(1)."""
        ...

    def reset(self, key: jax.Array) -> TransitionCore:
        """A new episode."""
        ...

    def step(
        self, state: TransitionCore, action: jax.Array, attempted_dangerous: jax.Array | None = None
    ) -> TransitionCore:
        """One action to its end; a finished episode restarts in place. ``attempted_dangerous``:
        whether the action first chosen was dangerous (the safeguard replaced it); None judges
        ``action`` itself."""
        ...

    def step_traced(
        self,
        state: TransitionCore,
        action: jax.Array,
        every: int,
        attempted_dangerous: jax.Array | None = None,
    ) -> tuple[TransitionCore, jax.Array]:
        """``step``, and the pose after every ``every``-th physics step of it (a divisor of
        ``substeps``): (substeps // every, ...), of the episode stepped, for playback."""
        ...

    def allowed(self, state: TransitionCore) -> jax.Array:
        """bool: the action choices the safeguard lets through in ``state`` (Sec. 3.3.2.7)."""
        ...

    def dangerous(self, state: TransitionCore, action: jax.Array) -> jax.Array:
        """bool (): whether the safeguard judges ``action`` dangerous in ``state``."""
        ...
