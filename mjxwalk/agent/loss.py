"""The Q-learning cost of Sec. 3.3.3.2: squared TD error plus L1 and L2 weight penalties.

Paper Eq. 6 is ``loss = (r + gamma * max_a' Q(s', a') - Q(s, a))^2`` and Eq. 5 adds
``L1 * sum(w) + L2 * sum(w^2)`` over the weights (not the biases). Two readings are fixed here:

- the squared error carries no 1/2 (Eq. 6 has none), so the gradient is ``2 * td_error``;
- the L1 term sums ``|w|``: Eq. 5 prints ``sum(theta_w)``, but a signed sum is unbounded below
  and would drive every weight to minus infinity; the text calls it regularisation.

Terminal transitions (fallen, or goal reached) bootstrap nothing: the paper sets gamma to 0
there. Transitions cut by a time limit are not terminal and still bootstrap, because the state
they reach has a future the episode limit merely did not show.

Names follow the rlax habit: ``_tm1`` for the transition's start, ``_t`` for where it lands.
"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp

from mjxwalk.agent.network import kernel_leaves


def td_target(
    r_t: jax.Array,
    terminal_t: jax.Array,
    q_t: jax.Array,
    gamma: float | jax.Array,
    discount_t: jax.Array | None = None,
) -> jax.Array:
    """The bootstrapped target ``r_t + gamma * (1 - terminal_t) * q_t`` (paper Eq. 1 and 6).

    Args:
        r_t: float rewards, any shape.
        terminal_t: bool or float of ``r_t``'s shape; True/1 where the next state is terminal.
        q_t: float of ``r_t``'s shape, ``max_a' Q(s_t, a')`` (or the low-level greedy estimate).
        gamma: discount, a scalar.
        discount_t: optional float of ``r_t``'s shape, the whole bootstrap factor of each row
            (an n-step return's ``gamma ** m``, 0 after a terminal state); when given, it
            replaces ``gamma * (1 - terminal_t)``.

    Returns:
        Float array of ``r_t``'s shape.
    """
    chex.assert_equal_shape([r_t, terminal_t, q_t])
    chex.assert_type([r_t, q_t], float)
    chex.assert_rank(gamma, 0)
    if discount_t is not None:
        chex.assert_equal_shape([r_t, discount_t])
        return r_t + discount_t * q_t
    continues = 1.0 - jnp.asarray(terminal_t, r_t.dtype)
    return r_t + gamma * continues * q_t


def l1_l2_penalty(params: chex.ArrayTree, l1: float, l2: float) -> jax.Array:
    """``l1 * sum|w| + l2 * sum w^2`` over every kernel of ``params``; biases are not penalised.

    Args:
        params: network variables (any pytree; kernels are found by the leaf name ``kernel``).
        l1: L1 coefficient (>= 0).
        l2: L2 coefficient (>= 0).

    Returns:
        float32 scalar.
    """
    kernels = kernel_leaves(params)
    if not kernels:
        raise ValueError("no kernel leaves in params; is this a flax variable dict?")
    abs_sum = sum(jnp.sum(jnp.abs(k)) for k in kernels)
    sq_sum = sum(jnp.sum(jnp.square(k)) for k in kernels)
    return (l1 * abs_sum + l2 * sq_sum).astype(jnp.float32)


def td_loss(
    q_tm1: jax.Array,
    r_t: jax.Array,
    terminal_t: jax.Array,
    q_t: jax.Array,
    gamma: float | jax.Array,
    params: chex.ArrayTree,
    l1: float = 0.0,
    l2: float = 0.0,
    discount_t: jax.Array | None = None,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Paper Eq. 5: minibatch mean of the squared TD error, plus the weight penalty.

    The target is held fixed (``stop_gradient``): only ``Q(s_tm1, a_tm1)`` is pulled towards it,
    as in Eq. 4, where the target comes from the previous parameters. Differentiate a function
    that computes ``q_tm1`` (and optionally ``q_t``) from ``params`` and returns this.

    Args:
        q_tm1: float (B,), Q of the actions taken.
        r_t: float (B,), their rewards.
        terminal_t: bool or float (B,), True where the next state is terminal.
        q_t: float (B,), the max Q at the next states.
        gamma: discount, scalar.
        params: the network variables the penalty is taken over.
        l1: L1 coefficient.
        l2: L2 coefficient.
        discount_t: optional float (B,), each row's bootstrap factor (``td_target``).

    Returns:
        ``(cost, aux)``: cost float32 (); aux holds ``td_loss`` (the mean squared error alone),
        ``penalty``, ``td_error_abs_mean``, ``q_mean`` and ``target_mean``, all float32 ().
    """
    chex.assert_rank(q_tm1, 1)
    chex.assert_equal_shape([q_tm1, r_t, terminal_t, q_t])
    target = jax.lax.stop_gradient(td_target(r_t, terminal_t, q_t, gamma, discount_t))
    td_error = target - q_tm1
    mse = jnp.mean(jnp.square(td_error))
    penalty = l1_l2_penalty(params, l1, l2)
    aux = {
        "td_loss": mse,
        "penalty": penalty,
        "td_error_abs_mean": jnp.mean(jnp.abs(td_error)),
        "q_mean": jnp.mean(q_tm1),
        "target_mean": jnp.mean(target),
    }
    return mse + penalty, aux
