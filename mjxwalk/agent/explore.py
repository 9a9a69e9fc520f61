"""Exploration: epsilon-greedy (Sec. 3.4.3) behind an interface a shaping explorer can share.

Sec. 3.4.3: "A random value between zero and one is generated, and if it is less than some value
epsilon, then a random action is selected instead of the action selected by the neural network."
Sec. 3.6.4 adds shaping (replaying recorded actions, possibly mutated), and the high level has
simulated annealing (``mjxwalk.agent.anneal``). Each is an ``Explorer``:
``(key, greedy_action, step, env_state) -> (action, explored)``, so the trainer does not care which
one it holds; ``env_state`` (one env's state) is there for explorers that look at the state.
``explored`` is returned so the metrics can count how often the policy was overridden.

Everything is a ``jnp.where`` on a coin flip, so it is pure, jit- and vmap-friendly, and works
for any action pytree: uint32 low-level codes, int32 high-level ids, or one-hots.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import chex
import jax
import jax.numpy as jnp


class Explorer(Protocol):
    """Replaces (or keeps) the greedy action of one environment at one step.

    Args:
        key: PRNG key, used once (split inside if more draws are needed).
        greedy_action: the action the network chose (any pytree, unbatched).
        step: int (), the global environment step, for schedules.
        env_state: the env's state (unbatched); explorers that do not need it ignore it.

    Returns:
        ``(action, explored)``: an action pytree like ``greedy_action``, and bool () True where it
        is not the greedy one by the explorer's choice.
    """

    def __call__(
        self, key: jax.Array, greedy_action: chex.ArrayTree, step: jax.Array, env_state=None
    ) -> tuple[chex.ArrayTree, jax.Array]: ...


def epsilon_greedy(
    key: jax.Array,
    greedy_action: chex.ArrayTree,
    random_action: chex.ArrayTree,
    epsilon: float | jax.Array,
) -> tuple[chex.ArrayTree, jax.Array]:
    """``random_action`` with probability ``epsilon``, else ``greedy_action``.

    Args:
        key: PRNG key for the coin.
        greedy_action: pytree of arrays.
        random_action: pytree of the same structure, shapes and dtypes.
        epsilon: probability in [0, 1], scalar. 0 never explores, 1 always does, since the coin
            is drawn from [0, 1).

    Returns:
        ``(action, explored)`` with ``explored`` bool ().
    """
    chex.assert_rank(epsilon, 0)
    chex.assert_trees_all_equal_shapes_and_dtypes(greedy_action, random_action)
    explored = jax.random.uniform(key) < epsilon
    action = jax.tree.map(lambda r, g: jnp.where(explored, r, g), random_action, greedy_action)
    return action, explored


def linear_epsilon(step: jax.Array | int, start: float, end: float, decay_steps: int) -> jax.Array:
    """Epsilon falling linearly from ``start`` at step 0 to ``end`` at ``decay_steps``, then flat.

    Args:
        step: the global step (int, any integer dtype; steps past ``decay_steps`` clip).
        start: epsilon at step 0.
        end: epsilon from ``decay_steps`` on.
        decay_steps: length of the ramp, > 0 (a Python int).

    Returns:
        float32 ().

    Raises:
        ValueError: ``decay_steps`` < 1 or an epsilon outside [0, 1].
    """
    if decay_steps < 1:
        raise ValueError(f"decay_steps must be at least 1, got {decay_steps}")
    for name, value in (("start", start), ("end", end)):
        if not 0.0 <= value <= 1.0:
            raise ValueError(f"epsilon {name} must be in [0, 1], got {value}")
    # float32 counts exactly only to 2**24 steps; the fraction is clipped to 1 at decay_steps,
    # so the rounding past that is invisible, and before it is below 1e-7 of the ramp.
    frac = jnp.clip(jnp.asarray(step).astype(jnp.float32) / decay_steps, 0.0, 1.0)
    return jnp.asarray(start + frac * (end - start), jnp.float32)


def make_epsilon_greedy(
    start: float,
    end: float,
    decay_steps: int,
    random_action_fn: Callable[[jax.Array], chex.ArrayTree],
) -> Explorer:
    """An ``Explorer`` doing epsilon-greedy on the ``linear_epsilon`` schedule.

    Args:
        start: epsilon at step 0.
        end: final epsilon.
        decay_steps: ramp length in steps.
        random_action_fn: key -> a uniformly random action, shaped like the greedy one (e.g.
            ``mjxwalk.actions.random_code``, or ``randint`` over the 6 high-level ids).

    Returns:
        ``explore(key, greedy_action, step, env_state=None) -> (action, explored)``.
    """
    linear_epsilon(0, start, end, decay_steps)  # validate the schedule now, not inside a jit

    def explore(
        key: jax.Array, greedy_action: chex.ArrayTree, step: jax.Array, env_state=None
    ) -> tuple[chex.ArrayTree, jax.Array]:
        del env_state  # epsilon-greedy does not look at the state
        coin_key, action_key = jax.random.split(key)
        epsilon = linear_epsilon(step, start, end, decay_steps)
        return epsilon_greedy(coin_key, greedy_action, random_action_fn(action_key), epsilon)

    return explore
