"""n-step returns, built as the envs step, before the transitions enter the replay memory.

Beyond the paper (``agent.n_step`` > 1). Each env keeps a window of its last ``n`` one-step
transitions, oldest first. Once the window is full, every iteration emits the n-step transition
of its oldest step t:

    R = sum_{k=0}^{m-1} gamma^k r_{t+k},   bootstrap from s_{t+m} with discount gamma^m,

where m is n, or less when the episode ends inside the window: at a terminal step (a fall, or a
terminal goal) the discount is 0; at a time limit the return stops there and bootstraps from the
state it reached, as a one-step transition does. A step with non-finite physics (``invalid``)
never enters a return: one before it stops there and bootstraps from the last valid state.

The transitions come out ``n - 1`` iterations late, so the last ``n - 1`` steps of a run are
never stored: a negligible loss next to the replay memory's size. The window is built by
pushing, not by sampling sequences from the replay memory, so the memory stays a flat set of
transitions and its grouping and sharding are untouched (the idea of Acme's n-step adders).

Names follow the rlax habit: arrays over the window's steps are indexed k = 0 (oldest) .. n-1.
"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class Window:
    """The last ``n`` steps of every env: leaves with leading axes (n, E), oldest first.

    Attributes:
        steps: the one-step transitions (a pytree, e.g. the trainer's ``Transition``).
        ended: bool (n, E), the episode ended at that step (terminal or truncated).
        valid: bool (n, E), the step's physics was finite.
        filled: int32 (), steps pushed so far, saturating at n.
    """

    steps: chex.ArrayTree
    ended: jax.Array
    valid: jax.Array
    filled: jax.Array

    @property
    def n(self) -> int:
        return self.ended.shape[0]


def init(example_batch: chex.ArrayTree, n: int) -> Window:
    """An empty window of ``n`` steps for a batch of transitions shaped like ``example_batch``
    (leaves with a leading env axis E)."""
    if n < 1:
        raise ValueError(f"n must be at least 1, got {n}")
    steps = jax.tree.map(lambda x: jnp.zeros((n, *x.shape), x.dtype), example_batch)
    num_envs = jax.tree.leaves(example_batch)[0].shape[0]
    false = jnp.zeros((n, num_envs), bool)
    return Window(steps=steps, ended=false, valid=false, filled=jnp.int32(0))


def push(window: Window, fresh: chex.ArrayTree, ended: jax.Array, valid: jax.Array) -> Window:
    """The window with the oldest step dropped and ``fresh`` (leaves (E, ...)) appended."""

    def shift(old, new):
        return jnp.concatenate([old[1:], new[None]], axis=0)

    return Window(
        steps=jax.tree.map(shift, window.steps, fresh),
        ended=shift(window.ended, ended),
        valid=shift(window.valid, valid),
        filled=jnp.minimum(window.filled + 1, window.n),
    )


def n_step_return(
    r_t: jax.Array,
    terminal_t: jax.Array,
    ended_t: jax.Array,
    valid_t: jax.Array,
    gamma: float,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The return of the window's oldest step, for one env.

    Args:
        r_t: float (n,), the one-step rewards, oldest first.
        terminal_t: bool (n,), no bootstrap after that step (a fall, or a terminal goal).
        ended_t: bool (n,), the episode ended at that step (terminal or time limit).
        valid_t: bool (n,), the step's physics was finite.
        gamma: the one-step discount.

    Returns:
        ``(return, discount, last)``: float32 (), the discounted sum of the rewards of steps
        0..last; float32 (), ``gamma ** (last + 1)``, or 0 when step ``last`` is terminal; int32
        (), the step whose ``next_obs`` is bootstrapped from.
    """
    chex.assert_rank([r_t, terminal_t, ended_t, valid_t], 1)
    chex.assert_equal_shape([r_t, terminal_t, ended_t, valid_t])
    n = r_t.shape[0]
    # step k is in the return when no earlier step ended its episode and it is valid itself
    # (step 0 always is: an invalid oldest step is never emitted)
    goes_on = jnp.concatenate([jnp.ones(1, bool), ~ended_t[:-1] & valid_t[1:]])
    included = jnp.cumprod(goes_on.astype(jnp.int32)).astype(bool)
    last = jnp.sum(included, dtype=jnp.int32) - 1
    powers = jnp.asarray(gamma, jnp.float32) ** jnp.arange(n, dtype=jnp.float32)
    total = jnp.sum(jnp.where(included, powers * r_t, 0.0))
    continues = 1.0 - terminal_t[last].astype(jnp.float32)
    discount = jnp.asarray(gamma, jnp.float32) ** (last + 1).astype(jnp.float32) * continues
    return total.astype(jnp.float32), discount, last


def emit(window: Window, gamma: float) -> tuple[chex.ArrayTree, jax.Array, jax.Array]:
    """The n-step transitions of every env's oldest step.

    ``window.steps`` must have ``reward``, ``terminal`` and ``next_obs`` fields (the trainer's
    ``Transition``). Returns ``(transitions, discount, mask)``: the oldest steps with ``reward``
    replaced by the n-step return, and ``next_obs`` and ``terminal`` by those of the step
    bootstrapped from; the float32 (E,) discounts; and bool (E,), which rows are real (the window
    is full and the oldest step valid).
    """
    steps = window.steps
    returns, discount, last = jax.vmap(n_step_return, in_axes=(1, 1, 1, 1, None))(
        steps.reward, steps.terminal, window.ended, window.valid, gamma
    )
    envs = jnp.arange(last.shape[0])
    oldest = jax.tree.map(lambda x: x[0], steps)
    emitted = oldest.replace(
        reward=returns,
        next_obs=steps.next_obs[last, envs],
        terminal=steps.terminal[last, envs],
    )
    mask = (window.filled >= window.n) & window.valid[0]
    return emitted, discount, mask
