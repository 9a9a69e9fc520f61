"""Greedy action selection: the joint-by-joint construction of Sec. 3.6.3 and an exact argmax.

The low-level action space has 3 ** 15 (about 14.3 million) actions, too many to score. The paper
(Sec. 3.6.3, Figure 11) builds an action one joint at a time instead: starting from keep on every
joint, it visits the joints in a random order and, for each, scores keep, increase and decrease
with the joints already chosen held fixed and the rest at keep, keeping the best. That is 45
Q evaluations per action. The random order lets every joint be the one chosen with the least
context, so no joint is always decided last. The result is an approximate argmax: exact when Q is
a sum of per-joint terms (the tests prove it against all 3 ** 15 actions), not in general.

The high-level space has six actions, scored exactly by ``best_discrete_action``.

Everything here is unbatched and pure: vmap over states, keys and parameters as needed.
"""

from __future__ import annotations

from collections.abc import Callable

import chex
import jax
import jax.numpy as jnp

from mjxwalk import actions
from mjxwalk.agent.network import QNetwork

#: The three choices per joint in the order they are scored, so ties go to keep, then increase,
#: then decrease: the smaller change wins a tie, and keep is the construction's starting point.
CHOICES = jnp.array([0.0, 1.0, -1.0], jnp.float32)

QOfAction = Callable[[jax.Array], jax.Array]


