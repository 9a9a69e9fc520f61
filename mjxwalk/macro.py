"""The six whole-step actions of the high- and mixed-level phases (Sec. 3.4.1), as pure ``jnp``.

Ids, as the paper numbers them:

==  ==================  =====================================================================
id  name                what the step generator does (``mjxwalk.env.stepgen.rollout_action``)
==  ==================  =====================================================================
0   ``left_forward``    the left foot steps ``step_length`` forward from beside the right
1   ``right_forward``   the right foot steps forward from beside the left
2   ``left_together``   the back left foot comes forward to beside the right
3   ``right_together``  the back right foot comes forward to beside the left
4   ``turn_left``       two footsteps that turn the robot about 10 degrees to the left
5   ``turn_right``      the same to the right
==  ==================  =====================================================================

Besides the ids, this module holds what the learner and the explorers need to know of the
actions without simulating them:

- ``dangerous``: the safeguard's mask (Sec. 3.3.2.7). The rule is the paper's example, "stepping
  twice in a row with the same leg": a stepping action (0-3) right after another stepping action
  of the same leg. Action 0 after 0 leaves the feet two step lengths apart, and 2 after 0 moves
  the front foot further forward; both overreach. The turns end with the feet together, so any
  action may follow them, and they may follow anything.
- ``predict``: the displacement model of the annealing explorer (Sec. 3.4.3): a stepping action
  moves the pelvis half a step length forward, a turn turns it by the turn angle in place.
- ``one_hot_history``: the last three actions, one-hot, as the state holds them (Sec. 3.4.2).

The step-level env, the agent (its action space and the annealing explorer) and shaping all read
these, so the module stands below all three and imports nothing of mjxwalk.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

NUM_ACTIONS = 6
NAMES = (
    "left_forward",
    "right_forward",
    "left_together",
    "right_together",
    "turn_left",
    "turn_right",
)
#: Marks "no action yet" in the history (the first actions of an episode).
NO_ACTION = -1
#: The leg each action moves first: 0 left, 1 right; the turns (-2) move both and end together.
_LEG = (0, 1, 0, 1, -2, -2)
HISTORY = 3  # Sec. 3.4.2: falls come from sequences of up to three actions


def leg(action: jax.Array) -> jax.Array:
    """The leg a stepping action moves (0 left, 1 right); -2 for the turns, -1 for none."""
    table = jnp.asarray(_LEG, jnp.int32)
    action = jnp.asarray(action, jnp.int32)
    return jnp.where(action >= 0, table[jnp.clip(action, 0, NUM_ACTIONS - 1)], -1)


def dangerous(last_action: jax.Array, action: jax.Array) -> jax.Array:
    """Whether ``action`` right after ``last_action`` steps twice with the same leg.

    Args:
        last_action: int (), the previous action of the episode, or ``NO_ACTION``.
        action: int (), the candidate.

    Returns:
        bool ().
    """
    this_leg = leg(action)
    return (this_leg >= 0) & (this_leg == leg(last_action))


def dangerous_mask(last_action: jax.Array) -> jax.Array:
    """``dangerous(last_action, a)`` for all six ``a``: bool (6,)."""
    return jax.vmap(dangerous, in_axes=(None, 0))(last_action, jnp.arange(NUM_ACTIONS))


def push_history(history: jax.Array, action: jax.Array) -> jax.Array:
    """The history (``HISTORY``,) of action ids, newest first, after ``action``."""
    return jnp.concatenate([jnp.asarray(action, history.dtype)[None], history[:-1]])


def one_hot_history(history: jax.Array) -> jax.Array:
    """(HISTORY,) ids, newest first -> (HISTORY * 6,) float32 one-hots; ``NO_ACTION`` is all 0."""
    return jax.nn.one_hot(history, NUM_ACTIONS, dtype=jnp.float32).reshape(-1)


def predict(
    distance: jax.Array,
    angle: jax.Array,
    action: jax.Array,
    step_length: float,
    turn_angle: float,
) -> tuple[jax.Array, jax.Array]:
    """The goal's distance and angle after ``action``, by the displacement model.

    The robot is at the origin facing +x, the goal at ``distance`` and ``angle`` (left positive).
    A stepping action moves the pelvis ``step_length / 2`` along the heading (the pelvis follows
    the feet's mid-point, which moves half of one foot's step); a turn changes the heading by
    ``+-turn_angle`` without moving.

    Returns:
        ``(distance, angle)`` after the action, the angle wrapped to (-pi, pi].
    """
    action = jnp.asarray(action, jnp.int32)
    advance = jnp.where(action < 4, 0.5 * step_length, 0.0)
    turn = jnp.where(action == 4, turn_angle, jnp.where(action == 5, -turn_angle, 0.0))
    gx = distance * jnp.cos(angle) - advance
    gy = distance * jnp.sin(angle)
    new_angle = jnp.arctan2(gy, gx) - turn
    return jnp.hypot(gx, gy), jnp.pi - jnp.mod(jnp.pi - new_angle, 2 * jnp.pi)
