"""The action spaces the trainer acts and learns in: what it needs to know of a phase's actions.

``LOW_LEVEL_ACTIONS``: the 3 ** 15 per-joint codes of ``mjxwalk.actions`` (Sec. 3.6.1), chosen
by the greedy per-joint builder (Sec. 3.6.3); ``FACTORISED_ACTIONS``: the same codes scored by a
factorised network, whose per-joint argmax is exact (beyond the paper). ``STEP_ACTIONS``: the six
whole-step ids of ``mjxwalk.macro`` (Sec. 3.4.1), scored exactly. Which phase acts in which is
the phase registry's (``mjxwalk.phases``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from mjxwalk import actions, macro
from mjxwalk.agent import factorised, select


@dataclasses.dataclass(frozen=True)
class ActionSpace:
    """What the trainer needs to know of a phase's actions."""

    num_values: int  # width of the network's action input
    num_actions: int
    #: (module, params, scaled obs, key) -> (action, values, q), unbatched
    greedy: Callable
    random: Callable  # key -> action
    values: Callable  # action -> the network's action input
    index: Callable | None  # action -> int32 in [0, num_actions), for the coverage map
    dtype: type = jnp.uint32  # of an action in the replay memory
    shape: tuple[int, ...] = ()  # of one action: () for a code or an id


def base3_index(code: jax.Array) -> jax.Array:
    """The low-level action's index in [0, 3**15): joint i's choice (keep 0, increase 1,
    decrease 2) is its base-3 digit i. Invalid fields count as keep."""
    fields = actions.fields(code)
    digits = jnp.where(fields == actions.INVALID, 0, fields).astype(jnp.int32)
    powers = jnp.asarray(3 ** np.arange(actions.NUM_JOINTS), jnp.int32)
    return jnp.sum(digits * powers)


LOW_LEVEL_ACTIONS = ActionSpace(
    num_values=actions.NUM_JOINTS,
    num_actions=actions.NUM_ACTIONS,
    greedy=select.greedy_from_params,
    random=actions.random_code,
    values=actions.decode,
    index=base3_index,
)


#: The same actions scored by a factorised network (``agent.value: factorised``): exact argmax.
FACTORISED_ACTIONS = dataclasses.replace(LOW_LEVEL_ACTIONS, greedy=factorised.greedy_from_params)


def _best_step_action(module, params, obs, key, allowed=None):
    del key  # the exact argmax needs no randomness
    return select.best_discrete_from_params(module, params, obs, macro.NUM_ACTIONS, allowed)


#: The high and mixed levels' six ids, one-hot to the network, scored exactly (Sec. 3.4.1).
STEP_ACTIONS = ActionSpace(
    num_values=macro.NUM_ACTIONS,
    num_actions=macro.NUM_ACTIONS,
    greedy=_best_step_action,
    random=lambda key: jax.random.randint(key, (), 0, macro.NUM_ACTIONS, jnp.int32),
    values=lambda a: jax.nn.one_hot(a, macro.NUM_ACTIONS, dtype=jnp.float32),
    index=lambda a: jnp.asarray(a, jnp.int32),
    dtype=jnp.int32,
)