def greedy_joint_action_trace(
    q_of_action: QOfAction, order: jax.Array, allowed: jax.Array | None = None
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Figure 11 step by step, over any number of joints ``n = len(order)``.

    Args:
        q_of_action: float32 (n,) joint directions in {-1, 0, 1} -> Q, shape (). Must be
            vmappable (pure JAX).
        order: int (n,), the joints to visit, first to last; normally a permutation of
            ``range(n)``. A joint listed twice is simply reconsidered.
        allowed: optional bool (n, 3), which of keep / increase / decrease each joint may take
            (the safeguard's mask); a barred choice scores -inf, and keep is always allowed.

    Returns:
        ``(values, step_q, step_choice)``: the final joint directions float32 (n,); ``step_q``
        float32 (n, 3), Q of keep / increase / decrease at step ``i`` (joint ``order[i]``);
        ``step_choice`` int32 (n,), the index into ``CHOICES`` taken at step ``i``.
    """
    chex.assert_rank(order, 1)
    chex.assert_type(order, int)
    n = order.shape[0]

    def visit(values, joint):
        # The three candidates differ from the current action only at `joint`; the joints not yet
        # visited stay at keep because `values` started at zero and only visited joints changed.
        candidates = jnp.broadcast_to(values, (3, n)).at[:, joint].set(CHOICES)
        qs = jax.vmap(q_of_action)(candidates)
        chex.assert_shape(qs, (3,))
        if allowed is not None:
            qs = jnp.where(allowed[joint].at[0].set(True), qs, -jnp.inf)
        best = jnp.argmax(qs).astype(jnp.int32)  # first maximum: keep, increase, decrease
        return candidates[best], (qs.astype(jnp.float32), best)

    values, (step_q, step_choice) = jax.lax.scan(visit, jnp.zeros(n, jnp.float32), order)
    return values, step_q, step_choice


def greedy_joint_action_in_order(
    q_of_action: QOfAction, order: jax.Array, allowed: jax.Array | None = None
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The Figure 11 construction over the 15 walking joints in a given order.

    Args:
        q_of_action: float32 (15,) joint directions -> Q, shape (); vmappable.
        order: int (15,), a permutation of ``range(15)``.
        allowed: optional bool (15, 3) mask, as ``greedy_joint_action_trace``.

    Returns:
        ``(code, values, q)``: the action as a uint32 code (``actions.encode``), its joint
        directions float32 (15,), and Q of that final action, float32 ().
    """
    chex.assert_shape(order, (actions.NUM_JOINTS,))
    values, step_q, step_choice = greedy_joint_action_trace(q_of_action, order, allowed)
    # The last step's winner IS the final action, so its score is Q(final) with no 46th call.
    q = step_q[-1, step_choice[-1]]
    return actions.encode(values), values, q


def greedy_joint_action(
    q_of_action: QOfAction, key: jax.Array
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The Figure 11 construction with a joint order drawn from ``key`` (one per call).

    Args:
        q_of_action: float32 (15,) joint directions -> Q, shape (); vmappable.
        key: a PRNG key; ``jax.random.permutation(key, 15)`` is the visiting order.

    Returns:
        ``(code uint32 (), values float32 (15,), q float32 ())``, as
        ``greedy_joint_action_in_order``.
    """
    order = jax.random.permutation(key, actions.NUM_JOINTS)
    return greedy_joint_action_in_order(q_of_action, order)


def _head_q(module: QNetwork, params: chex.ArrayTree, obs: jax.Array) -> QOfAction:
    """Q as a function of the action alone, with the state half of the first layer done once."""
    h0 = module.apply(params, obs, method=QNetwork.embed)
    return lambda action: module.apply(params, h0, action, method=QNetwork.head)


def greedy_from_params_in_order(
    module: QNetwork,
    params: chex.ArrayTree,
    obs: jax.Array,
    order: jax.Array,
    allowed: jax.Array | None = None,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """``greedy_joint_action_in_order`` for a ``QNetwork``: embed ``obs`` once, 45 heads.

    Args:
        module: the network (its action input must be the 15 joint directions).
        params: its variables.
        obs: float (D,), one state.
        order: int (15,), the joint order.

    Returns:
        ``(code, values, q)`` as ``greedy_joint_action_in_order``.
    """
    chex.assert_rank(obs, 1)
    return greedy_joint_action_in_order(_head_q(module, params, obs), order, allowed)


def greedy_from_params(
    module: QNetwork,
    params: chex.ArrayTree,
    obs: jax.Array,
    key: jax.Array,
    allowed: jax.Array | None = None,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """``greedy_from_params_in_order`` with the joint order drawn from ``key``
    (``jax.random.permutation(key, 15)``), as ``greedy_joint_action`` draws it."""
    order = jax.random.permutation(key, actions.NUM_JOINTS)
    return greedy_from_params_in_order(module, params, obs, order, allowed)


def best_discrete_action(
    q_of_onehot: QOfAction, num_actions: int, allowed: jax.Array | None = None
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The exact argmax over ``num_actions`` ids, each scored as a one-hot (the high level's 6).

    Args:
        q_of_onehot: float32 (num_actions,) one-hot -> Q, shape (); vmappable.
        num_actions: how many ids (a Python int, static).
        allowed: optional bool (num_actions,): the argmax runs over these ids only (the
            safeguard's next-best safe action). Where none is allowed, over all.

    Returns:
        ``(action_id int32 (), onehot float32 (num_actions,), q float32 ())``; ties go to the
        lowest id.

    Raises:
        ValueError: ``num_actions`` < 1.
    """
    if num_actions < 1:
        raise ValueError(f"num_actions must be at least 1, got {num_actions}")
    onehots = jnp.eye(num_actions, dtype=jnp.float32)
    qs = jax.vmap(q_of_onehot)(onehots)
    chex.assert_shape(qs, (num_actions,))
    scored = qs
    if allowed is not None:
        allowed = allowed | ~jnp.any(allowed)  # nothing allowed: fall back to all
        scored = jnp.where(allowed, qs, -jnp.inf)
    action_id = jnp.argmax(scored).astype(jnp.int32)
    return action_id, onehots[action_id], qs[action_id].astype(jnp.float32)


def best_discrete_from_params(
    module: QNetwork,
    params: chex.ArrayTree,
    obs: jax.Array,
    num_actions: int,
    allowed: jax.Array | None = None,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """``best_discrete_action`` for a ``QNetwork`` whose action input is a one-hot.

    Args:
        module: the network.
        params: its variables.
        obs: float (D,), one state.
        num_actions: size of the one-hot.
        allowed: optional bool (num_actions,), as ``best_discrete_action``.

    Returns:
        ``(action_id, onehot, q)`` as ``best_discrete_action``.
    """
    chex.assert_rank(obs, 1)
    return best_discrete_action(_head_q(module, params, obs), num_actions, allowed)
